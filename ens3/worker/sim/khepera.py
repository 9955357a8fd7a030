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

import functools
from collections.abc import Callable, Sequence
from typing import Any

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


def _normal(rng: np.random.Generator, sd: float, columns: int) -> np.ndarray:
    return rng.normal(0.0, sd, (BLOCK, columns))


def _uniform(rng: np.random.Generator, lo: float, hi: float, columns: int) -> np.ndarray:
    return rng.uniform(lo, hi, (BLOCK, columns))


class _Stream:
    """One kind of noise for every row: blocks of ``BLOCK`` rows per episode's generator.

    A batch started together reads column ``_next`` of every row's block. Rows restarted in
    place (:meth:`restart`) keep reading one shared column all the same: a row's block is
    stored rotated so that its element j lies where the shared column will be at its j-th
    read, and it is drawn anew when the column comes round to where it began (``_due``:
    column → rows to draw there). A read of some rows only (:meth:`row` with ``rows``)
    rotates those rows back by one. Either way a row draws from its own generator exactly
    when it alone would."""

    def __init__(self, rngs: list[np.random.Generator], draw: Callable[[np.random.Generator], np.ndarray]):
        self._draw = draw  # a partial of a module function: the stream pickles
        self.block = np.stack([draw(rng) for rng in rngs])  # (K, BLOCK, columns)
        self._next = 0
        self._begin: np.ndarray | None = None  # each row's first column, once rows restart
        self._due: dict[int, set[int]] = {}  # column → rows whose block is used up there
        self._fresh: set[int] = set()  # rows whose new block has not been read yet

    def row(self, rngs: list[np.random.Generator], rows: np.ndarray | None = None) -> np.ndarray:
        if self._begin is None:  # every row in step: the plain lockstep reading
            if self._next == BLOCK:
                self.block = np.stack([self._draw(rng) for rng in rngs])
                self._next = 0
            self._next += 1
            return self.block[:, self._next - 1]
        col = self._next % BLOCK
        if rows is None:
            for r in self._due.get(col, ()):
                self._put(r, self._draw(rngs[r]), col)
            for r in self._fresh:  # read now: due when the column comes round
                self._due.setdefault(col, set()).add(r)
            self._fresh = set()
            self._next = col + 1
            return self.block[:, col]
        out = np.empty((len(rows), self.block.shape[2]))
        begin = self._begin
        for j, r in enumerate(rows.tolist()):  # these rows alone move on: rotate them back
            if r in self._fresh:
                self._fresh.discard(r)
            else:
                self._due[int(begin[r])].discard(r)
                if begin[r] == col:
                    self._put(r, self._draw(rngs[r]), col)
            out[j] = self.block[r, col]
            self.block[r] = np.roll(self.block[r], -1, axis=0)
            begin[r] = (begin[r] - 1) % BLOCK
            self._due.setdefault(int(begin[r]), set()).add(r)
        return out

    def restart(self, rows: Sequence[int], rngs: Sequence[np.random.Generator]) -> None:
        """These rows begin new episodes with these generators: a fresh block each, its
        first element at the column the next read takes."""
        if self._begin is None:  # from here on, rows may differ
            self._begin = np.zeros(len(self.block), dtype=np.int64)
            if self._next == 0:
                self._fresh = set(range(len(self.block)))
            else:
                self._due = {0: set(range(len(self.block)))}
            if self._next == BLOCK:  # all used up: drawn anew at the next read
                self._next = 0
        col = self._next % BLOCK
        for r, rng in zip(rows, rngs, strict=True):
            self._due.get(int(self._begin[r]), set()).discard(r)
            self._put(r, self._draw(rng), col)
            self._begin[r] = col
            self._fresh.add(r)

    def _put(self, r: int, block: np.ndarray, col: int) -> None:
        """Row r's new block, its element 0 at column ``col`` (np.roll, without the copy)."""
        self.block[r, col:] = block[: BLOCK - col]
        self.block[r, :col] = block[BLOCK - col:]

    def keep(self, rows: np.ndarray) -> None:
        self.block = self.block[rows]
        if self._begin is not None:
            new = {int(r): i for i, r in enumerate(np.asarray(rows).tolist())}
            self._begin = self._begin[rows]
            self._due = {c: {new[r] for r in rs if r in new} for c, rs in self._due.items()}
            self._fresh = {new[r] for r in self._fresh if r in new}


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
        self._ir_noise = _Stream(self.rngs, functools.partial(_normal, sd=sd, columns=n))
        self._light_noise = _Stream(self.rngs, functools.partial(_uniform, lo=1.0 - ln,
                                                                 hi=1.0 + ln, columns=n))
        self._wheel_noise = _Stream(self.rngs, functools.partial(_uniform, lo=lo, hi=hi,
                                                                 columns=2))
        self._worlds = list(worlds)  # each row's world (what the physics is rebuilt from)
        self._keys = [w.model_dump_json() for w in worlds]  # each row's scene key
        self._scenes = _Scenes(worlds, self._keys)
        self._shared: dict[str, pymunk.Space] = {}  # a static world's space, by scene key
        self._fresh = 0  # scenes of their own handed out (moving lamps after a restart)
        self._known: dict[int, tuple[World, str]] = {}  # id → (world, scene key), recent
        self._drive: Drive
        self._moving: _Moving
        self.scene: np.ndarray
        self._nearest: np.ndarray | None = None  # at the current poses, once computed
        self._build_physics(worlds, poses)
        self._left, self._right = np.zeros(k), np.zeros(k)
        # control steps each row has run: equal in a batch started together (lockstep);
        # rows restarted in place (:meth:`restart`) count from 0 again
        self._steps = np.zeros(k, dtype=np.int64)
        self._contact = robot.radius + CONTACT_TOLERANCE
        self._pull_poses()

    def __len__(self) -> int:
        return len(self.scene)

    # --- Bodies interface ---------------------------------------------------------------

    def read_proximity(self, rows: np.ndarray | None = None) -> np.ndarray:
        """(K, 8) raw IR readings, 0..1023 — or of these rows only (their noise alone drawn)."""
        noise = self._ir_noise.row(self.rngs, rows)
        sc = self._scenes
        x, y, angle, scene, caps = self._rows(rows)
        out, nearest = np.empty((len(x), self._layout.count)), np.empty(len(x))
        kernels.cast_ir(x, y, angle, scene, sc.seg, sc.lo, sc.hi, caps, self._sensors,
                        self._ends, self._layout.reach, self._ir.params, noise, out, nearest)
        self._nearest = nearest if rows is None else None
        return _calibrated(out, self.config.ir_gains, self.config.ir_offsets, self.config.ir_max)

    def read_light(self, rows: np.ndarray | None = None) -> np.ndarray:
        """(K, 8) raw ambient-light readings (500 dark, lower is brighter) — or of these rows."""
        noise = self._light_noise.row(self.rngs, rows)
        sc = self._scenes
        sc.move_lamps(self._steps, self.scene, self.config.dt)
        x, y, angle, scene, caps = self._rows(rows)
        total = np.empty((len(x), self._layout.count))
        kernels.lamp_drops(x, y, angle, scene, sc.seg, sc.lo, sc.hi, caps, sc.lamps, sc.count,
                           sc.lamp_seg, self._sensors, self._headings, self._layout.radius,
                           self._light.params, total)
        light = self._light.reading(total, noise)
        c = self.config
        return _calibrated(light, c.light_gains, c.light_offsets, LIGHT_MAX)

    def set_wheel_speeds(self, left: np.ndarray, right: np.ndarray) -> None:
        """Commands (K,) in (−1, 1), clipped at the next ``advance``, which applies them."""
        self._left, self._right = left, right

    def advance(self, moving: np.ndarray | None = None) -> None:
        """One control step: wheel noise, exact unicycle velocity, one physics step. With
        ``moving`` (K bools) only those rows drive (and draw noise, and count the step); the
        others stand still — rows whose episodes are over, waiting to restart."""
        c = self.config
        rows = None if moving is None else np.flatnonzero(moving)
        # every row reads its column: a row standing still is restarted before it moves
        # again (it draws from a new generator), so what it skips here is never used
        noise = self._wheel_noise.row(self.rngs)
        if c.wheel_bias:  # a calibrated model's wheels (ens3 calibrate); none by default
            noise = noise * np.array([1.0 - c.wheel_bias, 1.0 + c.wheel_bias])
        v = np.empty((len(self), 3))
        if rows is None:
            kernels.wheel_velocities(self._left, self._right, noise, self.angle, c.speed_mm,
                                     c.dt, c.wheel_base, v)
            self._steps += 1
        else:
            part = np.empty((len(rows), 3))
            kernels.wheel_velocities(np.asarray(self._left)[rows], np.asarray(self._right)[rows],
                                     noise[rows], self.angle[rows], c.speed_mm, c.dt,
                                     c.wheel_base, part)
            v[:] = 0.0
            v[rows] = part
            self._steps[rows] += 1
        self._drive.step(v[:, 0], v[:, 1], v[:, 2], c.dt)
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
        picked = rows.tolist()
        self.rngs = [self.rngs[i] for i in picked]
        self._worlds, self._keys = [self._worlds[i] for i in picked], \
            [self._keys[i] for i in picked]
        for stream in (self._ir_noise, self._light_noise, self._wheel_noise):
            stream.keep(rows)
        self._drive.keep(picked)
        self.scene, self._left, self._right = self.scene[rows], self._left[rows], self._right[rows]
        self._steps = self._steps[rows]
        self._moving = self._moving.keep(rows)
        self._pull_poses()

    def restart(self, rows: Sequence[int], worlds: Sequence[World],
                rngs: Sequence[np.random.Generator], starts: Sequence[Start]) -> None:
        """New episodes in these rows, in place (the vector env's autoreset): each row gets
        its world, generator and start, a robot of its own at step 0, fresh noise blocks —
        what a batch built for it alone would hold; the other rows go on untouched."""
        rows = list(rows)
        for r, rng in zip(rows, rngs, strict=True):
            self.rngs[r] = rng
        for stream in (self._ir_noise, self._light_noise, self._wheel_noise):
            stream.restart(rows, rngs)  # per generator: IR, light, wheel, as at construction
        self._steps[rows] = 0
        self._left, self._right = np.array(self._left, dtype=float), \
            np.array(self._right, dtype=float)
        self._left[rows], self._right[rows] = 0.0, 0.0
        movers = list(self._moving.movers)
        for r, world, start in zip(rows, worlds, starts, strict=True):
            key = self._key(world)
            if world.moving_lamps:  # its lamps move on its own clock: a scene of its own
                self._fresh += 1
                key = f"{key}#{self._fresh}"
            self._worlds[r], self._keys[r] = world, key
            movers[r] = self._replace_robot(r, world, key, start)
        if any(key not in self._scenes.index for key in self._keys):
            self._scenes = _Scenes(self._worlds, self._keys)
        self.scene = np.array([self._scenes.index[key] for key in self._keys], dtype=np.int64)
        self._moving = _Moving(movers)
        self._pull_poses()

    def stop(self) -> None:
        self._left, self._right = np.zeros(len(self)), np.zeros(len(self))
        self._drive.halt()

    def close(self) -> None:
        """The batch is over: its physics is taken apart now, not by pymunk's finalizers."""
        self._drive.close()

    # --- pickling: the physics as plain numbers -------------------------------------------

    def __getstate__(self) -> dict[str, Any]:
        """Everything but pymunk's objects, which hold cffi handles: each row's robot and
        movable obstacles as (x, y, angle, vx, vy, angular velocity), rebuilt on load."""
        state = {k: v for k, v in self.__dict__.items() if k not in ("_drive", "_moving",
                                                                      "_shared")}
        state["_robot_states"] = [_body_state(b) for b in self._drive.bodies]
        state["_mover_states"] = [[_body_state(b) for b, _ in items]
                                  for items in self._moving.movers]
        return state

    def __setstate__(self, state: dict[str, Any]) -> None:
        robots, movers = state.pop("_robot_states"), state.pop("_mover_states")
        nearest = state["_nearest"]
        self.__dict__.update(state)
        self._shared = {}
        self._build_physics(self._worlds, [(s[0], s[1], s[2]) for s in robots])
        for body, s in zip(self._drive.bodies, robots, strict=True):
            _set_body_state(body, s)
        for items, states in zip(self._moving.movers, movers, strict=True):
            for (body, _), s in zip(items, states, strict=True):
                _set_body_state(body, s)
        self._pull_poses()
        self._nearest = nearest

    # --- extras for drawing and tests -----------------------------------------------------

    def movable_positions(self, row: int) -> list[tuple[float, float]]:
        """Centres of row's movable obstacles, in world order (boxes, then cylinders)."""
        return [(float(b.position.x), float(b.position.y)) for b, _ in self._moving.movers[row]]

    def movable_poses(self, row: int) -> list[tuple[str, tuple[float, ...], tuple[float, float, float]]]:
        """Row's movable obstacles for drawing: kind (box, cylinder), size, pose now."""
        out: list[tuple[str, tuple[float, ...], tuple[float, float, float]]] = []
        for body, item in self._moving.movers[row]:
            pose = (float(body.position.x), float(body.position.y), float(body.angle))
            if isinstance(item, Box):
                out.append(("box", tuple(item.size), pose))
            else:
                out.append(("cylinder", (item.radius,), pose))
        return out

    def world(self, row: int) -> World:
        """The world row's episode runs in (its lamps drawn for the episode)."""
        return self._worlds[row]

    def lamp_positions(self, row: int) -> np.ndarray:
        """(lamps, 2): where row's lamps are at its current step."""
        return self._worlds[row].lamp_positions(float(self._steps[row]) * self.config.dt)

    # --- internals ------------------------------------------------------------------------

    def _key(self, world: World) -> str:
        """The scene key of a world (its JSON), remembered for the world objects seen last."""
        seen = self._known
        hit = seen.get(id(world))
        if hit is None or hit[0] is not world:
            if len(seen) > 64:
                seen.clear()
            hit = seen[id(world)] = (world, world.model_dump_json())
        return str(hit[1])

    def _rows(self, rows: np.ndarray | None) -> tuple[np.ndarray, ...]:
        """x, y, angle, scene and movable capsules of every row, or of these rows."""
        if rows is None:
            return self.x, self.y, self.angle, self.scene, self._moving.caps
        return (self.x[rows], self.y[rows], self.angle[rows], self.scene[rows],
                np.ascontiguousarray(self._moving.caps[rows]))

    def _space_for(self, world: World, key: str) -> tuple[pymunk.Space, list[Mover]]:
        """A space of its own for a world with movable obstacles, else the one its scene
        shares."""
        things: list[Box | Cylinder] = [*world.boxes, *world.cylinders]
        items = [i for i in things if i.movable]
        if items:
            space, movable = build_space(world)
            return space, list(zip(movable, items, strict=True))
        if key not in self._shared:
            self._shared[key] = build_space(world)[0]
        return self._shared[key], []

    def _build_physics(self, worlds: Sequence[World], poses: list[Start]) -> None:
        bodies: list[pymunk.Body] = []
        spaces: list[pymunk.Space] = []
        movers: list[list[Mover]] = []
        for world, key, pose in zip(worlds, self._keys, poses, strict=True):
            space, mine = self._space_for(world, key)
            movers.append(mine)
            bodies.append(add_robot(space, self.config, pose))
            spaces.append(space)
        self._drive = Drive(bodies, spaces)
        self.scene = np.array([self._scenes.index[key] for key in self._keys], dtype=np.int64)
        self._moving = _Moving(movers)

    def _replace_robot(self, row: int, world: World, key: str, start: Start) -> list[Mover]:
        """Row's robot leaves its space (a space of its own is emptied); a new one starts."""
        old = self._drive.spaces[row]
        space, mine = self._space_for(world, key)
        self._drive.replace(row, add_robot(space, self.config, start), space)
        if all(old is not s for s in self._shared.values()):
            self._drive.discard(old)
        return mine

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
        self.scenes = _Scenes([world], ["poses"])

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


def _body_state(body: pymunk.Body) -> tuple[float, ...]:
    p, v = body.position, body.velocity
    return float(p.x), float(p.y), float(body.angle), float(v.x), float(v.y), \
        float(body.angular_velocity)


def _set_body_state(body: pymunk.Body, s: Sequence[float]) -> None:
    body.position = (s[0], s[1])
    body.angle = s[2]
    body.velocity = (s[3], s[4])
    body.angular_velocity = s[5]


class _Scenes:
    """The distinct worlds of a batch: their static capsules side by side (world s owns rows
    ``lo[s]:hi[s]``), and their lamps. ``keys`` name each row's scene (``index``: key → s);
    rows of one scene are at the same step, so its moving lamps stand in one place."""

    def __init__(self, worlds: Sequence[World], keys: Sequence[str]):
        self.index: dict[str, int] = {}
        firsts: list[int] = []
        for row, key in enumerate(keys):
            if key not in self.index:
                self.index[key] = len(firsts)
                firsts.append(row)
        self.worlds = [worlds[row] for row in firsts]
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
        self._moved_at: dict[int, float] = {}

    def move_lamps(self, steps: np.ndarray, scene: np.ndarray, dt: float) -> None:
        """Put the moving lamps of every world where they are at its rows' step (all rows of
        a scene are at the same one), with their distances to the capsules."""
        for i in self.moving:
            rows = np.flatnonzero(scene == i)
            if not rows.size:
                continue
            t = float(steps[rows[0]]) * dt
            if self._moved_at.get(i) == t:
                continue
            at = self.worlds[i].lamp_positions(t)
            self.lamps[i, : len(at)] = at
            kernels.distances_to(at[:, 0].copy(), at[:, 1].copy(), self.seg,
                                 self.lamp_seg[i, : len(at)])
            self._moved_at[i] = t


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
