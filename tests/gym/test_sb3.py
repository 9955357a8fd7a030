"""Stable-Baselines3 on ens3's environments (skipped, with the reason, without SB3: the test
extra installs it with the CPU build of torch).

Rules checked: ``ens3.gym.sb3.KheperaVecEnv`` keeps SB3's ``VecEnv`` contract exactly as
SB3's own ``DummyVecEnv`` of ``KheperaEnv``s does — the same observations, rewards, dones,
``terminal_observation`` and ``TimeLimit.truncated`` infos, step for step through bumps and
time-outs, after ``seed(S)`` — so SB3's algorithms see the same transitions (and none
extra); SB3's own ``check_env`` passes on ``KheperaEnv``; PPO trains on the adapter.
"""

from __future__ import annotations

import warnings

import numpy as np
import pytest

sb3 = pytest.importorskip("stable_baselines3", reason="Stable-Baselines3 is not installed "
                          "(pip install 'ens3[sb3]')")

from stable_baselines3.common.env_checker import check_env  # noqa: E402
from stable_baselines3.common.vec_env import DummyVecEnv  # noqa: E402

from ens3.gym import KheperaEnv  # noqa: E402
from ens3.gym.sb3 import KheperaVecEnv  # noqa: E402

WORLDS = ["simple", "open_arena", "challenging"]


def test_adapter_is_a_dummy_vec_env_of_single_envs() -> None:
    """Same seeds, same random actions: the adapter and DummyVecEnv agree on every array and
    every ended episode's info, over episodes that bump and episodes that time out."""
    ours = KheperaVecEnv(3, WORLDS, steps=60)
    ref = DummyVecEnv([lambda w=w: KheperaEnv(w, steps=60, dtype=np.float32)  # type: ignore[misc]
                       for w in WORLDS])
    ours.seed(7)
    ref.seed(7)
    assert np.array_equal(ours.reset(), ref.reset())
    rng = np.random.default_rng(0)
    ended = {"bump": 0, "time": 0}
    for t in range(200):
        action = rng.uniform(-0.2, 1.0, (3, 2)).astype(np.float32)
        got, want = ours.step(action), ref.step(action)
        for x, y in zip(got[:3], want[:3], strict=True):
            assert x.dtype == y.dtype and np.array_equal(x, y), t
        for i in np.flatnonzero(got[2]):
            a, b = got[3][i], want[3][i]
            assert np.array_equal(a["terminal_observation"], b["terminal_observation"])
            assert a["TimeLimit.truncated"] == b.get("TimeLimit.truncated", False)
            ended["time" if a["TimeLimit.truncated"] else "bump"] += 1
    assert min(ended.values()) > 0, ended
    ours.close()
    ref.close()


def test_sb3_check_env_and_ppo_train_on_it() -> None:
    """SB3's check_env passes on a float32 KheperaEnv without a warning; PPO runs a couple
    of updates on the adapter (its rollout buffer fills, the policy acts)."""
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        check_env(KheperaEnv("simple", steps=50, dtype=np.float32))
    from stable_baselines3 import PPO

    venv = KheperaVecEnv(4, "simple", steps=50)
    model = PPO("MlpPolicy", venv, n_steps=16, batch_size=32, n_epochs=1, seed=0, device="cpu")
    model.learn(total_timesteps=64)
    action, _ = model.predict(venv.reset(), deterministic=True)
    assert action.shape == (4, 2)
    venv.close()
