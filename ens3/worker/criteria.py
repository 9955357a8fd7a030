"""A suite's criterion (``ens3.common.suite``) judged on one episode's trace: did it succeed?

The geometry is ``behaviour``'s: trace row ``n`` is the pose after ``n + 1`` control steps, so
a lamp is taken where it stood at ``(n + 1)·dt`` and "reached at" is ``(n + 1)·dt`` seconds.
What is new here is the **deadline** (a lamp first reached after it is a failure) and a
follow share counted over the whole planned episode, so arriving late costs.
"""

from __future__ import annotations

import math
from collections.abc import Sequence

import numpy as np

from ens3.common.robot import RobotConfig
from ens3.common.suite import Criterion, Follow, ReachAndStay, Survive
from ens3.common.world import World
from ens3.worker.behaviour import lamp_track
from ens3.worker.episode import EpisodeResult


def judge(criterion: Criterion, ep: EpisodeResult, world: World, robot: RobotConfig,
          planned: int) -> bool:
    """Did the episode (run with ``trace=True`` in ``world`` as that episode saw it,
    ``World.for_episode``) meet the criterion over ``planned`` steps?"""
    if isinstance(criterion, Survive):
        return survived(ep, planned)
    if ep.trace is None:
        raise ValueError("judging a lamp criterion needs an episode run with trace=True")
    if isinstance(criterion, ReachAndStay):
        return _reach_and_stay(criterion, ep, world, robot, planned)
    if isinstance(criterion, Follow):
        return _follow(criterion, ep, world, robot, planned)
    raise TypeError(f"no judge for criterion {criterion!r}")  # a class added without one


def judge_all(criterion: Criterion, episodes: Sequence[EpisodeResult], worlds: Sequence[World],
              seeds: Sequence[int], robot: RobotConfig, planned: int) -> list[bool]:
    """Each episode of an ``evaluate_episodes`` call (same worlds and seeds) judged against the
    lamps it ran with (``World.for_episode`` of its seed)."""
    return [judge(criterion, ep, w.for_episode(s), robot, planned)
            for ep, w, s in zip(episodes, worlds, seeds, strict=True)]


def survived(ep: EpisodeResult, planned: int) -> bool:
    return not ep.bumped and ep.steps >= planned


def arrival(ep: EpisodeResult, world: World, robot: RobotConfig, radius: float,
            facing_deg: float | None, deadline_s: float | None) -> tuple[int, np.ndarray] | None:
    """The trace row at which the robot first was at a lamp (within ``radius``, facing it) and
    that lamp's distance at every row; None if it never was, or first was after the deadline."""
    assert ep.trace is not None
    pose = ep.trace.pose[: ep.steps]
    if len(pose) == 0 or not world.lights:
        return None
    lamps = lamp_track(world, len(pose), robot.dt)
    delta = lamps - pose[:, None, :2]
    d = np.hypot(delta[..., 0], delta[..., 1])
    at = d <= radius
    if facing_deg is not None:
        bearing = np.arctan2(delta[..., 1], delta[..., 0]) - pose[:, 2:3]
        bearing = (bearing + math.pi) % (2 * math.pi) - math.pi
        at &= np.abs(bearing) <= math.radians(facing_deg)
    rows = np.flatnonzero(at.any(axis=1))
    if len(rows) == 0:
        return None
    row = int(rows[0])
    if deadline_s is not None and (row + 1) * robot.dt > deadline_s + 1e-9:
        return None  # reached, but too late
    return row, d[:, int(np.argmax(at[row]))]


def _reach_and_stay(c: ReachAndStay, ep: EpisodeResult, world: World, robot: RobotConfig,
                    planned: int) -> bool:
    if not survived(ep, planned):
        return False
    found = arrival(ep, world, robot, c.radius_mm, c.facing_deg, c.deadline_s)
    if found is None:
        return False
    row, d = found
    near = d[row:] <= c.radius_mm
    if c.stay_fraction is None:
        return bool(near.all())
    return float(near.sum()) / max(planned - row, 1) >= c.stay_fraction


def follow_share(c: Follow, ep: EpisodeResult, world: World, robot: RobotConfig,
                 planned: int) -> float:
    """The share of the planned episode spent within ``radius_mm`` of the lamp reached (by the
    deadline); 0 if none was. A bump or an early end counts the rest as away."""
    found = arrival(ep, world, robot, c.reach_radius_mm, c.facing_deg, c.deadline_s)
    if found is None:
        return 0.0
    row, d = found
    return float((d[row:] <= c.radius_mm).sum()) / max(planned, 1)


def _follow(c: Follow, ep: EpisodeResult, world: World, robot: RobotConfig, planned: int) -> bool:
    return follow_share(c, ep, world, robot, planned) >= c.bar
