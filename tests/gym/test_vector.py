"""The vector env: one lockstep batch whatever the bumps, both Gymnasium autoreset modes.

Rules checked: ``KheperaVectorEnv`` equals a ``SyncVectorEnv`` of ``KheperaEnv``s bit for
bit — observations, rewards, flags, infos — under random actions over episodes that end at
scattered steps and outlast a 256-step noise block (so sub-envs restarted in place read their
noise out of step with the others), in next-step and in same-step mode; the batch is never
split (the same ``SimBodies`` of ``num_envs`` rows throughout); a closed vector env refuses
to step or reset.
"""

from __future__ import annotations

from pathlib import Path
from typing import Any

import numpy as np
import pytest
from gymnasium.error import ClosedEnvironmentError
from gymnasium.vector import AutoresetMode, SyncVectorEnv

from ens3.gym import KheperaEnv, KheperaVectorEnv

WORLDS = Path(__file__).resolve().parents[2] / "experiments" / "worlds"
CASES = [
    ("obstacle", ["open_arena", "simple", "open_arena", "challenging"]),
    ("phototaxis", ["light_open", "light_obstacles", "light_open"]),
    # lamps that move (each restarted row on its own clock) and a lamp drawn per episode
    ("phototaxis", [str(WORLDS / "light_heldout_moving.toml"), str(WORLDS / "light_anywhere.toml"),
                    str(WORLDS / "light_heldout_moving.toml")]),
]


def _same(a: dict[str, Any], b: dict[str, Any]) -> bool:
    if a.keys() != b.keys():
        return False
    for k in a:
        x, y = a[k], b[k]
        if isinstance(x, dict):
            if not _same(x, y):
                return False
        elif x.dtype == object:
            if not all(_same(p, q) if isinstance(p, dict) else np.array_equal(p, q)
                       for p, q in zip(x, y, strict=True)):
                return False
        elif not np.array_equal(x, y):
            return False
    return True


@pytest.mark.parametrize("mode", [AutoresetMode.NEXT_STEP, AutoresetMode.SAME_STEP])
@pytest.mark.parametrize("task, worlds", CASES)
def test_vector_env_equals_sync_vector_env_across_noise_blocks(
        task: str, worlds: list[str], mode: AutoresetMode) -> None:
    """Bit for bit the reference vectorisation, in both autoreset modes, through 600 steps
    of 300-step episodes that bump at scattered steps (restarts in place at every phase of
    the noise blocks) and survivors that cross a block boundary."""
    n = len(worlds)
    lock = KheperaVectorEnv(n, worlds, task, steps=300, autoreset_mode=mode)
    sync = SyncVectorEnv([lambda w=w: KheperaEnv(w, task, steps=300)  # type: ignore[misc]
                          for w in worlds], autoreset_mode=mode)
    rng = np.random.default_rng(5)
    a, b = lock.reset(seed=21), sync.reset(seed=21)
    assert np.array_equal(a[0], b[0]) and _same(a[1], b[1])
    ends = 0
    for t in range(600):
        fast = t % 150 < 40  # bursts of speed: bumps here and there, long calm stretches
        action = rng.uniform(0.3, 1.0, (n, 2)) if fast else rng.uniform(-0.15, 0.2, (n, 2))
        got, want = lock.step(action), sync.step(action)
        for x, y in zip(got[:4], want[:4], strict=True):
            assert x.dtype == y.dtype and np.array_equal(x, y), t
        assert _same(got[4], want[4]), t
        ends += int((got[2] | got[3]).sum())
        assert lock._robots.bodies is not None and len(lock._robots.bodies) == n
    assert ends >= 3
    lock.close()
    sync.close()


def test_the_batch_is_one_whatever_the_bumps() -> None:
    """Under random actions sub-envs end and restart at different steps, yet every step runs
    the one SimBodies of all num_envs rows (restarted in place, not split into cohorts)."""
    envs = KheperaVectorEnv(8, "challenging", steps=400)
    envs.reset(seed=3)
    first = envs._robots.bodies
    rng = np.random.default_rng(1)
    ended = 0
    for _ in range(300):
        _, _, terminated, truncated, _ = envs.step(rng.uniform(0.2, 1.0, (8, 2)))
        ended += int((terminated | truncated).sum())
        assert envs._robots.bodies is first and len(first) == 8
    assert ended >= 8
    envs.close()


def test_a_closed_vector_env_refuses_to_step() -> None:
    """After close(), step() and reset() raise Gymnasium's ClosedEnvironmentError (they used
    to return zeros for ever)."""
    envs = KheperaVectorEnv(2, "simple", steps=5)
    envs.reset(seed=0)
    envs.step(np.zeros((2, 2)))
    envs.close()
    with pytest.raises(ClosedEnvironmentError, match="closed"):
        envs.step(np.zeros((2, 2)))
    with pytest.raises(ClosedEnvironmentError, match="closed"):
        envs.reset(seed=0)


def test_make_vec_passes_the_autoreset_mode() -> None:
    """gym.make_vec(..., autoreset_mode=SAME_STEP) builds the lockstep env in that mode and
    says so in its metadata (Gymnasium's vector wrappers read it there)."""
    import gymnasium as gym

    envs = gym.make_vec("ens3/Khepera-v0", num_envs=2, steps=3,
                        autoreset_mode=AutoresetMode.SAME_STEP)
    assert envs.metadata["autoreset_mode"] == AutoresetMode.SAME_STEP
    envs.reset(seed=0)
    for _ in range(2):
        envs.step(np.zeros((2, 2)))
    _, _, _, truncated, infos = envs.step(np.zeros((2, 2)))
    assert truncated.all() and infos["_final_obs"].all()
    assert infos["episode"].tolist() == [1, 1]  # the next episodes have begun
    envs.close()
