"""The lockstep vector env as a Stable-Baselines3 ``VecEnv`` (``pip install 'ens3[sb3]'``).

SB3 takes its own ``VecEnv`` class, not Gymnasium's vector envs, and resets an ended
sub-env in the same step (the final observation in ``info["terminal_observation"]``,
``info["TimeLimit.truncated"]`` when the episode ran out of steps rather than bumped). This
adapter runs :class:`ens3.gym.KheperaVectorEnv` with ``AutoresetMode.SAME_STEP`` — so no
junk transition per episode — and speaks SB3's contract::

    from stable_baselines3 import PPO
    from ens3.gym.sb3 import KheperaVecEnv

    venv = KheperaVecEnv(8, world="challenging", steps=500)
    PPO("MlpPolicy", venv).learn(100_000)

Seeds follow both libraries' rule: ``venv.seed(S)`` then ``reset()`` gives sub-env i episode
0 of ``ens3 evaluate --seed S+i``, later episodes the next ones of that seed. Observations
are float32 by default (what SB3's policies take); the simulation is ens3's, bit for bit.
Only this module imports stable_baselines3 (and through it torch).
"""

from __future__ import annotations

from collections.abc import Iterable, Sequence
from typing import Any

import numpy as np

try:
    from stable_baselines3.common.vec_env.base_vec_env import VecEnv
except ImportError as exc:  # pragma: no cover - depends on the installed extras
    raise ImportError("ens3.gym.sb3 needs Stable-Baselines3: pip install 'ens3[sb3]'") from exc
from gymnasium.vector import AutoresetMode

from ens3.common.robot import RobotConfig
from ens3.gym.env import KheperaVectorEnv, TaskArg, WorldArg


class KheperaVecEnv(VecEnv):
    """``num_envs`` simulated Kheperas in one lockstep batch, as an SB3 ``VecEnv``; the
    arguments are :class:`KheperaVectorEnv`'s."""

    def __init__(self, num_envs: int = 1, world: WorldArg | Sequence[WorldArg] = "challenging",
                 task: TaskArg = "obstacle", steps: int | None = None,
                 robot: RobotConfig | None = None, dtype: Any = np.float32):
        self.venv = KheperaVectorEnv(num_envs, world, task, steps, robot,
                                     autoreset_mode=AutoresetMode.SAME_STEP, dtype=dtype)
        self.render_mode = None
        super().__init__(num_envs, self.venv.single_observation_space,
                         self.venv.single_action_space)
        self._actions: np.ndarray | None = None

    def reset(self) -> np.ndarray:
        seeds = None if all(s is None for s in self._seeds) else list(self._seeds)
        obs, infos = self.venv.reset(seed=seeds)
        self.reset_infos = [{"seed": infos["seed"][i], "episode": infos["episode"][i]}
                            for i in range(self.num_envs)]
        self._reset_seeds()
        self._reset_options()
        return obs

    def step_async(self, actions: np.ndarray) -> None:
        self._actions = np.asarray(actions)

    def step_wait(self) -> tuple[np.ndarray, np.ndarray, np.ndarray, list[dict[str, Any]]]:
        if self._actions is None:
            raise RuntimeError("step_wait() without step_async(actions)")
        obs, rewards, terminated, truncated, infos = self.venv.step(self._actions)
        self._actions = None
        dones = terminated | truncated
        out: list[dict[str, Any]] = [{} for _ in range(self.num_envs)]
        for i in np.flatnonzero(dones).tolist():
            out[i] = {"terminal_observation": infos["final_obs"][i],
                      "TimeLimit.truncated": bool(truncated[i] and not terminated[i]),
                      "seed": infos["seed"][i], "episode": infos["episode"][i]}
        return obs, rewards.astype(np.float32), dones, out

    def close(self) -> None:
        self.venv.close()

    def get_attr(self, attr_name: str, indices: Any = None) -> list[Any]:
        """The attribute of the one lockstep env, once per sub-env asked for."""
        value = getattr(self.venv, attr_name) if attr_name != "render_mode" else None
        return [value for _ in self._indices(indices)]

    def set_attr(self, attr_name: str, value: Any, indices: Any = None) -> None:
        setattr(self.venv, attr_name, value)

    def env_method(self, method_name: str, *method_args: Any, indices: Any = None,
                   **method_kwargs: Any) -> list[Any]:
        method = getattr(self.venv, method_name)
        return [method(*method_args, **method_kwargs) for _ in self._indices(indices)]

    def env_is_wrapped(self, wrapper_class: type, indices: Any = None) -> list[bool]:
        return [False for _ in self._indices(indices)]

    def get_images(self) -> Sequence[np.ndarray | None]:
        return [None] * self.num_envs  # pictures: KheperaEnv(render_mode="rgb_array")

    def _indices(self, indices: Any) -> Iterable[int]:
        return list(self._get_indices(indices))
