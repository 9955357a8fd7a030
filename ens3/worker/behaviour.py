"""What a phototaxis episode *did*, beyond its fitness: the paper's "approach a light source as
fast as possible and stay there" (§3.2, fig. 7), measured on the episode's trace.

* **at a lamp**: the robot's centre within :data:`NEAR_MM` (100 mm) of a lamp, the lamp within
  ±:data:`FACING_DEG` of its heading;
* ``reached_at_s``: when it first was at a lamp (None: never);
* ``fraction_near``: the fraction of the episode's planned steps spent at a lamp;
* ``final_distance_mm``: from the last pose to the nearest lamp;
* ``approach_and_stay``: it reached a lamp, never left that lamp's 100 mm disc afterwards, did
  not bump, and ran the whole episode;
* ``follow_fraction``: after it first reached a lamp, the fraction of the remaining planned
  steps its centre was within :data:`FOLLOW_MM` (150 mm) of that lamp (a bump or an early end
  counts the rest as away; None: never reached) — for a moving lamp, how well it follows.

Lamps that move (docs/worlds.md) are taken where they were at each step: the pose of trace
row ``n`` is the pose after ``n + 1`` control steps, so the lamps at ``(n + 1)·dt``.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from typing import Any

import numpy as np

from ens3.common.robot import RobotConfig
from ens3.common.world import World
from ens3.worker.episode import EpisodeResult

NEAR_MM = 100.0
FOLLOW_MM = 150.0
FACING_DEG = 45.0


def episode_behaviours(episodes: Sequence[EpisodeResult], worlds: Sequence[World],
                       seeds: Sequence[int], robot: RobotConfig,
                       planned_steps: int | None = None) -> list[dict[str, Any]]:
    """The behaviour of each episode of an ``evaluate_episodes`` call (the same worlds and
    seeds), measured against the lamps that episode ran with: ``World.for_episode`` of its
    seed, so a lamp drawn per episode (a ``region``) is taken where it stood."""
    return [phototaxis_behaviour(ep, world.for_episode(seed), robot, planned_steps)
            for ep, world, seed in zip(episodes, worlds, seeds, strict=True)]


def phototaxis_behaviour(ep: EpisodeResult, world: World, robot: RobotConfig,
                         planned_steps: int | None = None) -> dict[str, Any]:
    """The behaviour record of one episode (it needs ``ep.trace``)."""
    if ep.trace is None:
        raise ValueError("phototaxis_behaviour needs an episode run with trace=True")
    planned = planned_steps or ep.steps
    pose = ep.trace.pose[: ep.steps]
    if len(pose) == 0 or len(world.lights) == 0:
        return {"reached_at_s": None, "fraction_near": 0.0, "final_distance_mm": None,
                "approach_and_stay": False, "follow_fraction": None, "bumped": ep.bumped}
    d, facing = _geometry(pose, lamp_track(world, len(pose), robot.dt))
    at = (d <= NEAR_MM) & facing  # (T, lamps)
    any_at = at.any(axis=1)
    final = float(d[-1].min())
    reached = int(np.argmax(any_at)) if any_at.any() else None
    stay, follow = False, None
    if reached is not None:
        lamp = int(np.argmax(at[reached]))
        stay = not ep.bumped and ep.steps >= planned and bool((d[reached:, lamp] <= NEAR_MM).all())
        follow = float((d[reached:, lamp] <= FOLLOW_MM).sum()) / max(planned - reached, 1)
    return {"reached_at_s": None if reached is None else round((reached + 1) * robot.dt, 3),
            "fraction_near": float(any_at.sum()) / planned,
            "final_distance_mm": round(final, 1), "approach_and_stay": stay,
            "follow_fraction": None if follow is None else round(follow, 4),
            "bumped": ep.bumped}


def lamp_track(world: World, steps: int, dt: float) -> np.ndarray:
    """(steps, lamps, 2): where the lamps were at trace row n, ``(n + 1)·dt`` s in."""
    if not world.moving_lamps:
        return np.broadcast_to(world.lamp_positions(0.0), (steps, len(world.lights), 2))
    return np.stack([world.lamp_positions((n + 1) * dt) for n in range(steps)])


def _geometry(pose: np.ndarray, lamps: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Distance to every lamp (T, L) and whether each lies within ±FACING_DEG of the heading;
    ``lamps`` (T, L, 2) are the lamps at each row."""
    delta = lamps - pose[:, None, :2]
    d = np.hypot(delta[..., 0], delta[..., 1])
    bearing = np.arctan2(delta[..., 1], delta[..., 0]) - pose[:, 2:3]
    bearing = (bearing + math.pi) % (2 * math.pi) - math.pi
    return d, np.abs(bearing) <= math.radians(FACING_DEG)
