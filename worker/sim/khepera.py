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
    disc_distance,
    moved_box,
    ray_disc,
    ray_segment,
    segment_distance,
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
        near = self._near(self._layout.reach)
        fractions = np.full((len(self), len(self._layout.rays) // 2), np.inf)
        if near[0][0].size or near[1][0].size:
            rays = self._layout.rays
            h = len(rays) // 2
            sx, sy = to_world(rays[:h], self.x, self.y, self.angle)
            ex, ey = to_world(rays[h:], self.x, self.y, self.angle)
            fractions = self._cast(near, sx, sy, ex, ey, fractions)
        return self._ir.readings(fractions, noise)

    def read_light(self) -> np.ndarray:
        """(K, 8) raw ambient-light readings (500 dark, lower is brighter)."""
        noise = self._light_noise.row(self.rngs)
        lamps, valid = self._scenes.lamps[self.scene], self._scenes.lamp_valid[self.scene]
        if not valid.any():
            return self._light.reading(0.0, noise)
        sx, sy = to_world(self._layout.positions, self.x, self.y, self.angle)  # (K, 8)
        dx = lamps[:, None, :, 0] - sx[:, :, None]  # (K, 8, L)
        dy = lamps[:, None, :, 1] - sy[:, :, None]
        heading = self.angle[:, None] + self._layout.headings[None, :]
        d = np.hypot(dx, dy)
        angle = bearing(dx, dy, heading[:, :, None])
        seen = lamp_visible(d, angle, self._light) & valid[:, None, :]
        if seen.any():
            seen[seen] = ~self._occluded(np.nonzero(seen), sx, sy, lamps)
        drops = np.where(seen, lamp_drop(d, angle, self._light), 0.0)
        total = np.zeros(sx.shape)
        for lamp in range(drops.shape[2]):  # in lamp order, whatever the padding
            total += drops[:, :, lamp]
        return self._light.reading(total, noise)

    def set_wheel_speeds(self, left: np.ndarray, right: np.ndarray) -> None:
        """Commands (K,) in (−1, 1), clipped; applied at the next ``advance``."""
        self._command = np.clip(np.column_stack((left, right)), -1.0, 1.0)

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
        self._dist: tuple[np.ndarray, np.ndarray] | None = None

    def _distances(self) -> tuple[np.ndarray, np.ndarray]:
        """Distances from every robot to every segment and disc of its world: (K, S), (K, D)
        (static ones of all worlds in the batch first, then the robot's movable ones)."""
        if self._dist is None:
            s, m = self._scenes, self._moving
            px, py = self.x[:, None], self.y[:, None]
            seg = segment_distance(px, py, s.prims.sa, s.prims.sb, s.prims.sr)
            disc = disc_distance(px, py, s.prims.dc, s.prims.dr)
            if len(s.worlds) > 1:  # another world's primitives are out of reach
                seg[s.seg_owner[None, :] != self.scene[:, None]] = np.inf
                disc[s.disc_owner[None, :] != self.scene[:, None]] = np.inf
            if m.any:
                seg = np.hstack((seg, segment_distance(px, py, m.sa, m.sb, m.sr)))
                disc = np.hstack((disc, disc_distance(px, py, m.dc, m.dr)))
            self._dist = (seg, disc)
        return self._dist

    def _nearest(self) -> np.ndarray:
        seg, disc = self._distances()
        near = seg.min(axis=1)
        return np.minimum(near, disc.min(axis=1)) if disc.shape[1] else near

    def _near(self, reach: float) -> tuple[Pairs, Pairs]:
        """(row, primitive) index pairs within ``reach``: segments, discs."""
        seg, disc = self._distances()
        s_row, s_col = np.nonzero(seg < reach + _MARGIN)
        d_row, d_col = np.nonzero(disc < reach + _MARGIN)
        return (s_row, s_col), (d_row, d_col)

    def _segment_arrays(self, rows: np.ndarray, cols: np.ndarray) -> tuple[np.ndarray, ...]:
        """sa, sb, sn, sr of these (row, segment) pairs, each with a trailing axis for rays."""
        p, m = self._scenes.prims, self._moving
        n_static = p.segments
        static = cols < n_static
        if static.all():
            c = cols
            return p.sa[c][:, None], p.sb[c][:, None], p.sn[c][:, None], p.sr[c][:, None]
        out = []
        for st, mv in ((p.sa, m.sa), (p.sb, m.sb), (p.sn, m.sn), (p.sr, m.sr)):
            v = np.empty((len(cols), *st.shape[1:]))
            v[static] = st[cols[static]]
            v[~static] = mv[rows[~static], cols[~static] - n_static]
            out.append(v[:, None])
        return tuple(out)

    def _disc_arrays(self, rows: np.ndarray, cols: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        p, m = self._scenes.prims, self._moving
        static = cols < p.discs
        if static.all():
            return p.dc[cols][:, None], p.dr[cols][:, None]
        c, r = np.empty((len(cols), 2)), np.empty(len(cols))
        c[static], r[static] = p.dc[cols[static]], p.dr[cols[static]]
        c[~static] = m.dc[rows[~static], cols[~static] - p.discs]
        r[~static] = m.dr[rows[~static], cols[~static] - p.discs]
        return c[:, None], r[:, None]

    def _cast(self, near: tuple[Pairs, Pairs],
              sx: np.ndarray, sy: np.ndarray, ex: np.ndarray, ey: np.ndarray,
              out: np.ndarray) -> np.ndarray:
        """Per robot and ray, the first hit's fraction over the nearby primitives."""
        (srow, scol), (drow, dcol) = near
        rows, hits = [], []
        if srow.size:
            sa, sb, sn, sr = self._segment_arrays(srow, scol)
            hits.append(ray_segment(sx[srow], sy[srow], ex[srow], ey[srow], sa, sb, sn, sr))
            rows.append(srow)
        if drow.size:
            dc, dr = self._disc_arrays(drow, dcol)
            hits.append(ray_disc(sx[drow], sy[drow], ex[drow], ey[drow], dc, dr))
            rows.append(drow)
        row = np.concatenate(rows)
        alpha = np.concatenate(hits)
        order = np.argsort(row, kind="stable")
        row, alpha = row[order], alpha[order]
        first = np.flatnonzero(np.concatenate(([True], row[1:] != row[:-1])))
        out[row[first]] = np.minimum.reduceat(alpha, first, axis=0)
        return out

    def _occluded(self, seen: tuple[np.ndarray, ...], sx: np.ndarray, sy: np.ndarray,
                  lamps: np.ndarray) -> np.ndarray:
        """For each (row, sensor, lamp) in ``seen``: does a primitive cut the sensor–lamp line?"""
        row, sensor, lamp = seen
        reach = self._light.range + self._layout.radius + _MARGIN
        seg, disc = self._distances()
        ax, ay = sx[row, sensor], sy[row, sensor]
        bx, by = lamps[row, lamp, 0], lamps[row, lamp, 1]
        blocked = np.zeros(len(row), dtype=bool)
        for dist, kind in ((seg, "segment"), (disc, "disc")):
            t, c = np.nonzero(dist[row] < reach)  # t: index into seen, c: primitive
            if not t.size:
                continue
            r = row[t]
            if kind == "segment":
                sa, sb, sn, sr = (v[:, 0] for v in self._segment_arrays(r, c))
                alpha = ray_segment(ax[t], ay[t], bx[t], by[t], sa, sb, sn, sr)
            else:
                dc, dr = (v[:, 0] for v in self._disc_arrays(r, c))
                alpha = ray_disc(ax[t], ay[t], bx[t], by[t], dc, dr)
            blocked[t[np.isfinite(alpha)]] = True
        return blocked


class _Scenes:
    """The distinct worlds of a batch: their static primitives side by side, and their lamps."""

    def __init__(self, worlds: Sequence[World]):
        keys: dict[str, int] = {}
        self.of = [keys.setdefault(w.model_dump_json(), len(keys)) for w in worlds]
        self.worlds = [worlds[self.of.index(i)] for i in range(len(keys))]
        parts = [world_primitives(w, include_movable=False) for w in self.worlds]
        cat = np.concatenate
        self.prims = Primitives(sa=cat([p.sa for p in parts]), sb=cat([p.sb for p in parts]),
                                sn=cat([p.sn for p in parts]), sr=cat([p.sr for p in parts]),
                                dc=cat([p.dc for p in parts]), dr=cat([p.dr for p in parts]))
        self.seg_owner = np.repeat(np.arange(len(parts)), [p.segments for p in parts])
        self.disc_owner = np.repeat(np.arange(len(parts)), [p.discs for p in parts])
        most = max(len(w.lights) for w in self.worlds)
        self.lamps = np.full((len(parts), max(most, 1), 2), _FAR)
        self.lamp_valid = np.zeros((len(parts), max(most, 1)), dtype=bool)
        for i, w in enumerate(self.worlds):
            for j, lamp in enumerate(w.lights):
                self.lamps[i, j], self.lamp_valid[i, j] = lamp.position, True


class _Moving:
    """Each row's movable obstacles as primitives (K, M, ...), padded far away; kept current."""

    def __init__(self, boxes: int, cylinders: int, k: int):
        self.any = boxes + cylinders > 0
        ms = 4 * boxes
        self.sa = np.full((k, ms, 2), _FAR)
        self.sb = self.sa + np.array([1.0, 0.0])
        self.sn = np.zeros((k, ms, 2)) + np.array([0.0, -1.0])
        self.sr = np.zeros((k, ms))
        self.dc = np.full((k, cylinders, 2), _FAR)
        self.dr = np.zeros((k, cylinders))

    @classmethod
    def of(cls, movers: list[list[Mover]]) -> _Moving:
        boxes = max((sum(isinstance(i, Box) for _, i in m) for m in movers), default=0)
        cyls = max((sum(isinstance(i, Cylinder) for _, i in m) for m in movers), default=0)
        return cls(boxes, cyls, len(movers))

    def update(self, movers: list[list[Mover]]) -> None:
        for row, items in enumerate(movers):
            nb = nc = 0
            for body, item in items:
                p, angle = body.position, body.angle
                if isinstance(item, Cylinder):
                    self.dc[row, nc], self.dr[row, nc] = (p.x, p.y), item.radius
                    nc += 1
                else:
                    c = moved_box((p.x, p.y), item.size, angle)
                    nxt = np.roll(c, -1, axis=0)
                    s = slice(4 * nb, 4 * nb + 4)
                    self.sa[row, s], self.sb[row, s] = c, nxt
                    d = nxt - c
                    u = d / np.sqrt((d * d).sum(axis=1))[:, None]
                    self.sn[row, s] = np.column_stack((u[:, 1], -u[:, 0]))
                    nb += 1

    def keep(self, rows: np.ndarray) -> _Moving:
        out = _Moving.__new__(_Moving)
        out.any = self.any
        for name in ("sa", "sb", "sn", "sr", "dc", "dr"):
            setattr(out, name, getattr(self, name)[rows])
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
