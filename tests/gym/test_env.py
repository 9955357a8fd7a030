"""ens3.gym: the simulator as Gymnasium environments, on ens3's own episode loop.

The rules checked: both registered tasks pass Gymnasium's ``check_env``; an evolved champion
driven through the environments (its network as a policy) earns exactly the fitness ``ens3
evaluate`` prints for the same world and seed, bumps and episode lengths included; the
vector env equals a ``SyncVectorEnv`` of ``KheperaEnv``s bit for bit, autoresets included;
bad actions and calls are clear errors.
"""

from __future__ import annotations

import json
from pathlib import Path
from typing import Any

import gymnasium as gym
import numpy as np
import pytest
from gymnasium.error import ResetNeeded
from gymnasium.utils.env_checker import check_env
from gymnasium.vector import SyncVectorEnv
from typer.testing import CliRunner

import ens3
import ens3.gym
from ens3.cli.main import build_app
from ens3.common.errors import Ens3Error
from ens3.gym import KheperaEnv, KheperaVectorEnv, NetworkPolicy

ROOT = Path(__file__).resolve().parents[2]
CHAMPION = str(ROOT / "experiments" / "phototaxis_champion.json")
BRAITENBERG = str(ROOT / "experiments" / "braitenberg.json")
LIGHT_WORLDS = ["light_open", "light_obstacles",
                str(ROOT / "experiments" / "worlds" / "light_scattered.toml")]
SEEDS = (0, 1, 2)


def cli_evaluate(net: str, world: str, seed: int, episodes: int = 1,
                 steps: int | None = None) -> list[dict[str, Any]]:
    """The episodes of the real ``ens3 evaluate --json`` (in-process), floats exact."""
    args = ["evaluate", net, "--world", world, "--seed", str(seed), "--episodes", str(episodes),
            "--json", *(["--steps", str(steps)] if steps else [])]
    result = CliRunner().invoke(build_app(), args)
    assert result.exit_code == 0, result.output
    return list(json.loads(result.output)["episodes"])


def rollout(env: KheperaEnv, policy: NetworkPolicy, seed: int | None) -> tuple[float, int, bool]:
    """One episode with the network as the policy: (return, steps, terminated); it ends
    either terminated or truncated, never both."""
    obs, _ = env.reset(seed=seed)
    policy.reset()
    total, steps, done, terminated = 0.0, 0, False, False
    while not done:
        obs, reward, terminated, truncated, _ = env.step(policy(obs))
        total += reward
        steps += 1
        done = terminated or truncated
    assert terminated != truncated
    return total, steps, terminated


@pytest.mark.parametrize("env_id", sorted(ens3.gym.IDS))
def test_check_env_passes(env_id: str) -> None:
    """Gymnasium's own checker finds nothing wrong with either task (its warnings are errors
    in this suite): spaces, reset(seed) determinism, step determinism, fresh data per call."""
    env = gym.make(env_id, steps=60)
    check_env(env.unwrapped)
    env.close()


@pytest.mark.parametrize("world", LIGHT_WORLDS)
def test_champion_through_env_earns_ens3_evaluate_fitness(world: str) -> None:
    """The phototaxis champion as a KheperaEnv policy: reset(seed=S) is episode 0 of ``ens3
    evaluate --seed S``, its return is that episode's fitness to the last bit, and it lasts
    as many steps (600, the length it was evolved for)."""
    env = KheperaEnv(world=world, task="phototaxis", steps=600)
    policy = NetworkPolicy(CHAMPION)
    for seed in SEEDS:
        (want,) = cli_evaluate(CHAMPION, world, seed, steps=600)
        total, steps, terminated = rollout(env, policy, seed)
        assert (total, steps, terminated) == (want["fitness"], want["steps"], want["bumped"])
    env.close()


def test_later_resets_are_the_next_episodes_and_a_bump_terminates() -> None:
    """reset() without a seed plays the next episode of the same seed; a bump ends the
    episode as terminated (not truncated) at ens3's step, with ens3's fitness."""
    want = cli_evaluate(BRAITENBERG, "challenging", 1, episodes=2)
    assert want[1]["bumped"]  # this seed's episode 1 bumps (README)
    env = KheperaEnv(world="challenging")
    policy = NetworkPolicy(BRAITENBERG)
    got = [rollout(env, policy, 1), rollout(env, policy, None)]
    assert got == [(w["fitness"], w["steps"], w["bumped"]) for w in want]


@pytest.mark.parametrize("world", ["light_obstacles",
                                   str(ROOT / "experiments" / "worlds" / "light_random_open.toml")])
def test_observations_and_rewards_are_the_networks_inputs_and_fitness_terms(world: str) -> None:
    """Step by step, the observation is the network input row of ``ens3 replay``'s trace,
    the policy's action its wheel outputs, and the rewards add up as ens3's fitness does —
    also in a world that draws its lamp per episode (the env draws it as replay does)."""
    ep = ens3.replay(CHAMPION, world, seed=3, steps=150)
    assert ep.trace is not None
    env = KheperaEnv(world, task="phototaxis", steps=150)
    policy = NetworkPolicy(CHAMPION)
    obs, _ = env.reset(seed=3)
    fitness = 0.0
    for t in range(ep.steps):
        assert np.array_equal(obs, ep.trace.inputs[t])
        action = policy(obs)
        assert np.array_equal(action, ep.trace.outputs[t])
        obs, reward, *_ = env.step(action)
        fitness += reward
    assert fitness == ep.fitness


@pytest.mark.parametrize("world", LIGHT_WORLDS)
def test_champion_through_vector_env_earns_ens3_evaluate_fitness(world: str) -> None:
    """Three sub-envs in one lockstep batch, full 2000-step episodes: sub-env i's first
    return is episode 0 of ``ens3 evaluate --seed i`` exactly (Gymnasium's seed + i rule)."""
    envs = KheperaVectorEnv(num_envs=3, world=world, task="phototaxis")
    policy = NetworkPolicy(CHAMPION, num_envs=3)
    obs, _ = envs.reset(seed=0)
    total, steps = np.zeros(3), np.zeros(3, dtype=int)
    first: list[tuple[float, int, bool] | None] = [None] * 3
    while any(f is None for f in first):
        obs, reward, terminated, truncated, _ = envs.step(policy(obs))
        total += reward
        steps += 1
        for i in np.flatnonzero(terminated | truncated):
            if first[i] is None:
                first[i] = (float(total[i]), int(steps[i]), bool(terminated[i]))
    envs.close()
    want = [cli_evaluate(CHAMPION, world, seed)[0] for seed in SEEDS]
    assert first == [(w["fitness"], w["steps"], w["bumped"]) for w in want]


def _sync(worlds: list[str], task: str, steps: int) -> SyncVectorEnv:
    return SyncVectorEnv([lambda w=w: KheperaEnv(world=w, task=task, steps=steps)  # type: ignore[misc]
                          for w in worlds])


@pytest.mark.parametrize("task, worlds", [
    ("obstacle", ["challenging", "simple", "challenging", "open_arena"]),
    ("phototaxis", ["light_obstacles", "light_open", "light_obstacles"]),
])
def test_vector_env_is_a_sync_vector_env_of_single_envs(task: str, worlds: list[str]) -> None:
    """KheperaVectorEnv (one lockstep batch, sub-envs restarted in place) and a SyncVectorEnv of
    KheperaEnvs give the same observations, rewards, flags and infos, bit for bit, under
    the same random actions — through bumps, truncations and next-step autoresets. (Gymnasium
    ships no checker for vector envs; its reference vectorisation is the yardstick here.)"""
    lock, sync = KheperaVectorEnv(len(worlds), worlds, task, steps=40), _sync(worlds, task, 40)
    rng = np.random.default_rng(3)
    (a, ia), (b, ib) = lock.reset(seed=11), sync.reset(seed=11)
    assert np.array_equal(a, b) and _same(ia, ib)
    ended = {"terminated": 0, "truncated": 0}
    for _ in range(120):
        action = rng.uniform(0.2, 1.0, (len(worlds), 2))  # fast ahead: some robots bump
        got, want = lock.step(action), sync.step(action)
        for x, y in zip(got[:4], want[:4], strict=True):
            assert x.dtype == y.dtype and np.array_equal(x, y)
        assert _same(got[4], want[4])
        assert got[0] in lock.observation_space
        ended["terminated"] += int(got[2].sum())
        ended["truncated"] += int(got[3].sum())
    assert min(ended.values()) > 0, ended  # both ways of ending were exercised
    lock.close()
    sync.close()


def _same(a: dict[str, Any], b: dict[str, Any]) -> bool:
    return a.keys() == b.keys() and all(np.array_equal(a[k], b[k]) for k in a)


def test_reset_seed_reproduces_and_seeds_differ() -> None:
    """The same seed and actions give the same run; another seed another one (in a world
    given as a file path)."""
    def run(seed: int) -> list[np.ndarray]:
        envs = KheperaVectorEnv(2, ROOT / "experiments" / "worlds" / "obstacles_heldout.toml",
                                steps=30)
        out = [envs.reset(seed=seed)[0]]
        for k in range(40):
            out.append(envs.step(np.full((2, 2), 0.3 + 0.01 * k))[0])
        envs.close()
        return out

    first, again, other = run(4), run(4), run(5)
    assert all(np.array_equal(x, y) for x, y in zip(first, again, strict=True))
    assert not np.array_equal(first[0], other[0])


def test_registered_ids_make_the_lockstep_vector_env() -> None:
    """gym.make_vec of a registered id builds KheperaVectorEnv itself (not a SyncVectorEnv)."""
    envs = gym.make_vec("ens3/KheperaPhototaxis-v0", num_envs=2, steps=10)
    assert isinstance(envs.unwrapped, KheperaVectorEnv)
    assert envs.single_observation_space.shape == (16,)
    assert envs.unwrapped.task.kind == "phototaxis"
    envs.close()


def test_actions_are_clipped_to_the_wheel_range() -> None:
    """A command beyond ±1 drives (and scores) as ±1: the reward of eq. 2 is bounded too."""
    a, b = KheperaEnv("open_arena"), KheperaEnv("open_arena")
    a.reset(seed=2)
    b.reset(seed=2)
    for _ in range(5):
        ra, rb = a.step(np.array([7.0, 3.0])), b.step(np.array([1.0, 1.0]))
        assert ra[1] == 2.0  # eq. 2 of (1, 1): k1·2 − k2·0
        assert np.array_equal(ra[0], rb[0]) and ra[1:] == rb[1:]


def test_bad_input_is_a_clear_error() -> None:
    """Wrong shapes, non-finite commands, unknown options, stepping out of turn, bad sizes
    and worlds: each a one-line error naming what is wrong."""
    env = KheperaEnv("simple", steps=3)
    with pytest.raises(ResetNeeded):
        env.step(np.zeros(2))
    env.reset(seed=0)
    for bad, word in (([0.0, 0.0, 0.0], "shape"), ([np.nan, 0.0], "finite"),
                      ("fast", "action")):
        with pytest.raises(ValueError, match=word):
            env.step(bad)
    for _ in range(3):
        env.step(np.zeros(2))
    with pytest.raises(ResetNeeded):
        env.step(np.zeros(2))  # truncated after its 3 steps
    with pytest.raises(ValueError, match="unknown key"):
        env.reset(options={"speed": 2})
    with pytest.raises(Ens3Error, match="world simple"):
        env.reset(options={"start": (-100.0, 5.0, 0.0)})  # outside the arena
    envs = KheperaVectorEnv(2, "simple", steps=3)
    with pytest.raises(ResetNeeded):
        envs.step(np.zeros((2, 2)))
    with pytest.raises(ValueError, match="3 seeds for 2"):
        envs.reset(seed=[1, 2, 3])
    with pytest.raises(ValueError, match="seed"):
        envs.reset(seed=-1)
    with pytest.raises(ValueError, match="num_envs"):
        KheperaVectorEnv(0)
    with pytest.raises(Ens3Error, match="unknown world"):
        KheperaVectorEnv(2, "nowhere")
    with pytest.raises(Ens3Error, match="task: steps"):
        KheperaEnv("simple", steps=0)
    with pytest.raises(Ens3Error, match="swim"):
        KheperaEnv("simple", task="swim")
    with pytest.raises(ValueError, match="2 worlds for 3"):
        KheperaVectorEnv(3, ["simple", "simple"])
    with pytest.raises(ValueError, match="observation"):
        NetworkPolicy(BRAITENBERG)(np.zeros(16))


def test_restarted_and_closed_envs_leave_no_physics_behind() -> None:
    """A sub-env restarted in place gives its robot's space (its own, among movable
    obstacles) back at once, emptied (SimBodies.close's rule, not pymunk's finalizers): the
    batch never holds more spaces than sub-envs, and closing empties them all."""
    env = KheperaVectorEnv(num_envs=3, world="simple", steps=15)  # a pushable cylinder
    env.reset(seed=1)
    seen: dict[int, Any] = {}
    rng = np.random.default_rng(0)
    restarts = 0
    for _ in range(60):
        _, _, terminated, truncated, _ = env.step(rng.uniform(-1, 1, (3, 2)))
        restarts += int((terminated | truncated).sum())
        bodies = env._robots.bodies
        assert bodies is not None and len(bodies._drive._every) <= 3
        seen.update({id(s): s for s in bodies._drive._every})
    assert restarts >= 4 and len(seen) > 3
    live = {id(s) for s in env._robots.bodies._drive._every}  # type: ignore[union-attr]
    assert all(not s.bodies and not s.shapes for k, s in seen.items() if k not in live)
    env.close()
    assert all(not s.bodies and not s.shapes for s in seen.values())
