"""The simulated Khepera, K at a time: :class:`worker.body.Bodies` on pymunk (docs/design.md §3).

Each control step the wheel commands (× max speed × per-wheel noise U[0.95, 1.05]) set each
disc's velocity exactly — the unicycle integrated over the step, so a pure turn stays on the
spot — and one ``space.step(dt)`` lets pymunk resolve contacts and push movable obstacles.
Robots in the same world share a space (they never collide with each other); a world with
movable obstacles gets a space per episode (``ens3/worker/sim/physics.py``).

The sensors are compiled loops over all K robots (``ens3/worker/sim/kernels.py``) on the capsule
tables of ``ens3/worker/sim/geometry.py``: the static capsules of every world in the batch side by
side (each robot looks at its own world's rows only) and each robot's movable obstacles at
their current poses.

Moving lamps (a lamp with a ``path``, docs/worlds.md): every row of a batch is at the same
control step, so a world's lamps are moved once per step, to where they are ``step · dt`` s
into the episode (``Light.position_at``), before the light sensors are read: a function of the
world and the step only, so an episode's lamps do not depend on its batch.

Random numbers: each episode has its own generator (seeded with the episode seed) and draws,
in this order, its start pose (if none is given) and then blocks of 256 rows of IR noise,
light noise and wheel noise, a new block of a kind when the last is used up — the same numbers
in the same order as an episode alone, so a batch never changes an episode's draws.
"""

from __future__ import annotations

from collections.abc import Callable, Sequence

import numpy as np
import pymunk

from ens3.common.robot import RobotConfig
from ens3.common.world import Box, Cylinder, World
from ens3.worker.body import Pose
from ens3.worker.sim import kernels
from ens3.worker.sim.geometry import world_primitives
from ens3.worker.sim.physics import Drive, add_robot, body_poses, build_space
from ens3.worker.sim.sensors import IRModel, LightModel, SensorLayout
from ens3.worker.trace import wheel_positions

CONTACT_TOLERANCE = 0.1  # mm: pymunk's default collision slop; closer than this is contact
BLOCK = 256  # control steps of noise drawn at a time
LIGHT_MAX = 1023.0  # the 10-bit converter's top, for a calibrated light reading

Start = tuple[float, float, float]  # x mm, y mm, theta rad
Mover = tuple[pymunk.Body, Box | Cylinder]  # a movable obstacle's body and what it is


def _calibrated(raw: np.ndarray, gains: list[float] | None, offsets: list[float] | None,
                top: float) -> np.ndarray:
    """Per-sensor gain and offset of a calibrated model (``ens3 calibrate``), clamped to
    0..top; the default model has neither and its readings pass untouched."""
    if gains is None and offsets is None:
        return raw
    out = raw * np.asarray(gains if gains is not None else 1.0) + \
        np.asarray(offsets if offsets is not None else 0.0)
    return np.clip(out, 0.0, top)


class _Stream:
    """One kind of noise for every row: blocks of ``BLOCK`` rows per episode's generator."""

    def __init__(self, rngs: list[np.random.Generator], draw: Callable[[np.random.Generator], np.ndarray]):
        self._draw = draw
        self.block = np.stack([draw(rng) for rng in rngs])  # (K, BLOCK, columns)
        self._next = 0

    def row(self, rngs: list[np.random.Generator]) -> np.ndarray:
        if self._next == BLOCK:
            self.block = np.stack([self._draw(rng) for rng in rngs])
            self._next = 0
        self._next += 1
        return self.block[:, self._next - 1]

    def keep(self, rows: np.ndarray) -> None:
        self.block = self.block[rows]


class SimBodies:
    """K simulated Kheperas, one per (world, generator, start) — the lockstep simulator."""

    def __init__(self, worlds: Sequence[World], robot: RobotConfig,
                 rngs: Sequence[np.random.Generator], starts: Sequence[Start | None] | None = None):
        k = len(worlds)
        if len(rngs) != k or (starts is not None and len(starts) != k):
            raise ValueError("one generator and one start per world")
        if any(w.drawn_lamps for w in worlds):
            raise ValueError("a lamp with a region: simulate World.for_episode(seed), not the file")
        self.config = robot
        self.rngs = list(rngs)
        poses = [s if s is not None else w.sample_start(g)
                 for w, g, s in zip(worlds, self.rngs, starts or [None] * k, strict=True)]
        layout = SensorLayout(robot)
        half = len(layout.rays) // 2  # the rays' starts, then their ends
        self._layout = layout
        self._sensors = np.ascontiguousarray(layout.positions)
        self._ends = np.ascontiguousarray(layout.rays[half:])
        self._headings = np.ascontiguousarray(layout.headings)
        self._ir, self._light = IRModel(robot), LightModel(robot)
        n, (lo, hi), sd, ln = layout.count, robot.wheel_noise, robot.ir_noise_sd, \
            robot.light_noise
        self._ir_noise = _Stream(self.rngs, lambda g: g.normal(0.0, sd, (BLOCK, n)))
        self._light_noise = _Stream(self.rngs, lambda g: g.uniform(1.0 - ln, 1.0 + ln, (BLOCK, n)))
        self._wheel_noise = _Stream(self.rngs, lambda g: g.uniform(lo, hi, (BLOCK, 2)))
        self._scenes = _Scenes(worlds)
        self._drive: Drive
        self._moving: _Moving
        self.scene: np.ndarray
        self._nearest: np.ndarray | None = None  # at the current poses, once computed
        self._build_physics(worlds, poses)
        self._left, self._right = np.zeros(k), np.zeros(k)
        self._step = 0  # control steps run; every row of a batch starts together (lockstep)
        self._contact = robot.radius + CONTACT_TOLERANCE
        self._pull_poses()

    def __len__(self) -> int:
        return len(self.scene)

    # --- Bodies interface ---------------------------------------------------------------

    def read_proximity(self) -> np.ndarray:
        """(K, 8) raw IR readings, 0..1023."""
        noise = self._ir_noise.row(self.rngs)
        sc, k = self._scenes, len(self)
        out, nearest = np.empty((k, self._layout.count)), np.empty(k)
        kernels.cast_ir(self.x, self.y, self.angle, self.scene, sc.seg, sc.lo, sc.hi,
                        self._moving.caps, self._sensors, self._ends, self._layout.reach,
                        self._ir.params, noise, out, nearest)
        self._nearest = nearest
        return _calibrated(out, self.config.ir_gains, self.config.ir_offsets, self.config.ir_max)

    def read_light(self) -> np.ndarray:
        """(K, 8) raw ambient-light readings (500 dark, lower is brighter)."""
        noise = self._light_noise.row(self.rngs)
        sc = self._scenes
        sc.move_lamps(self._step * self.config.dt)
        total = np.empty((len(self), self._layout.count))
        kernels.lamp_drops(self.x, self.y, self.angle, self.scene, sc.seg, sc.lo, sc.hi,
                           self._moving.caps, sc.lamps, sc.count, sc.lamp_seg, self._sensors,
                           self._headings, self._layout.radius, self._light.params, total)
        light = self._light.reading(total, noise)
        c = self.config
        return _calibrated(light, c.light_gains, c.light_offsets, LIGHT_MAX)

    def set_wheel_speeds(self, left: np.ndarray, right: np.ndarray) -> None:
        """Commands (K,) in (−1, 1), clipped at the next ``advance``, which applies them."""
        self._left, self._right = left, right

    def advance(self) -> None:
        """One control step: wheel noise, exact unicycle velocity, one physics step."""
        noise = self._wheel_noise.row(self.rngs)
        v = np.empty((len(self), 3))
        c = self.config
        if c.wheel_bias:  # a calibrated model's wheels (ens3 calibrate); none by default
            noise = noise * np.array([1.0 - c.wheel_bias, 1.0 + c.wheel_bias])
        kernels.wheel_velocities(self._left, self._right, noise, self.angle, c.speed_mm, c.dt,
                                 c.wheel_base, v)
        self._drive.step(v[:, 0], v[:, 1], v[:, 2], c.dt)
        self._step += 1
        self._pull_poses()

    def touching(self) -> np.ndarray:
        """(K,) bool: is the disc within contact distance of a wall or an obstacle?"""
        if self._nearest is None:
            sc = self._scenes
            self._nearest = np.empty(len(self))
            kernels.nearest_distance(self.x, self.y, self.scene, sc.seg, sc.lo, sc.hi,
                                     self._moving.caps, self._nearest)
        return self._nearest <= self._contact

    def poses(self) -> np.ndarray:
        """(K, 3) ``x mm, y mm, theta rad``, theta in (−π, π]."""
        theta = np.arctan2(np.sin(self.angle), np.cos(self.angle))
        return np.column_stack((self.x, self.y, theta))

    def keep(self, rows: np.ndarray) -> None:
        """Keep only these rows; the others' robots leave their spaces."""
        rows = np.asarray(rows, dtype=int)
        self.rngs = [self.rngs[i] for i in rows.tolist()]
        for stream in (self._ir_noise, self._light_noise, self._wheel_noise):
            stream.keep(rows)
        self._drive.keep(rows.tolist())
        self.scene, self._left, self._right = self.scene[rows], self._left[rows], self._right[rows]
        self._moving = self._moving.keep(rows)
        self._pull_poses()

    def stop(self) -> None:
        self._left, self._right = np.zeros(len(self)), np.zeros(len(self))
        self._drive.halt()

    def close(self) -> None:
        """The batch is over: its physics is taken apart now, not by pymunk's finalizers."""
        self._drive.close()

    # --- extras for drawing and tests -----------------------------------------------------

    def movable_positions(self, row: int) -> list[tuple[float, float]]:
        """Centres of row's movable obstacles, in world order (boxes, then cylinders)."""
        return [(float(b.position.x), float(b.position.y)) for b, _ in self._moving.movers[row]]

    # --- internals ------------------------------------------------------------------------

    def _build_physics(self, worlds: Sequence[World], poses: list[Start]) -> None:
        shared: dict[int, pymunk.Space] = {}
        bodies: list[pymunk.Body] = []
        spaces: list[pymunk.Space] = []
        movers: list[list[Mover]] = []
        for world, scene, pose in zip(worlds, self._scenes.of, poses, strict=True):
            things: list[Box | Cylinder] = [*world.boxes, *world.cylinders]
            items = [i for i in things if i.movable]
            if items:
                space, movable = build_space(world)
                movers.append(list(zip(movable, items, strict=True)))
            else:
                if scene not in shared:
                    shared[scene] = build_space(world)[0]
                space = shared[scene]
                movers.append([])
            bodies.append(add_robot(space, self.config, pose))
            spaces.append(space)
        self._drive = Drive(bodies, spaces)
        self.scene = np.array(self._scenes.of, dtype=np.int64)
        self._moving = _Moving(movers)

    def _pull_poses(self) -> None:
        self.x, self.y, self.angle = self._drive.poses()
        self._moving.update()
        self._nearest = None


class PoseSensors:
    """Noiseless raw readings of robots standing at given poses in one static world, for any
    sensor model (``ens3 calibrate`` tries many on the same poses): the IR and lamp kernels of
    :class:`SimBodies`, without its physics. The world's capsules are laid out once."""

    def __init__(self, world: World):
        if world.moving_lamps or any(b.movable for b in world.boxes) or \
                any(c.movable for c in world.cylinders):
            raise ValueError("PoseSensors: a world without moving lamps or movable obstacles")
        self.scenes = _Scenes([world])

    def read(self, robot: RobotConfig, poses: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """(IR, light), each (K, sensors), at ``poses`` (K, 3: x mm, y mm, theta rad); the
        per-sensor gains and offsets of ``robot`` applied, noise none."""
        sc, k = self.scenes, len(poses)
        layout, ir, light = SensorLayout(robot), IRModel(robot), LightModel(robot)
        half = len(layout.rays) // 2
        sensors = np.ascontiguousarray(layout.positions)
        ends = np.ascontiguousarray(layout.rays[half:])
        x, y, angle = (np.ascontiguousarray(poses[:, i], dtype=float) for i in range(3))
        scene = np.zeros(k, dtype=np.int64)
        caps = np.zeros((k, 0, 8))
        prox, nearest = np.empty((k, layout.count)), np.empty(k)
        kernels.cast_ir(x, y, angle, scene, sc.seg, sc.lo, sc.hi, caps, sensors, ends,
                        layout.reach, ir.params, np.zeros((k, layout.count)), prox, nearest)
        total = np.empty((k, layout.count))
        kernels.lamp_drops(x, y, angle, scene, sc.seg, sc.lo, sc.hi, caps, sc.lamps, sc.count,
                           sc.lamp_seg, sensors, np.ascontiguousarray(layout.headings),
                           layout.radius, light.params, total)
        seen = light.reading(total, 1.0)
        return (_calibrated(prox, robot.ir_gains, robot.ir_offsets, robot.ir_max),
                _calibrated(seen, robot.light_gains, robot.light_offsets, LIGHT_MAX))


class _Scenes:
    """The distinct worlds of a batch: their static capsules side by side (world s owns rows
    ``lo[s]:hi[s]``), and their lamps."""

    def __init__(self, worlds: Sequence[World]):
        keys: dict[str, int] = {}
        self.of = [keys.setdefault(w.model_dump_json(), len(keys)) for w in worlds]
        self.worlds = [worlds[self.of.index(i)] for i in range(len(keys))]
        parts = [world_primitives(w, include_movable=False) for w in self.worlds]
        self.seg = np.ascontiguousarray(np.concatenate(parts))
        ends = np.cumsum([len(p) for p in parts])
        self.lo, self.hi = np.concatenate(([0], ends[:-1])).astype(np.int64), ends.astype(np.int64)
        most = max(1, max(len(w.lights) for w in self.worlds))
        self.lamps = np.full((len(parts), most, 2), kernels.FAR)
        self.count = np.array([len(w.lights) for w in self.worlds], dtype=np.int64)
        for i, w in enumerate(self.worlds):
            for j, lamp in enumerate(w.lights):
                self.lamps[i, j] = lamp.position
        # distance from every lamp to every static capsule: (worlds, L, S)
        flat = self.lamps.reshape(-1, 2)
        dist = np.empty((len(flat), len(self.seg)))
        kernels.distances_to(flat[:, 0].copy(), flat[:, 1].copy(), self.seg, dist)
        self.lamp_seg = dist.reshape(len(parts), most, len(self.seg))
        self.moving = [i for i, w in enumerate(self.worlds) if w.moving_lamps]
        self._moved_at: float | None = None

    def move_lamps(self, t: float) -> None:
        """Put the moving lamps of every world where they are ``t`` s into the episode (every
        row of a batch is at the same step), with their distances to the capsules."""
        if not self.moving or t == self._moved_at:
            return
        for i in self.moving:
            at = self.worlds[i].lamp_positions(t)
            self.lamps[i, : len(at)] = at
            kernels.distances_to(at[:, 0].copy(), at[:, 1].copy(), self.seg,
                                 self.lamp_seg[i, : len(at)])
        self._moved_at = t


class _Moving:
    """Each row's movable obstacles: their bodies, and as capsules (K, 4·M, 8) at the bodies'
    current poses (``update``); M = the most any row has (0 in static worlds)."""

    def __init__(self, movers: list[list[Mover]]):
        self.movers = movers
        most = max((len(m) for m in movers), default=0)
        k = len(movers)
        self.shape = np.full((k, most, 3), -1.0)  # kind (1 box, 0 cylinder, -1 none), size
        for row, items in enumerate(movers):
            for m, (_, item) in enumerate(items):
                self.shape[row, m] = (1.0, *item.size) if isinstance(item, Box) \
                    else (0.0, item.radius, 0.0)
        self.pose = np.zeros((k, most, 3))
        self.caps = np.zeros((k, 4 * most, 8))
        kernels.mover_capsules(self.pose, self.shape, self.caps)  # paddings far away
        self._index()

    def _index(self) -> None:
        """Every mover's body and its (row, slot), flat: read back in one sweep."""
        self._bodies = [b for items in self.movers for b, _ in items]
        self._rows = np.array([r for r, items in enumerate(self.movers) for _ in items], dtype=int)
        self._slots = np.array([m for items in self.movers for m in range(len(items))], dtype=int)

    def update(self) -> None:
        if not self._bodies:
            return
        x, y, angle = body_poses(self._bodies)
        self.pose[self._rows, self._slots] = np.column_stack((x, y, angle))
        kernels.mover_capsules(self.pose, self.shape, self.caps)

    def keep(self, rows: np.ndarray) -> _Moving:
        out = _Moving.__new__(_Moving)
        out.movers = [self.movers[i] for i in rows.tolist()]
        out.shape, out.pose, out.caps = self.shape[rows], self.pose[rows], self.caps[rows]
        out._index()
        return out


class SimBody:
    """One simulated Khepera as a :class:`worker.body.Body` (a batch of one): for the serial
    emulator and for tests that drive a robot by hand. Distances mm, times s, angles rad."""

    def __init__(self, world: World, robot: RobotConfig, rng: np.random.Generator,
                 start: Start | None = None):
        self.config = robot
        self.world = world
        self.batch = SimBodies([world], robot, [rng], [start])

    def read_proximity(self) -> np.ndarray:
        return self.batch.read_proximity()[0]

    def read_light(self) -> np.ndarray:
        return self.batch.read_light()[0]

    def set_wheel_speeds(self, left: float, right: float) -> None:
        self.batch.set_wheel_speeds(np.array([float(left)]), np.array([float(right)]))

    def advance(self) -> None:
        self.batch.advance()

    def touching(self) -> bool:
        return bool(self.batch.touching()[0])

    def pose(self) -> Pose:
        """``(x mm, y mm, theta rad)``, theta in (−π, π]."""
        x, y, theta = self.batch.poses()[0].tolist()
        return x, y, theta

    def stop(self) -> None:
        self.batch.stop()

    def wheel_positions(self) -> tuple[tuple[float, float], tuple[float, float]]:
        """Where the left and right wheels touch the floor."""
        x, y, theta = self.pose()
        return wheel_positions(x, y, theta, self.config.wheel_base)

    def movable_positions(self) -> list[tuple[float, float]]:
        """Centres of the movable obstacles, in world order (boxes, then cylinders)."""
        return self.batch.movable_positions(0)
