"""The simulated Khepera, K at a time: :class:`worker.body.Bodies` on pymunk (DESIGN §3).

Each control step the wheel commands (× max speed × per-wheel noise U[0.95, 1.05]) set each
disc's velocity exactly — the unicycle integrated over the step, so a pure turn stays on the
spot — and one ``space.step(dt)`` lets pymunk resolve contacts and push movable obstacles.
Robots in the same world share a space (they never collide with each other); a world with
movable obstacles gets a space per episode (``worker/sim/physics.py``).

The sensors are numpy over all K robots at once (``worker/sim/geometry.py``): one distance
from every robot to every primitive of its world answers ``touching()`` and picks the few
primitives within IR reach; only against those are the 3 rays × 8 sensors cast; lamps are
occluded by the primitives within light reach.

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
from ens3.worker.sim.geometry import (
    Primitives,
    box_corners,
    ray_segment,
    segment_distance,
    segment_table,
    world_primitives,
)
from ens3.worker.sim.physics import Drive, add_robot, build_space
from ens3.worker.sim.sensors import (
    IRModel,
    LightModel,
    SensorLayout,
    bearing,
    lamp_drop,
    lamp_visible,
    to_world,
)
from ens3.worker.trace import wheel_positions

CONTACT_TOLERANCE = 0.1  # mm: pymunk's default collision slop; closer than this is contact
BLOCK = 256  # control steps of noise drawn at a time
_FAR = 1e9  # padding primitives sit here, out of everyone's reach
_MARGIN = 1e-6  # mm added to reaches, so rounding never drops a primitive at the edge

Start = tuple[float, float, float]  # x mm, y mm, theta rad
Mover = tuple[pymunk.Body, Box | Cylinder]  # a movable obstacle's body and what it is
Pairs = tuple[np.ndarray, np.ndarray]  # (row, primitive) indices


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
        self.config = robot
        self.rngs = list(rngs)
        poses = [s if s is not None else w.sample_start(g)
                 for w, g, s in zip(worlds, self.rngs, starts or [None] * k, strict=True)]
        self._layout = SensorLayout(robot)
        half = len(self._layout.rays) // 2  # the sensors, then every ray's end
        self._sense_points = np.vstack((self._layout.positions, self._layout.rays[half:]))
        self._ir, self._light = IRModel(robot), LightModel(robot)
        n, (lo, hi), sd, ln = self._layout.count, robot.wheel_noise, robot.ir_noise_sd, \
            robot.light_noise
        self._ir_noise = _Stream(self.rngs, lambda g: g.normal(0.0, sd, (BLOCK, n)))
        self._light_noise = _Stream(self.rngs, lambda g: g.uniform(1.0 - ln, 1.0 + ln, (BLOCK, n)))
        self._wheel_noise = _Stream(self.rngs, lambda g: g.uniform(lo, hi, (BLOCK, 2)))
        self._scenes = _Scenes(worlds)
        self._drive: Drive
        self._movers: list[list[Mover]]
        self.scene: np.ndarray
        self._moving: _Moving
        self._build_physics(worlds, poses)
        self._command = np.zeros((k, 2))
        self._contact = robot.radius + CONTACT_TOLERANCE
        self._pull_poses()

    def __len__(self) -> int:
        return len(self.scene)

    # --- Bodies interface ---------------------------------------------------------------

    def read_proximity(self) -> np.ndarray:
        """(K, 8) raw IR readings, 0..1023."""
        noise = self._ir_noise.row(self.rngs)
        return self._ir.from_nearest(self._cast(), noise)

    def read_light(self) -> np.ndarray:
        """(K, 8) raw ambient-light readings (500 dark, lower is brighter). Only robots with a
        lamp within light reach of their centre are looked at; the others read dark."""
        noise = self._light_noise.row(self.rngs)
        sc = self._scenes
        lamps, valid = sc.lamps[self.scene], sc.lamp_valid[self.scene]  # (K, L, 2), (K, L)
        cx, cy = lamps[:, :, 0] - self.x[:, None], lamps[:, :, 1] - self.y[:, None]
        reach = self._light.range + self._layout.radius + _MARGIN
        rows = np.flatnonzero((valid & (cx * cx + cy * cy < reach * reach)).any(axis=1))
        total = np.zeros(noise.shape)
        if rows.size:
            total[rows] = self._lamp_drops(rows, lamps[rows], valid[rows])
        return self._light.reading(total, noise)

    def _lamp_drops(self, rows: np.ndarray, lamps: np.ndarray, valid: np.ndarray) -> np.ndarray:
        """Summed lamp drops (R, 8) of these rows' sensors."""
        sx, sy = to_world(self._layout.positions, self.x[rows], self.y[rows], self.angle[rows])
        dx = lamps[:, None, :, 0] - sx[:, :, None]  # (R, 8, L)
        dy = lamps[:, None, :, 1] - sy[:, :, None]
        heading = self.angle[rows][:, None] + self._layout.headings[None, :]
        d = np.hypot(dx, dy)
        angle = bearing(dx, dy, heading[:, :, None])
        seen = lamp_visible(d, angle, self._light) & valid[:, None, :]
        if seen.any():
            row, sensor, lamp = np.nonzero(seen)
            seen[row, sensor, lamp] = ~self._occluded(rows[row], lamp, sx[row, sensor],
                                                      sy[row, sensor], d[row, sensor, lamp])
        drops = np.where(seen, lamp_drop(d, angle, self._light), 0.0)
        total = np.zeros(sx.shape)
        for i in range(drops.shape[2]):  # in lamp order, whatever the padding
            total += drops[:, :, i]
        return total

    def set_wheel_speeds(self, left: np.ndarray, right: np.ndarray) -> None:
        """Commands (K,) in (−1, 1), clipped; applied at the next ``advance``."""
        self._command = np.minimum(np.maximum(np.column_stack((left, right)), -1.0), 1.0)

    def advance(self) -> None:
        """One control step: wheel noise, exact unicycle velocity, one physics step."""
        noise = self._wheel_noise.row(self.rngs)
        speed, dt = self.config.speed_mm, self.config.dt
        vl = self._command[:, 0] * speed * noise[:, 0]
        vr = self._command[:, 1] * speed * noise[:, 1]
        omega = (vr - vl) / self.config.wheel_base
        half = 0.5 * omega * dt
        # Moving along the chord of the arc (mid-step heading, shortened by sin(h)/h) lands
        # exactly where the wheels would have taken the robot.
        turning = np.abs(half) > 1e-9
        v = 0.5 * (vl + vr) * np.where(turning, np.sin(half) / np.where(turning, half, 1.0), 1.0)
        heading = self.angle + half
        self._drive.step(v * np.cos(heading), v * np.sin(heading), omega, dt)
        self._pull_poses()

    def touching(self) -> np.ndarray:
        """(K,) bool: is the disc within contact distance of a wall or an obstacle?"""
        return self._nearest() <= self._contact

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
        self._movers = [self._movers[i] for i in rows.tolist()]
        self.scene, self._command = self.scene[rows], self._command[rows]
        self._moving = self._moving.keep(rows)
        self._pull_poses()

    def stop(self) -> None:
        self._command[:] = 0.0
        self._drive.halt()

    # --- extras for drawing and tests -----------------------------------------------------

    def movable_positions(self, row: int) -> list[tuple[float, float]]:
        """Centres of row's movable obstacles, in world order (boxes, then cylinders)."""
        return [(float(b.position.x), float(b.position.y)) for b, _ in self._movers[row]]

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
        self._movers = movers
        self.scene = np.array(self._scenes.of)
        self._moving = _Moving.of(movers)

    def _pull_poses(self) -> None:
        self.x, self.y, self.angle = self._drive.poses()
        if self._moving.any:
            self._moving.update(self._movers)
        self._dist: np.ndarray | None = None

    def _distances(self) -> np.ndarray:
        """Distance (K, S) from every robot to every capsule of its world (static ones of all
        worlds in the batch first, then the robot's movable ones; others' are inf)."""
        if self._dist is None:
            s, m = self._scenes, self._moving
            px, py = self.x[:, None], self.y[:, None]
            dist = segment_distance(px, py, s.prims.seg)
            own = s.owned(self.scene)
            if own is not None:  # another world's primitives are out of reach
                dist = np.where(own, dist, np.inf)
            if m.any:
                dist = np.hstack((dist, segment_distance(px, py, m.seg)))
            self._dist = dist
        return self._dist

    def _nearest(self) -> np.ndarray:
        return self._distances().min(axis=1)

    def _table(self, rows: np.ndarray, cols: np.ndarray) -> np.ndarray:
        """The capsules of these (row, capsule) pairs as one table (8, P)."""
        static, moving = self._scenes.prims.seg, self._moving.seg
        n = static.shape[1]
        if not self._moving.any:
            return static[:, cols]
        mine = cols >= n
        out = np.empty((static.shape[0], len(cols)))
        out[:, ~mine] = static[:, cols[~mine]]
        out[:, mine] = moving[:, rows[mine], cols[mine] - n]
        return out

    def _cast(self) -> np.ndarray:
        """(K, 8): per robot and sensor, the first hit of its rays (fraction of the range, inf
        for none). Two culls: the capsules within IR reach of the robot's centre (from the
        distances ``touching`` needs anyway), then the sensors within IR range of those. The
        rays are then flat arrays of one shape (numpy's fast loops)."""
        layout = self._layout
        k, n = len(self), layout.count
        out = np.full((k, n), np.inf)
        rows, cols = np.nonzero(self._distances() < layout.reach + _MARGIN)
        if not rows.size:
            return out
        pts_x, pts_y = to_world(self._sense_points, self.x, self.y, self.angle)
        px, py = pts_x[:, :n].ravel(), pts_y[:, :n].ravel()  # (K·8,) the rays' starts
        ex = pts_x[:, n:].reshape(k * n, -1)  # (K·8, rays) the rays' ends
        ey = pts_y[:, n:].reshape(k * n, -1)
        rays = ex.shape[1]
        # (pair, sensor) for every sensor of every pair: flat arrays, one shape
        sensors = (rows[:, None] * n + np.arange(n)).ravel()
        table = np.repeat(self._table(rows, cols), n, axis=1)  # (8, P·8)
        close = np.flatnonzero(segment_distance(px[sensors], py[sensors], table)
                               < self._ir.range_mm + _MARGIN)
        if not close.size:
            return out
        key = sensors[close]  # row·8 + sensor
        start = np.repeat(key, rays)  # one entry per ray
        alpha = ray_segment(px[start], py[start], ex[key].ravel(), ey[key].ravel(),
                            table[:, np.repeat(close, rays)]).reshape(-1, rays)
        nearest = alpha[:, 0].copy()
        for j in range(1, rays):
            np.minimum(nearest, alpha[:, j], out=nearest)
        np.minimum.at(out.reshape(-1), key, nearest)
        return out

    def _occluded(self, row: np.ndarray, lamp: np.ndarray, ax: np.ndarray, ay: np.ndarray,
                  d: np.ndarray) -> np.ndarray:
        """For each sensor at (ax, ay) looking at lamp ``lamp`` of row ``row``'s world, ``d``
        away: does a capsule cut the line between them? A capsule can only if it lies within
        ``d`` of the lamp and within ``d`` + sensor radius of the robot's centre."""
        sc = self._scenes
        pos = sc.lamps[self.scene[row], lamp]  # (T, 2)
        near = self._distances()[row] < (d + self._layout.radius + _MARGIN)[:, None]
        n_static = sc.lamp_seg.shape[2]
        near[:, :n_static] &= sc.lamp_seg[self.scene[row], lamp] < (d + _MARGIN)[:, None]
        t, c = np.nonzero(near)  # t: index of the sensor-lamp line, c: capsule
        blocked = np.zeros(len(row), dtype=bool)
        if t.size:
            alpha = ray_segment(ax[t], ay[t], pos[t, 0], pos[t, 1], self._table(row[t], c))
            blocked[t[np.isfinite(alpha)]] = True
        return blocked


class _Scenes:
    """The distinct worlds of a batch: their static primitives side by side, and their lamps."""

    def __init__(self, worlds: Sequence[World]):
        keys: dict[str, int] = {}
        self.of = [keys.setdefault(w.model_dump_json(), len(keys)) for w in worlds]
        self.worlds = [worlds[self.of.index(i)] for i in range(len(keys))]
        parts = [world_primitives(w, include_movable=False) for w in self.worlds]
        self.prims = Primitives(seg=np.concatenate([p.seg for p in parts], axis=1))
        self.owner = np.repeat(np.arange(len(parts)), [p.segments for p in parts])
        self._owned: tuple[np.ndarray, np.ndarray] | None = None
        most = max(len(w.lights) for w in self.worlds)
        self.lamps = np.full((len(parts), max(most, 1), 2), _FAR)
        self.lamp_valid = np.zeros((len(parts), max(most, 1)), dtype=bool)
        for i, w in enumerate(self.worlds):
            for j, lamp in enumerate(w.lights):
                self.lamps[i, j], self.lamp_valid[i, j] = lamp.position, True
        # distance from every lamp to every static capsule: (worlds, L, S)
        lx, ly = self.lamps[:, :, 0:1], self.lamps[:, :, 1:2]
        self.lamp_seg = segment_distance(lx, ly, self.prims.seg[:, None, None, :])

    def owned(self, scene: np.ndarray) -> np.ndarray | None:
        """Which capsules belong to each row's world (K, S); None with one world."""
        if len(self.worlds) == 1:
            return None
        if self._owned is None or not np.array_equal(self._owned[0], scene):
            self._owned = (scene.copy(), self.owner[None, :] == scene[:, None])
        return self._owned[1]


class _Moving:
    """Each row's movable obstacles as a capsule table (8, K, M), padded with capsules far
    away; ``update`` moves them to the bodies' current poses."""

    def __init__(self, capsules: int, k: int):
        self.any = capsules > 0
        far = segment_table([(_FAR, _FAR)], [(_FAR + 1.0, _FAR)], [0.0])  # (8, 1)
        self.seg = np.repeat(np.repeat(far[:, :, None], k, axis=1), capsules, axis=2)

    @classmethod
    def of(cls, movers: list[list[Mover]]) -> _Moving:
        most = max((sum(4 if isinstance(i, Box) else 1 for _, i in m) for m in movers), default=0)
        return cls(most, len(movers))

    def update(self, movers: list[list[Mover]]) -> None:
        for row, items in enumerate(movers):
            at = 0
            for body, item in items:
                p, angle = body.position, body.angle
                if isinstance(item, Cylinder):
                    self.seg[:, row, at : at + 1] = segment_table([(p.x, p.y)], [(p.x, p.y)],
                                                                  [item.radius])
                    at += 1
                else:
                    c = box_corners((p.x, p.y), item.size, angle)
                    self.seg[:, row, at : at + 4] = segment_table(c, np.roll(c, -1, axis=0),
                                                                  np.zeros(4))
                    at += 4

    def keep(self, rows: np.ndarray) -> _Moving:
        out = _Moving.__new__(_Moving)
        out.any, out.seg = self.any, self.seg[:, rows]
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
