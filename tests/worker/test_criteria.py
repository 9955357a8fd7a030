"""Suite criteria judged on hand-made traces (ens3/worker/criteria.py): the deadline, the stay,
the follow share over the whole episode, survival."""

from __future__ import annotations

import numpy as np
import pytest

from ens3.common.robot import RobotConfig
from ens3.common.suite import Follow, ReachAndStay, Survive
from ens3.common.world import World
from ens3.worker.criteria import follow_share, judge
from ens3.worker.episode import EpisodeResult
from ens3.worker.trace import Trace

ROBOT = RobotConfig()  # dt 0.1 s
STEPS = 400  # 40 s
LAMP = (800.0, 500.0)
WORLD = World.model_validate({
    "name": "one lamp", "arena": {"width": 1000, "height": 1000},
    "lights": [{"position": list(LAMP)}], "starts": [{"pose": [100, 500, 0]}]})


def _episode(arrive_row: int, leave_row: int | None = None, steps: int = STEPS,
             bumped: bool = False) -> EpisodeResult:
    """A robot heading +x, far from the lamp until trace row ``arrive_row``, then 50 mm short
    of it (until ``leave_row``, then 400 mm short)."""
    x = np.where(np.arange(steps) < arrive_row, 100.0, LAMP[0] - 50.0)
    if leave_row is not None:
        x[leave_row:] = LAMP[0] - 400.0
    pose = np.column_stack([x, np.full(steps, LAMP[1]), np.zeros(steps)])
    nan = np.full((steps, 8), np.nan)
    trace = Trace(pose=pose, left_wheel=pose[:, :2], right_wheel=pose[:, :2], proximity=nan,
                  light=nan, inputs=nan, activity=np.zeros((steps, 0)), neuron_ids=[],
                  outputs=np.zeros((steps, 2)))
    return EpisodeResult(fitness=0.0, steps=steps, bumped=bumped, start=None, trace=trace)


def _stay(deadline_s: float, **kw: float) -> ReachAndStay:
    return ReachAndStay(kind="reach_and_stay", deadline_s=deadline_s, **kw)


def test_a_lamp_reached_after_the_deadline_fails() -> None:
    """Reached at 15 s (row 149) and stayed: a pass with a 20 s deadline, a failure with 10 s,
    and the boundary itself (15.0 s) still counts."""
    ep = _episode(arrive_row=149)
    assert judge(_stay(20), ep, WORLD, ROBOT, STEPS)
    assert not judge(_stay(10), ep, WORLD, ROBOT, STEPS)
    assert judge(_stay(15.0), ep, WORLD, ROBOT, STEPS)
    assert not judge(_stay(14.9), ep, WORLD, ROBOT, STEPS)


def test_staying_means_never_leaving_unless_a_share_is_given() -> None:
    """Leaving the lamp's disc after arriving fails the strict criterion; with
    ``stay_fraction`` the share of the steps after arriving decides."""
    ep = _episode(arrive_row=99, leave_row=300)  # at the lamp rows 99-299 of 99-399: 2/3
    assert not judge(_stay(30), ep, WORLD, ROBOT, STEPS)
    assert judge(_stay(30, stay_fraction=0.6), ep, WORLD, ROBOT, STEPS)
    assert not judge(_stay(30, stay_fraction=0.7), ep, WORLD, ROBOT, STEPS)


def test_a_bump_or_an_early_end_fails_reach_and_stay_and_survive() -> None:
    """Reaching in time is not enough when the episode ended in a bump or early."""
    bumped = _episode(arrive_row=99, bumped=True)
    short = _episode(arrive_row=99, steps=STEPS - 1)
    for ep in (bumped, short):
        assert not judge(_stay(30), ep, WORLD, ROBOT, STEPS)
        assert not judge(Survive(kind="survive"), ep, WORLD, ROBOT, STEPS)
    assert judge(Survive(kind="survive"), _episode(arrive_row=99), WORLD, ROBOT, STEPS)


def test_facing_is_required_unless_switched_off() -> None:
    """A robot at the lamp with its back to it has not reached it (facing 45°), unless the
    criterion drops the facing condition."""
    ep = _episode(arrive_row=99)
    assert ep.trace is not None
    ep.trace.pose[:, 2] = np.pi  # heading −x: the lamp behind
    assert not judge(_stay(30), ep, WORLD, ROBOT, STEPS)
    assert judge(_stay(30, facing_deg=None), ep, WORLD, ROBOT, STEPS)


def test_follow_share_counts_the_whole_episode_so_arriving_late_costs() -> None:
    """Arriving at row 99 of 400 and staying: the share is 301/400, not 1 (the steps before
    arriving are away); a bar of 0.7 passes, 0.8 fails; a deadline before the arrival is 0."""
    ep = _episode(arrive_row=99)
    f = Follow(kind="follow", bar=0.7)
    assert follow_share(f, ep, WORLD, ROBOT, STEPS) == pytest.approx(301 / 400)
    assert judge(f, ep, WORLD, ROBOT, STEPS)
    assert not judge(Follow(kind="follow", bar=0.8), ep, WORLD, ROBOT, STEPS)
    late = Follow(kind="follow", bar=0.1, deadline_s=5)
    assert follow_share(late, ep, WORLD, ROBOT, STEPS) == 0.0


def test_a_moving_lamp_is_judged_where_it_was() -> None:
    """A lamp that drives away from a robot standing at its start: reached at once, then lost."""
    world = World.model_validate({
        "name": "moving", "arena": {"width": 1000, "height": 1000},
        "lights": [{"position": [200, 500], "path": {"waypoints": [[900, 500]], "speed": 50}}],
        "starts": [{"pose": [100, 500, 0]}]})
    ep = _episode(arrive_row=0)
    assert ep.trace is not None
    ep.trace.pose[:, 0] = 150.0  # stands 50 mm short of the lamp's start
    assert not judge(_stay(30, facing_deg=None), ep, world, ROBOT, STEPS)
    share = follow_share(Follow(kind="follow", bar=0.5, facing_deg=None), ep, world, ROBOT, STEPS)
    # near while the lamp is within 150 mm: its first 2 s out, and 4 s as it passes back at
    # 26-30 s (a 1,400 mm loop at 50 mm/s)
    assert share == pytest.approx(6 / 40, abs=0.01)
