"""The simulated Khepera as Gymnasium environments, on ens3's own episode loop.

Both environments step the robots with ``ens3.worker.episode.Lockstep`` — the loop ``ens3
evaluate`` and every worker run — so an episode here is an ens3 episode to the last bit:

* **observation** — the network inputs exactly as ens3's networks get them (8 proximity
  ``2·raw/max − 1`` in [−1, 1], then for phototaxis 8 light ``(raw − dark)/gain`` in [−1, 0]);
* **action** — the two wheel commands (left, right) in [−1, 1]; a command outside is clipped
  to the range (it drives and scores as ±1), a non-finite one is a ValueError (a network's
  outputs are ``tanh``, always inside);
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

The vector env runs all its robots in one lockstep batch whatever the bumps: an ended
sub-env is restarted in place (``ens3/gym/slots.py``), one compiled call per kernel and step
for all of them. Autoreset: next-step (Gymnasium's default) or same-step
(``autoreset_mode=AutoresetMode.SAME_STEP``: the final observation in ``info["final_obs"]``).

Options: ``render_mode="rgb_array"`` (``render()`` is an (H, W, 3) uint8 picture: arena,
robot, IR rays, lamps, path so far; ``ens3/gym/render.py``) or ``"human"`` (the same in a
matplotlib window); ``dtype=np.float32`` for float32 spaces and observations (the
simulation itself stays float64, an action is widened exactly, so only the observations are
rounded); ``spec.max_episode_steps`` is the episode length T. Environments pickle and
deep-copy at any step, and a copy goes on exactly as the original would.
"""

from __future__ import annotations

import dataclasses
from collections.abc import Sequence
from pathlib import Path
from typing import Any

import gymnasium as gym
import numpy as np
from gymnasium import spaces
from gymnasium.envs.registration import EnvSpec
from gymnasium.error import ClosedEnvironmentError, ResetNeeded
from gymnasium.vector import AutoresetMode, VectorEnv
from gymnasium.vector.utils import batch_space

from ens3.common.errors import Ens3Error, validated
from ens3.common.robot import RobotConfig
from ens3.common.seeding import cli_episode_seed
from ens3.common.task import TaskConfig
from ens3.common.world import World, load_world
from ens3.gym.slots import Slots
from ens3.worker.evaluate import MAX_BATCH, StartDegrees

WorldArg = str | Path | World
TaskArg = str | TaskConfig
MAX_ENVS = 4 * MAX_BATCH  # sub-envs of one vector env at most (memory: about 60 kB each)
RENDER_MODES = ["human", "rgb_array"]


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


def _dtype(dtype: Any) -> type[np.floating[Any]]:
    kind = np.dtype(dtype).type if dtype in (np.float32, np.float64, "float32", "float64") \
        else None
    if kind is None:
        raise ValueError(f"dtype: expected np.float32 or np.float64, got {dtype!r}")
    return kind


def observation_space(task: TaskConfig, robot: RobotConfig,
                      dtype: Any = np.float64) -> spaces.Box:
    """Where the inputs lie: the bounds are the preprocessing of the extreme raw readings."""
    top = robot.ir_max * (2.0 / robot.ir_max) - 1.0  # the input of a reading at ir_max
    low, high = [-1.0] * 8, [top] * 8
    if task.kind == "phototaxis":
        low, high = [*low, *[-1.0] * 8], [*high, *[0.0] * 8]
    kind = _dtype(dtype)
    return spaces.Box(np.array(low, dtype=kind), np.array(high, dtype=kind), dtype=kind)


def action_space(dtype: Any = np.float64) -> spaces.Box:
    """Two wheel commands in [−1, 1] (outside: clipped)."""
    return spaces.Box(-1.0, 1.0, (2,), dtype=_dtype(dtype))


ACTION_SPACE = action_space()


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


def _with_length(spec: EnvSpec | None, steps: int) -> EnvSpec | None:
    """``gym.make`` sets a spec without ``max_episode_steps`` (no TimeLimit wrapper: the env
    ends its episodes itself); the spec tells the length all the same."""
    return None if spec is None else dataclasses.replace(spec, max_episode_steps=steps)


class _EpisodeSpec:
    """The spec property both environments share: Gymnasium's spec, its length the task's."""

    task: TaskConfig

    @property
    def spec(self) -> EnvSpec | None:
        """Gymnasium's spec, with ``max_episode_steps`` = the episode length T."""
        return self.__dict__.get("_spec")

    @spec.setter
    def spec(self, value: EnvSpec | None) -> None:
        self._spec = _with_length(value, self.task.steps)


class KheperaEnv(_EpisodeSpec, gym.Env[np.ndarray, np.ndarray]):
    """One simulated Khepera in an ens3 world (module docstring: spaces, reward, seeds).

    ``reset(options={"start": (x_mm, y_mm, theta_deg)})`` starts there (as ``ens3 evaluate
    --start``) instead of a pose drawn from the world.
    """

    metadata: dict[str, Any] = {"render_modes": RENDER_MODES, "render_fps": 10}  # noqa: RUF012

    def __init__(self, world: WorldArg = "challenging", task: TaskArg = "obstacle",
                 steps: int | None = None, robot: RobotConfig | None = None,
                 render_mode: str | None = None, dtype: Any = np.float64,
                 render_width: int = 480):
        """``world``: a built-in name, a world TOML file or a ``World``; ``task``:
        ``"obstacle"`` (eq. 2), ``"phototaxis"`` (eq. 3; the world needs lamps) or a
        ``TaskConfig``; ``steps``: the episode length T (default the task's, 2000);
        ``robot``: a ``RobotConfig`` (default the Khepera of docs/robot.md);
        ``render_mode``: None, ``"rgb_array"`` or ``"human"``; ``dtype``: ``np.float64``
        (ens3's inputs bit for bit) or ``np.float32`` for the spaces and observations;
        ``render_width``: pixels across a frame."""
        self.task = make_task(task, steps)
        self.robot = robot or RobotConfig()
        self.world = _worlds(world, 1)[0]
        if render_mode is not None and render_mode not in RENDER_MODES:
            raise ValueError(f"render_mode: expected one of {RENDER_MODES} or None, "
                             f"got {render_mode!r}")
        self.render_mode = render_mode
        self.dtype = _dtype(dtype)
        self.observation_space = observation_space(self.task, self.robot, self.dtype)
        self.action_space = action_space(self.dtype)
        self.metadata = {**self.metadata, "render_fps": round(1.0 / self.robot.dt)}
        self._robots = Slots([self.world], self.robot, self.task)
        self._seeds = _Seeds(1)
        self._render_width = render_width
        self._canvas: Any = None  # ens3.gym.render.Canvas, made on the first render
        self._path: list[tuple[float, float]] = []
        self._window: Any = None  # the "human" mode's matplotlib figure

    def reset(self, *, seed: int | None = None,
              options: dict[str, Any] | None = None) -> tuple[np.ndarray, dict[str, Any]]:
        """Start an episode: with ``seed`` S, episode 0 of ``ens3 evaluate --seed S``;
        without, the next episode of the last seed (a random seed the first time).
        ``options={"start": (x_mm, y_mm, theta_deg)}`` fixes the start pose. Returns the
        first observation and ``{"seed": S, "episode": k}``."""
        super().reset(seed=seed)
        start = _start(options)
        episode_seed = self._seeds.reset(0, seed, self.np_random)
        obs = self._robots.start(np.array([0]), [episode_seed], [start])
        self._path = [self._position()]
        if self._canvas is not None:
            self._canvas.clear_path()
        if self.render_mode == "human":
            self.render()
        return obs[0].astype(self.dtype), self._seeds.info(0)

    def step(self, action: np.ndarray) -> tuple[np.ndarray, float, bool, bool, dict[str, Any]]:
        """Drive the wheels with ``action`` (left, right in [−1, 1]; clipped) for one control
        step: the next observation, the step's fitness term as reward, terminated (a bump),
        truncated (T steps done without one), ``{}``."""
        if not self._robots.running[0]:
            raise ResetNeeded("the episode is over (or never began): call reset()")
        a = _actions(action, (2,))[None]
        rewards, terminated, truncated = self._robots.act(a, np.ones(1, dtype=bool))
        obs = self._robots.sense()
        self._path.append(self._position())
        if self.render_mode == "human":
            self.render()
        return obs[0].astype(self.dtype, copy=False), float(rewards[0]), bool(terminated[0]), \
            bool(truncated[0]), {}

    def render(self) -> np.ndarray | None:
        """``"rgb_array"``: the episode now as an (H, W, 3) uint8 picture (arena, robot, IR
        rays, lamps, path so far); ``"human"``: the same in a window; None without a mode."""
        if self.render_mode is None:
            gym.logger.warn("render() without a render_mode: make the env with "
                            "render_mode='rgb_array'")
            return None
        frame = self._frame()
        if self.render_mode == "human":
            from ens3.gym.window import show

            self._window = show(self._window, frame, self.metadata["render_fps"])
            return None
        return frame

    def close(self) -> None:
        """Free the simulation (and close the window of ``"human"`` mode); step() is then
        refused, reset() starts afresh."""
        self._robots.close()
        if self._window is not None:
            from ens3.gym.window import close

            close(self._window)
            self._window = None
        super().close()

    def __getstate__(self) -> dict[str, Any]:
        """Everything but the ``"human"`` window (a copy opens its own when it renders)."""
        return {**self.__dict__, "_window": None}

    def _position(self) -> tuple[float, float]:
        bodies = self._robots.bodies
        assert bodies is not None
        x, y, _ = bodies.poses()[0].tolist()
        return x, y

    def _frame(self) -> np.ndarray:
        from ens3.gym.render import Canvas

        if self._canvas is None:
            self._canvas = Canvas(self.world, self.robot, self._render_width)
        bodies = self._robots.bodies
        if bodies is None:  # never reset: the world alone
            return self._canvas.frame(self.world, (-1e9, -1e9, 0.0), [], None,
                                      self.world.lamp_positions(0.0), [])
        return self._canvas.frame(bodies.world(0), bodies.poses()[0].tolist(), self._path,
                                  self._robots.prox[0], bodies.lamp_positions(0),
                                  bodies.movable_poses(0))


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


class KheperaVectorEnv(_EpisodeSpec, VectorEnv[np.ndarray, np.ndarray, np.ndarray]):
    """``num_envs`` simulated Kheperas stepped in one lockstep batch. ``world`` is one world
    for all, or one per sub-env.

    Autoreset (``autoreset_mode``): ``AutoresetMode.NEXT_STEP`` (the default) — the step
    after an episode ends starts that sub-env's next episode (its action is ignored, reward
    0, not terminated, not truncated); ``AutoresetMode.SAME_STEP`` — the step that ends an
    episode returns the next episode's first observation, the last one of the ended episode
    in ``info["final_obs"]``. Either way ``info["seed"]``/``info["episode"]`` name a
    restarted sub-env's new episode."""

    metadata: dict[str, Any] = {  # noqa: RUF012 (gymnasium's attribute)
        "render_modes": [], "autoreset_mode": AutoresetMode.NEXT_STEP}

    def __init__(self, num_envs: int = 1, world: WorldArg | Sequence[WorldArg] = "challenging",
                 task: TaskArg = "obstacle", steps: int | None = None,
                 robot: RobotConfig | None = None,
                 autoreset_mode: AutoresetMode | str = AutoresetMode.NEXT_STEP,
                 dtype: Any = np.float64):
        """As :class:`KheperaEnv`'s arguments, with ``num_envs`` (1 … 1024) sub-envs and
        ``autoreset_mode`` (next-step or same-step, see the class)."""
        if isinstance(num_envs, bool) or not isinstance(num_envs, int) \
                or not 1 <= num_envs <= MAX_ENVS:
            raise ValueError(f"num_envs: expected 1..{MAX_ENVS}, got {num_envs!r}")
        mode = AutoresetMode(autoreset_mode) if isinstance(autoreset_mode, str) \
            else autoreset_mode
        if mode not in (AutoresetMode.NEXT_STEP, AutoresetMode.SAME_STEP):
            raise ValueError(f"autoreset_mode: next_step or same_step, got {autoreset_mode!r}")
        self.num_envs = num_envs
        self.autoreset_mode = mode
        self.metadata = {**self.metadata, "autoreset_mode": mode}
        self.task = make_task(task, steps)
        self.robot = robot or RobotConfig()
        self.worlds = _worlds(world, num_envs)
        self.dtype = _dtype(dtype)
        self.single_observation_space = observation_space(self.task, self.robot, self.dtype)
        self.single_action_space = action_space(self.dtype)
        self.observation_space = batch_space(self.single_observation_space, num_envs)
        self.action_space = batch_space(self.single_action_space, num_envs)
        self._robots = Slots(self.worlds, self.robot, self.task)
        self._seeds = _Seeds(num_envs)
        self._autoreset = np.zeros(num_envs, dtype=bool)
        self._started = False

    def reset(self, *, seed: int | Sequence[int | None] | None = None,
              options: dict[str, Any] | None = None) -> tuple[np.ndarray, dict[str, Any]]:
        """Every sub-env starts a new episode; ``seed`` S gives sub-env i the seed S + i, a
        list one seed (or None) each. ``options`` takes no keys."""
        self._check_open()
        seeds = self._sub_seeds(seed)
        super().reset(seed=seed if isinstance(seed, int) else None)
        if options:
            raise ValueError(f"options: unknown key(s) {', '.join(map(repr, options))}")
        slots = np.arange(self.num_envs)
        obs = self._start(slots, seeds)
        infos: dict[str, Any] = {}
        for i in range(self.num_envs):
            infos = self._add_info(infos, self._seeds.info(i), i)
        self._autoreset[:] = False
        self._started = True
        return obs.astype(self.dtype), infos

    def step(self, actions: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray,
                                                 dict[str, Any]]:
        """One control step of every sub-env (``actions`` (num_envs, 2), clipped to [−1, 1]);
        the autoreset as the class says."""
        self._check_open()
        if not self._started:
            raise ResetNeeded("call reset() before step()")
        a = _actions(actions, (self.num_envs, 2))
        restart = np.flatnonzero(self._autoreset)
        rewards, terminated, truncated = self._robots.act(a, ~self._autoreset)
        infos: dict[str, Any] = {}
        if restart.size:  # next-step mode: these ended last step, start now (unstepped)
            self._start(restart, [None] * restart.size, read=False)
        obs = self._robots.sense()
        for i in restart.tolist():
            infos = self._add_info(infos, self._seeds.info(i), i)
        ended = terminated | truncated
        if self.autoreset_mode == AutoresetMode.SAME_STEP:
            done = np.flatnonzero(ended)
            if done.size:
                final = obs[done].astype(self.dtype)
                obs[done] = self._start(done, [None] * done.size)
                for j, i in enumerate(done.tolist()):
                    infos = self._add_info(infos, {"final_obs": final[j], "final_info": {}}, i)
                    infos = self._add_info(infos, self._seeds.info(i), i)
        else:
            self._autoreset = ended
        return obs.astype(self.dtype, copy=False), rewards, terminated, truncated, infos

    def close_extras(self, **kwargs: Any) -> None:
        self._robots.close(for_good=True)

    def _check_open(self) -> None:
        if self._robots.closed:
            raise ClosedEnvironmentError("the vector env is closed: make a new one "
                                         "(step() and reset() after close() are refused)")

    def _start(self, slots: np.ndarray, seeds: Sequence[int | None],
               read: bool = True) -> np.ndarray:
        episode_seeds = [self._seeds.reset(i, s, self.np_random)
                         for i, s in zip(slots.tolist(), seeds, strict=True)]
        return self._robots.start(slots, episode_seeds, [None] * len(slots), read)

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
