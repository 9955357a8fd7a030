"""The worker's job: determinism, input checks, and the behaviour acceptance tests."""

from __future__ import annotations

import math

import numpy as np
import pytest

from ens3.common.errors import Ens3Error
from ens3.common.network import load_genome
from ens3.common.robot import RobotConfig
from ens3.common.seeding import cli_episode_seed
from ens3.common.task import TaskConfig
from ens3.common.world import load_world
from ens3.worker.evaluate import evaluate, evaluate_episode, evaluate_episodes
from ens3.worker.sim.khepera import SimBodies

from .networks import braitenberg, constant_drive, lamp_seeker

ROBOT = RobotConfig()
OBSTACLE = TaskConfig()


def test_same_seed_same_numbers() -> None:
    """Two runs with one seed agree exactly; another seed gives another episode."""
    world, net = load_world("challenging"), braitenberg()
    a = evaluate_episode(net, world, ROBOT, OBSTACLE, 42, steps=300)
    b = evaluate_episode(net, world, ROBOT, OBSTACLE, 42, steps=300)
    c = evaluate_episode(net, world, ROBOT, OBSTACLE, 43, steps=300)
    assert (a.fitness, a.steps, a.start) == (b.fitness, b.steps, b.start)
    assert a.fitness != c.fitness and a.start != c.start


def test_trace_does_not_change_the_episode() -> None:
    """Recording a trace (as replay does) gives the same episode as evaluating without one."""
    world, net = load_world("simple"), braitenberg()
    plain = evaluate_episode(net, world, ROBOT, OBSTACLE, 7, steps=200)
    traced = evaluate_episode(net, world, ROBOT, OBSTACLE, 7, steps=200, trace=True)
    assert traced.fitness == plain.fitness and traced.trace is not None
    assert len(traced.trace) == traced.steps


def test_given_start_is_in_degrees() -> None:
    """A start (x, y, theta°) is used as given: the result reports it back."""
    result = evaluate_episode(constant_drive(0.0, 0.0), load_world("open_arena"), ROBOT,
                              OBSTACLE, 1, start=(300.0, 200.0, 90.0), steps=5)
    assert result.start == pytest.approx((300.0, 200.0, 90.0))


def test_start_inside_an_obstacle_is_an_error() -> None:
    """A given start that overlaps a wall is a clear Ens3Error."""
    with pytest.raises(Ens3Error, match=r"challenging: start \(200, 500\) is 0 mm from walls\.0"):
        evaluate_episode(braitenberg(), load_world("challenging"), ROBOT, OBSTACLE, 1,
                         start=(200.0, 500.0, 0.0))


def test_input_count_must_match_the_task() -> None:
    """An 8-input network cannot do phototaxis (16 inputs), nor a 16-input one obstacle."""
    with pytest.raises(Ens3Error, match="8 inputs but the phototaxis task gives 16"):
        evaluate_episode(braitenberg(), load_world("light_open"), ROBOT,
                         TaskConfig(kind="phototaxis"), 1)
    with pytest.raises(Ens3Error, match="16 inputs but the obstacle task gives 8"):
        evaluate_episode(lamp_seeker(), load_world("open_arena"), ROBOT, OBSTACLE, 1)


def test_evaluate_one_result_per_seed() -> None:
    """evaluate() runs one episode per seed, each the same as evaluate_episode alone."""
    world, net = load_world("open_arena"), braitenberg()
    results = evaluate(net, world, ROBOT, OBSTACLE.model_copy(update={"steps": 50}), [3, 4])
    alone = evaluate_episode(net, world, ROBOT, OBSTACLE, 4, steps=50)
    assert len(results) == 2 and results[1].fitness == alone.fitness


@pytest.mark.slow
def test_braitenberg_survives_challenging() -> None:
    """The hand-made avoider survives at least 7 of 10 2000-step episodes in `challenging`."""
    world, net = load_world("challenging"), braitenberg()
    results = [evaluate_episode(net, world, ROBOT, OBSTACLE, cli_episode_seed(1, k))
               for k in range(10)]
    survived = sum(not r.bumped for r in results)
    assert survived >= 7, [r.steps for r in results]
    assert all(r.steps == 2000 for r in results if not r.bumped)


def test_lamp_seeker_approaches_the_lamp() -> None:
    """A light-seeking network ends nearer the lamp than it started; a blind one does not."""
    world, task = load_world("light_open"), TaskConfig(kind="phototaxis")
    lamp, start = (250.0, 750.0), (400.0, 650.0, 90.0)
    seeker = evaluate_episode(lamp_seeker(), world, ROBOT, task, 1, start=start, steps=400,
                              trace=True)
    blind = evaluate_episode(lamp_seeker(steer=0.0, slow=0.0), world, ROBOT, task, 1,
                             start=start, steps=400, trace=True)
    assert seeker.trace is not None and blind.trace is not None
    began = math.dist(start[:2], lamp)
    assert math.dist(seeker.trace.pose[-1, :2], lamp) < began - 20
    assert math.dist(blind.trace.pose[-1, :2], lamp) > began
    assert seeker.fitness > blind.fitness


def test_an_episode_runs_with_the_lamps_drawn_for_its_seed() -> None:
    """A world whose lamp is drawn per episode: each episode is the episode of the fixed world
    ``for_episode(seed)`` gives (same fitness, same path), and another seed's lamp gives
    another episode; the simulator refuses the undrawn world."""
    from ens3.common.world import parse_world
    from ens3.worker.sim.khepera import SimBodies

    world = parse_world({
        "name": "regional", "arena": {"width": 800, "height": 800},
        "lights": [{"position": [400, 400], "region": {"x": [150, 650], "y": [150, 650]}}],
        "start_region": {"x": [80, 720], "y": [80, 720]},
    })
    genome = load_genome("experiments/phototaxis_reference.json")
    task = TaskConfig(kind="phototaxis", steps=300)
    seeds = [3, 4]
    drawn = evaluate_episodes([genome] * 2, [world] * 2, RobotConfig(), task, seeds, trace=True)
    for seed, episode in zip(seeds, drawn, strict=True):
        fixed = evaluate_episodes([genome], [world.for_episode(seed)], RobotConfig(), task,
                                  [seed], trace=True)[0]
        assert episode.fitness == fixed.fitness
        assert episode.trace is not None and fixed.trace is not None
        assert np.array_equal(episode.trace.pose, fixed.trace.pose)
    wrong = evaluate_episodes([genome], [world.for_episode(4)], RobotConfig(), task, [3])[0]
    assert wrong.fitness != drawn[0].fitness
    with pytest.raises(ValueError, match="for_episode"):
        SimBodies([world], RobotConfig(), [np.random.default_rng(0)])


def _spaces(bodies: SimBodies) -> list:
    return list(bodies._drive._every)


def test_close_empties_every_space_of_the_batch_even_of_rows_dropped_before() -> None:
    """close() takes every shape and body out of every space the batch had (a movable world's
    own space of a row dropped by keep() too), so no pymunk finalizer has anything to remove
    later, in whatever order it runs."""
    worlds = [load_world("simple").for_episode(s) for s in range(3)]  # movable: own spaces
    worlds += [load_world("light_open").for_episode(s) for s in range(2)]  # static: shared
    bodies = SimBodies(worlds, RobotConfig(), [np.random.default_rng(s) for s in range(5)])
    spaces = _spaces(bodies)
    assert len(spaces) == 4 and all(space.shapes for space in spaces)
    bodies.keep(np.array([1, 3]))
    robots = list(bodies._drive.bodies)
    bodies.close()
    assert all(not space.shapes and not space.bodies for space in spaces)
    assert all(robot.space is None for robot in robots)


def test_a_batch_closes_its_bodies_when_interrupted(monkeypatch: pytest.MonkeyPatch) -> None:
    """evaluate_episodes takes its batch's physics apart on the way out, an interrupt
    (KeyboardInterrupt from SIGINT/SIGTERM mid-episode) included."""
    import ens3.worker.evaluate as ev

    made: list[SimBodies] = []
    real = ev.SimBodies

    def recording(*args: object) -> SimBodies:
        made.append(real(*args))  # type: ignore[arg-type]
        return made[-1]

    def interrupted(*args: object) -> None:
        raise KeyboardInterrupt

    monkeypatch.setattr(ev, "SimBodies", recording)
    genome = load_genome("experiments/braitenberg.json")
    world = load_world("simple")
    evaluate_episodes([genome], [world], RobotConfig(), TaskConfig(steps=5), [0])
    monkeypatch.setattr(ev, "run_episodes", interrupted)
    with pytest.raises(KeyboardInterrupt):
        evaluate_episodes([genome], [world], RobotConfig(), TaskConfig(steps=5), [1])
    assert len(made) == 2
    for bodies in made:
        assert all(not space.shapes and not space.bodies for space in _spaces(bodies))
