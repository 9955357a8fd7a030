"""The read side of the analysis commands, over the store's public read API (no SQL here).

``ens3 runs``, ``best``, ``lineage``, ``export``, ``plot run``, ``transfer-report`` and the
``DB:REF`` network arguments pick a run, a completed generation or an individual through these
functions; each raises :class:`Ens3Error` naming the file when there is nothing to pick.
"""

from __future__ import annotations

from dataclasses import asdict, dataclass
from typing import Any

from ens3.common.errors import Ens3Error
from ens3.coordinator.store.records import ChampionRecord, IndividualInfo, RunInfo
from ens3.coordinator.store.sqlite import Store


def pick_run(store: Store, run_id: int | None = None) -> RunInfo:
    """Run ``run_id``, or the newest run; Ens3Error if the file holds none."""
    if run_id is not None:
        return store.run(run_id)
    latest = store.latest_run()
    if latest is None:
        raise Ens3Error(f"{store.path}: holds no run")
    return latest


def completed_generation(store: Store, run_id: int, generation: int | None) -> int:
    """``generation`` if given and complete, else the last completed one; Ens3Error if none."""
    last = store.last_completed(run_id)
    if last is None:
        raise Ens3Error(f"{store.path}: run {run_id} has no completed generation yet")
    if generation is None:
        return last
    info = store.generation(run_id, generation)
    if info is None or info.completed_at is None:
        state = "does not exist" if info is None else "is not complete"
        raise Ens3Error(f"{store.path}: run {run_id} generation {generation} {state} "
                        f"(last completed: {last})")
    return generation


def find_individual(
    store: Store, run_id: int | None, number: int | None, champion: bool = False,
) -> tuple[int, IndividualInfo]:
    """(run id, individual): individual ``number`` of run ``run_id`` (None: the newest run);
    ``number`` None means the fittest of the run's last completed generation or, with
    ``champion``, the champion the run chose (:func:`champion_of`)."""
    run = pick_run(store, run_id)
    if champion:
        number = champion_of(store, run.id).number
    elif number is None:
        generation = completed_generation(store, run.id, None)
        number = store.ranked(run.id, generation, 1)[0].number
    found = store.individual(run.id, number)
    if found is None:
        raise Ens3Error(f"{store.path}: run {run.id} has no individual {number}")
    return run.id, found


def champion_of(store: Store, run_id: int) -> ChampionRecord:
    """The champion run ``run_id`` chose on its validation worlds; Ens3Error saying why there is
    none — never the fittest member instead."""
    found = store.champion(run_id)
    if found is not None:
        return found
    run = store.run(run_id)
    if run.experiment.get("experiment", {}).get("champion") is None:
        raise Ens3Error(f"{store.path}: run {run_id} chose no champion: its experiment has no "
                        "[champion] section (best is the fittest of the last generation)")
    raise Ens3Error(f"{store.path}: run {run_id} has not chosen its champion yet (it is "
                    f"{run.status}; a run chooses when its last generation is scored)")


@dataclass(frozen=True)
class TransferRow:
    """One individual tested on the robot: its simulated episodes beside its robot episodes."""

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
    """Per individual tested on the robot (paper §1's aim): sim and robot figures side by side;
    a target without episodes reads 0 episodes and NaN figures."""
    rows: dict[int, dict[str, Any]] = {}
    for c in store.transfer_counts(run_id):
        d = rows.setdefault(c.number, {"number": c.number})
        d.update({f"{c.target}_episodes": c.episodes, f"{c.target}_fitness": c.fitness,
                  f"{c.target}_steps": c.steps, f"{c.target}_bumps": c.bumps})
    empty = {"episodes": 0, "fitness": float("nan"), "steps": float("nan"), "bumps": 0}
    for d in rows.values():
        for target in ("sim", "robot"):
            for k, v in empty.items():
                d.setdefault(f"{target}_{k}", v)
    return [TransferRow(**d) for d in rows.values()]
