"""The simulated Khepera as Gymnasium environments, on ens3's own episode loop.

Both environments step the robots with ``ens3.worker.episode.Lockstep`` — the loop ``ens3
evaluate`` and every worker run — so an episode here is an ens3 episode to the last bit:

* **observation** — the network inputs exactly as ens3's networks get them (8 proximity
  ``2·raw/max − 1`` in [−1, 1], then for phototaxis 8 light ``(raw − dark)/gain`` in [−1, 0]);
* **action** — the two wheel commands (left, right) in [−1, 1] (clipped; a network's outputs
  are ``tanh``, always inside);
* **reward** — the step's term of the task's fitness: eq. (2) from the action, eq. (3) from the
  light of the observation the action answered. Summed in step order from 0.0 the rewards are
  ens3's episode fitness, bit for bit. Network cost terms (``cost_neuron``, ``cost_synapse``)
  are not the environment's: they price the policy, once per individual — ens3's fitness of a
  network is the mean of its returns minus ``task.network_cost(hidden, synapses)``;
* **terminated** — a bump, as in ens3 (contact, or a raw IR reading at or above ``bump_ir`` in
  the observation acted on); **truncated** — the episode's T steps are done without one.

Seeds: ``reset(seed=S)`` plays episode 0 of ``ens3 evaluate --seed S`` and each later
``reset()`` the next episode of that seed (``info`` names them: ``ens3 replay --seed S
--episode K`` draws it). The vector env follows Gymnasium's rule — sub-env i as if reset with
``S + i`` — so it equals a ``SyncVectorEnv`` of ``KheperaEnv`` step for step, with the
next-step autoreset.

The vector env runs its robots in cohorts: the sub-envs reset together share one lockstep
batch (one compiled call per step for all of them); a sub-env that autoresets starts a new
cohort with the others that reset on the same step. When every episode runs its full length,
the whole batch stays one cohort.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import gymnasium as gym
import numpy as np
from gymnasium import spaces
from gymnasium.error import ResetNeeded
from gymnasium.vector import AutoresetMode, VectorEnv
from gymnasium.vector.utils import batch_space

from ens3.common.errors import Ens3Error, validated
from ens3.common.robot import RobotConfig
from ens3.common.seeding import cli_episode_seed
from ens3.common.task import TaskConfig
from ens3.common.world import World, load_world
from ens3.worker.episode import Lockstep
from ens3.worker.evaluate import MAX_BATCH, StartDegrees, start_pose
from ens3.worker.sim.khepera import SimBodies

WorldArg = str | Path | World
TaskArg = str | TaskConfig
MAX_ENVS = 4 * MAX_BATCH  # sub-envs of one vector env at most (memory: about 60 kB each)


def make_task(task: TaskArg, steps: int | None) -> TaskConfig:
    """``task`` as a config: ``"obstacle"``, ``"phototaxis"`` or a ``TaskConfig``; ``steps``
    (if given) the episode length T."""
    if isinstance(task, str):
        if task not in ("obstacle", "phototaxis"):
            raise Ens3Error(f"task: {task!r} is not one of obstacle, phototaxis")
        task = TaskConfig(kind="obstacle" if task == "obstacle" else "phototaxis")
    if steps is not None:
        task = validated(TaskConfig, {**task.model_dump(), "steps": steps}, "task")
    return task


def observation_space(task: TaskConfig, robot: RobotConfig) -> spaces.Box:
    """Where the inputs lie: the bounds are the preprocessing of the extreme raw readings."""
    top = robot.ir_max * (2.0 / robot.ir_max) - 1.0  # the input of a reading at ir_max
    low, high = [-1.0] * 8, [top] * 8
    if task.kind == "phototaxis":
        low, high = [*low, *[-1.0] * 8], [*high, *[0.0] * 8]
    return spaces.Box(np.array(low), np.array(high), dtype=np.float64)


ACTION_SPACE = spaces.Box(-1.0, 1.0, (2,), dtype=np.float64)


@dataclass
class _Cohort:
    """Sub-envs reset together: one lockstep batch; ``slots[e]`` is episode e's sub-env."""

    lock: Lockstep
    slots: np.ndarray
    bodies: SimBodies  # the lock's, taken apart when the cohort ends (SimBodies.close)


class _Robots:
    """The robots of ``n`` sub-envs, in cohorts: what both environments step."""

    def __init__(self, worlds: Sequence[World], robot: RobotConfig, task: TaskConfig):
        self.worlds, self.robot, self.task = list(worlds), robot, task
        self.cohorts: list[_Cohort] = []
        self.running = np.zeros(len(worlds), dtype=bool)

    def start(self, slots: np.ndarray, seeds: Sequence[int],
              starts: Sequence[StartDegrees | None]) -> np.ndarray:
        """New episodes in these sub-envs (none of them running): their first observations."""
        rngs = [np.random.default_rng(seed) for seed in seeds]
        worlds = [self.worlds[i].for_episode(seed) for i, seed in zip(slots.tolist(), seeds,
                                                                        strict=True)]
        poses = [start_pose(w, s, g) for w, s, g in zip(worlds, starts, rngs, strict=True)]
        bodies = SimBodies(worlds, self.robot, rngs, poses)
        lock = Lockstep(bodies, self.task)
        self.cohorts.append(_Cohort(lock, slots.copy(), bodies))
        self.running[slots] = True
        return lock.sense().copy()

    def step(self, actions: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
        """One step of every running sub-env (``actions`` (n, 2), one row per sub-env; rows of
        the others are ignored): observations, rewards, terminated, truncated, zeros for the
        sub-envs not running. An episode that ends leaves its cohort after its last
        observation is read."""
        n = len(self.worlds)
        obs = np.zeros((n, self.task.inputs))
        rewards = np.zeros(n)
        terminated, truncated = np.zeros(n, dtype=bool), np.zeros(n, dtype=bool)
        for cohort in self.cohorts:
            lock = cohort.lock
            slots = cohort.slots[lock.live]
            terms, bumped, ended = lock.act(actions[slots])
            obs[slots] = lock.sense()
            rewards[slots], terminated[slots] = terms, bumped
            truncated[slots] = ended & ~bumped
            if ended.any():
                lock.drop(np.flatnonzero(ended))
                self.running[slots[ended]] = False
        for cohort in self.cohorts:
            if not cohort.lock.live.size:
                cohort.bodies.close()
        self.cohorts = [c for c in self.cohorts if c.lock.live.size]
        return obs, rewards, terminated, truncated

    def close(self) -> None:
        for cohort in self.cohorts:
            cohort.bodies.stop()
            cohort.bodies.close()
        self.cohorts = []
        self.running[:] = False


def _actions(actions: Any, shape: tuple[int, ...]) -> np.ndarray:
    """The wheel commands as float64 of ``shape``, clipped to [−1, 1]; ValueError otherwise."""
    try:
        a = np.asarray(actions, dtype=np.float64)
    except (TypeError, ValueError):
        raise ValueError(f"action: expected numbers of shape {shape}, got {actions!r}") from None
    if a.shape != shape:
        raise ValueError(f"action: expected shape {shape} (left, right wheel), got {a.shape}")
    if not np.isfinite(a).all():
        raise ValueError("action: wheel commands must be finite numbers in [-1, 1]")
    return np.clip(a, -1.0, 1.0)


def _seed(seed: Any) -> int:
    if isinstance(seed, bool) or not isinstance(seed, int | np.integer) or seed < 0:
        raise ValueError(f"seed: expected an integer ≥ 0, got {seed!r}")
    return int(seed)


class _Seeds:
    """Each sub-env's seed S and episode k: its episodes are those of ``ens3 evaluate --seed S``."""

    def __init__(self, n: int):
        self.base: list[int | None] = [None] * n
        self.episode = [0] * n

    def reset(self, i: int, seed: int | None, draw: np.random.Generator) -> int:
        """Sub-env i starts an episode: with ``seed``, episode 0 of it; without, the next."""
        if seed is not None:
            self.base[i], self.episode[i] = _seed(seed), 0
        elif self.base[i] is None:
            self.base[i], self.episode[i] = int(draw.integers(2**63)), 0
        else:
            self.episode[i] += 1
        return cli_episode_seed(self.base[i], self.episode[i])  # type: ignore[arg-type]

    def info(self, i: int) -> dict[str, Any]:
        return {"seed": self.base[i], "episode": self.episode[i]}


def _world(world: WorldArg) -> World:
    return world if isinstance(world, World) else load_world(str(world))


def _worlds(world: WorldArg | Sequence[WorldArg], n: int) -> list[World]:
    """One world for every sub-env, or one each: a built-in name, a TOML file or a World."""
    if isinstance(world, str | Path | World):
        return [_world(world)] * n
    items = list(world)
    if len(items) != n:
        raise ValueError(f"world: {len(items)} worlds for {n} sub-envs (give one, or one each)")
    return [_world(w) for w in items]


class KheperaEnv(gym.Env[np.ndarray, np.ndarray]):
    """One simulated Khepera in an ens3 world (module docstring: spaces, reward, seeds).

    ``reset(options={"start": (x_mm, y_mm, theta_deg)})`` starts there (as ``ens3 evaluate
    --start``) instead of a pose drawn from the world.
    """

    metadata: dict[str, Any] = {"render_modes": []}  # noqa: RUF012 (gymnasium's attribute)

    def __init__(self, world: WorldArg = "challenging", task: TaskArg = "obstacle",
                 steps: int | None = None, robot: RobotConfig | None = None):
        self.task = make_task(task, steps)
        self.robot = robot or RobotConfig()
        self.world = _worlds(world, 1)[0]
        self.observation_space = observation_space(self.task, self.robot)
        self.action_space = ACTION_SPACE
        self._robots = _Robots([self.world], self.robot, self.task)
        self._seeds = _Seeds(1)

    def reset(self, *, seed: int | None = None,
              options: dict[str, Any] | None = None) -> tuple[np.ndarray, dict[str, Any]]:
        super().reset(seed=seed)
        start = _start(options)
        self._robots.close()
        episode_seed = self._seeds.reset(0, seed, self.np_random)
        obs = self._robots.start(np.array([0]), [episode_seed], [start])
        return obs[0], self._seeds.info(0)

    def step(self, action: np.ndarray) -> tuple[np.ndarray, float, bool, bool, dict[str, Any]]:
        if not self._robots.running[0]:
            raise ResetNeeded("the episode is over (or never began): call reset()")
        obs, rewards, terminated, truncated = self._robots.step(_actions(action, (2,))[None])
        return obs[0], float(rewards[0]), bool(terminated[0]), bool(truncated[0]), {}

    def close(self) -> None:
        self._robots.close()
        super().close()


def _start(options: dict[str, Any] | None) -> StartDegrees | None:
    options = dict(options or {})
    start = options.pop("start", None)
    if options:
        raise ValueError(f"options: unknown key(s) {', '.join(map(repr, options))} (known: 'start')")
    if start is None:
        return None
    try:
        x, y, theta = (float(v) for v in start)
    except (TypeError, ValueError):
        raise ValueError(f"options: start: expected (x mm, y mm, theta degrees), got {start!r}") \
            from None
    return x, y, theta


class KheperaVectorEnv(VectorEnv[np.ndarray, np.ndarray, np.ndarray]):
    """``num_envs`` simulated Kheperas stepped in lockstep, with the next-step autoreset: the
    step after an episode ends starts that sub-env's next episode (its action is ignored,
    reward 0, not terminated, not truncated). ``world`` is one world for all, or one per
    sub-env."""

    metadata: dict[str, Any] = {  # noqa: RUF012 (gymnasium's attribute)
        "render_modes": [], "autoreset_mode": AutoresetMode.NEXT_STEP}

    def __init__(self, num_envs: int = 1, world: WorldArg | Sequence[WorldArg] = "challenging",
                 task: TaskArg = "obstacle", steps: int | None = None,
                 robot: RobotConfig | None = None):
        if isinstance(num_envs, bool) or not isinstance(num_envs, int) \
                or not 1 <= num_envs <= MAX_ENVS:
            raise ValueError(f"num_envs: expected 1..{MAX_ENVS}, got {num_envs!r}")
        self.num_envs = num_envs
        self.task = make_task(task, steps)
        self.robot = robot or RobotConfig()
        self.worlds = _worlds(world, num_envs)
        self.single_observation_space = observation_space(self.task, self.robot)
        self.single_action_space = ACTION_SPACE
        self.observation_space = batch_space(self.single_observation_space, num_envs)
        self.action_space = batch_space(self.single_action_space, num_envs)
        self._robots = _Robots(self.worlds, self.robot, self.task)
        self._seeds = _Seeds(num_envs)
        self._autoreset = np.zeros(num_envs, dtype=bool)
        self._started = False

    def reset(self, *, seed: int | Sequence[int | None] | None = None,
              options: dict[str, Any] | None = None) -> tuple[np.ndarray, dict[str, Any]]:
        """Every sub-env starts a new episode; ``seed`` S gives sub-env i the seed S + i, a
        list one seed (or None) each. ``options`` takes no keys."""
        seeds = self._sub_seeds(seed)
        super().reset(seed=seed if isinstance(seed, int) else None)
        if options:
            raise ValueError(f"options: unknown key(s) {', '.join(map(repr, options))}")
        self._robots.close()
        slots = np.arange(self.num_envs)
        obs = self._start(slots, seeds)
        infos: dict[str, Any] = {}
        for i in range(self.num_envs):
            infos = self._add_info(infos, self._seeds.info(i), i)
        self._autoreset[:] = False
        self._started = True
        return obs, infos

    def step(self, actions: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray,
                                                 dict[str, Any]]:
        if not self._started:
            raise ResetNeeded("call reset() before step()")
        a = _actions(actions, (self.num_envs, 2))
        obs, rewards, terminated, truncated = self._robots.step(a)
        infos: dict[str, Any] = {}
        restart = np.flatnonzero(self._autoreset)
        if restart.size:
            obs[restart] = self._start(restart, [None] * restart.size)
            for i in restart.tolist():
                infos = self._add_info(infos, self._seeds.info(i), i)
        self._autoreset = terminated | truncated
        return obs, rewards, terminated, truncated, infos

    @property
    def batches(self) -> int:
        """How many lockstep batches (cohorts) a step runs now: 1 after ``reset``, more after
        autoresets on different steps."""
        return len(self._robots.cohorts)

    def close_extras(self, **kwargs: Any) -> None:
        self._robots.close()

    def _start(self, slots: np.ndarray, seeds: Sequence[int | None]) -> np.ndarray:
        episode_seeds = [self._seeds.reset(i, s, self.np_random)
                         for i, s in zip(slots.tolist(), seeds, strict=True)]
        return self._robots.start(slots, episode_seeds, [None] * len(slots))

    def _sub_seeds(self, seed: int | Sequence[int | None] | None) -> list[int | None]:
        if seed is None:
            return [None] * self.num_envs
        if isinstance(seed, int | np.integer) and not isinstance(seed, bool):
            return [_seed(seed) + i for i in range(self.num_envs)]
        if isinstance(seed, str | bytes) or not isinstance(seed, Sequence):
            raise ValueError(f"seed: expected an integer, a list of {self.num_envs} or None, "
                             f"got {seed!r}")
        if len(seed) != self.num_envs:
            raise ValueError(f"seed: {len(seed)} seeds for {self.num_envs} sub-envs")
        return [None if s is None else _seed(s) for s in seed]
