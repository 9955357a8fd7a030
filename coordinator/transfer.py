"""Transfer tests: how champions evolved in simulation fare on the robot (paper §1's aim).

A read-only query over the store: per individual tested on the robot, its simulated
fitness, steps and bumps beside the robot's.
"""

from __future__ import annotations

from dataclasses import asdict, dataclass
from typing import Any

from sqlalchemy import text

from ens3.coordinator.store import Store

_REPORT = text("""
    SELECT e.number AS number, e.target AS target, count(*) AS episodes,
           avg(e.fitness) AS fitness, avg(e.steps) AS steps, sum(e.bumped) AS bumps
      FROM evaluations e
     WHERE e.run_id = :run_id
       AND e.number IN (SELECT number FROM evaluations WHERE run_id = :run_id AND target = 'robot')
     GROUP BY e.number, e.target
     ORDER BY e.number, e.target""")


@dataclass(frozen=True)
class TransferRow:
    number: int
    sim_episodes: int
    sim_fitness: float
    sim_steps: float
    sim_bumps: int
    robot_episodes: int
    robot_fitness: float
    robot_steps: float
    robot_bumps: int

    @property
    def ratio(self) -> float:
        """Robot fitness as a share of sim fitness: 1.0 is a perfect transfer."""
        return self.robot_fitness / self.sim_fitness if self.sim_fitness else float("nan")

    def to_dict(self) -> dict[str, Any]:
        return {**asdict(self), "ratio": self.ratio}


def transfer_report(store: Store, run_id: int) -> list[TransferRow]:
    rows: dict[int, dict[str, Any]] = {}
    with store.engine.connect() as con:
        for r in con.execute(_REPORT, {"run_id": run_id}).mappings():
            d = rows.setdefault(r["number"], {"number": r["number"]})
            t = r["target"]
            d.update({f"{t}_episodes": r["episodes"], f"{t}_fitness": r["fitness"],
                      f"{t}_steps": r["steps"], f"{t}_bumps": r["bumps"]})
    empty = {"episodes": 0, "fitness": float("nan"), "steps": float("nan"), "bumps": 0}
    out = []
    for d in rows.values():
        for t in ("sim", "robot"):
            for k, v in empty.items():
                d.setdefault(f"{t}_{k}", v)
        out.append(TransferRow(**d))
    return out
