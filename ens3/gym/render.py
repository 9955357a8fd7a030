"""Frames of an episode as numpy pictures (``render_mode="rgb_array"``): no matplotlib per frame.

What ``ens3 replay`` and ``ens3 world show`` draw (ens3/worker/sim/draw.py, same colours), seen
from above at ``width`` pixels across: the arena and its walls, static boxes and cylinders in
grey, movable ones in ochre where they stand now, each lamp as a gold disc in its pale reach,
the path the robot's centre took so far (blue), the robot (a disc with a white heading
stroke) and its eight IR rays, each drawn to the sensor's range and redder the higher its
last raw reading. The static part is drawn once per world; a frame copies it and draws the
rest into small windows, so a frame costs well under a millisecond at the default size
(``bench/gym_speed.py`` prints frames/s).
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np

from ens3.common.robot import RobotConfig
from ens3.common.world import World
from ens3.worker.sim.sensors import SensorLayout

MARGIN = 20.0  # mm around the arena, as draw.py's axes
WIDTH = 480  # pixels across, by default

FLOOR = (255, 255, 255)
OUTSIDE = (235, 235, 235)
WALL = (0x33, 0x33, 0x33)
STATIC = (0x8C, 0x8C, 0x8C)
MOVABLE = (0xD9, 0xA4, 0x41)
LAMP = (0xF2, 0xC2, 0x00)
LAMP_EDGE = (0x7A, 0x61, 0x00)
PATH = (0x1F, 0x77, 0xB4)
ROBOT = (0x2C, 0x5F, 0x8A)
RAY_IDLE = np.array([190.0, 190.0, 190.0])
RAY_HOT = np.array([0xD6, 0x27, 0x28], dtype=float)
HALO_ALPHA = 0.12
LAMP_MM = 14.0  # radius of a lamp's disc


class Canvas:
    """Draws frames of one world's episodes; :meth:`frame` is one picture (H, W, 3) uint8."""

    def __init__(self, world: World, robot: RobotConfig, width: int = WIDTH):
        a = world.arena
        self.robot = robot
        self.scale = width / (a.width + 2 * MARGIN)  # px per mm
        self.shape = (round((a.height + 2 * MARGIN) * self.scale), width)
        self.layout = SensorLayout(robot)
        self._world_key = ""
        self._background = np.zeros((*self.shape, 3), dtype=np.uint8)
        self._lamps_key: bytes | None = None
        self._lit_background = self._background
        self.trail = np.zeros(self.shape, dtype=bool)
        self._drawn = 0  # path points already in the trail

    def px(self, x: float | np.ndarray, y: float | np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Pixel column and row of a point in mm (y up in the world, down in the picture)."""
        col = (np.asarray(x) + MARGIN) * self.scale
        row = self.shape[0] - (np.asarray(y) + MARGIN) * self.scale
        return col, row

    def clear_path(self) -> None:
        self.trail[:] = False
        self._drawn = 0

    def frame(self, world: World, pose: Sequence[float], path: Sequence[tuple[float, float]],
              proximity: np.ndarray | None, lamps: np.ndarray,
              movers: Sequence[tuple[str, tuple[float, ...], tuple[float, float, float]]]
              ) -> np.ndarray:
        """The picture: ``pose`` (x mm, y mm, theta rad), the centre's ``path`` so far,
        the last raw IR readings, the lamps where they are, the movable obstacles (kind,
        size, pose)."""
        self._static(world)
        self._extend_trail(path)
        img = self._lit(np.asarray(lamps, dtype=float).reshape(-1, 2)).copy()
        img[self.trail] = PATH
        for kind, size, (mx, my, angle) in movers:
            if kind == "cylinder":
                self._disc(img, mx, my, size[0], MOVABLE)
            else:
                self._polygon(img, _box(mx, my, size, angle), MOVABLE)
        for lx, ly in np.asarray(lamps, dtype=float).reshape(-1, 2):
            self._disc(img, lx, ly, LAMP_MM + 3, LAMP_EDGE)
            self._disc(img, lx, ly, LAMP_MM, LAMP)
        self._robot(img, pose, proximity)
        return img

    # --- the static part ------------------------------------------------------------------

    def _lit(self, lamps: np.ndarray) -> np.ndarray:
        """The background with the lamps' pale reach on the floor (drawn again only when
        the lamps have moved)."""
        key = lamps.tobytes()
        if key != self._lamps_key:
            img = self._background.copy()
            floor = (img == FLOOR).all(axis=2)
            for lx, ly in lamps:
                self._disc(img, lx, ly, self.robot.light_range, LAMP, HALO_ALPHA, floor)
            self._lit_background, self._lamps_key = img, key
        return self._lit_background

    def _static(self, world: World) -> None:
        key = world.model_dump_json(exclude={"lights"})
        if key == self._world_key:
            return
        self._world_key = key
        img = np.empty((*self.shape, 3), dtype=np.uint8)
        img[:] = OUTSIDE
        a = world.arena
        c0, r1 = self.px(0.0, 0.0)
        c1, r0 = self.px(a.width, a.height)
        img[int(r0):int(np.ceil(r1)), int(c0):int(np.ceil(c1))] = FLOOR
        for b in world.boxes:
            if not b.movable:
                self._polygon(img, np.array(b.corners(), dtype=float), STATIC)
        for c in world.cylinders:
            if not c.movable:
                self._disc(img, c.center[0], c.center[1], c.radius, STATIC)
        corners = [(0.0, 0.0), (a.width, 0.0), (a.width, a.height), (0.0, a.height)]
        for p, q in zip(corners, corners[1:] + corners[:1], strict=True):
            self._segment(img, p, q, 2.5 / self.scale, WALL)
        for w in world.walls:
            self._segment(img, w.start, w.end, max(world.wall_thickness / 2, 1.0 / self.scale),
                          WALL)
        self._background = img
        self._lamps_key = None

    # --- primitives: each touches only the pixels of its bounding box ----------------------

    def _window(self, x0: float, y0: float, x1: float, y1: float
                ) -> tuple[slice, slice, np.ndarray, np.ndarray] | None:
        """Rows and columns covering the mm box, and the mm coordinates of their pixel
        centres (x (1, w), y (h, 1)); None when it lies outside the picture."""
        c0, r1 = self.px(x0, y0)
        c1, r0 = self.px(x1, y1)
        h, w = self.shape
        i0, i1 = max(int(np.floor(r0)), 0), min(int(np.ceil(r1)) + 1, h)
        j0, j1 = max(int(np.floor(c0)), 0), min(int(np.ceil(c1)) + 1, w)
        if i0 >= i1 or j0 >= j1:
            return None
        xs = (np.arange(j0, j1) + 0.5) / self.scale - MARGIN
        ys = (h - np.arange(i0, i1) - 0.5) / self.scale - MARGIN
        return slice(i0, i1), slice(j0, j1), xs[None, :], ys[:, None]

    def _paint(self, img: np.ndarray, rows: slice, cols: slice, mask: np.ndarray,
               color: tuple[int, int, int], alpha: float) -> None:
        part = img[rows, cols]
        if alpha >= 1.0:
            part[mask] = color
        else:
            part[mask] = (part[mask] * (1 - alpha) + np.array(color) * alpha).astype(np.uint8)

    def _disc(self, img: np.ndarray, x: float, y: float, r: float,
              color: tuple[int, int, int], alpha: float = 1.0,
              where: np.ndarray | None = None) -> None:
        win = self._window(x - r, y - r, x + r, y + r)
        if win is not None:
            rows, cols, xs, ys = win
            mask = (xs - x) ** 2 + (ys - y) ** 2 <= r * r
            if where is not None:
                mask &= where[rows, cols]
            self._paint(img, rows, cols, mask, color, alpha)

    def _segment(self, img: np.ndarray, p: Sequence[float], q: Sequence[float], half: float,
                 color: tuple[int, int, int]) -> None:
        (px_, py_), (qx, qy) = p, q
        win = self._window(min(px_, qx) - half, min(py_, qy) - half, max(px_, qx) + half,
                           max(py_, qy) + half)
        if win is None:
            return
        rows, cols, xs, ys = win
        dx, dy = qx - px_, qy - py_
        length2 = dx * dx + dy * dy
        t = np.clip(((xs - px_) * dx + (ys - py_) * dy) / length2, 0.0, 1.0) if length2 else 0.0
        mask = (xs - px_ - t * dx) ** 2 + (ys - py_ - t * dy) ** 2 <= half * half
        self._paint(img, rows, cols, mask, color, 1.0)

    def _polygon(self, img: np.ndarray, corners: np.ndarray, color: tuple[int, int, int]) -> None:
        """A convex polygon (a box's corners, either winding)."""
        win = self._window(*corners.min(axis=0), *corners.max(axis=0))
        if win is None:
            return
        rows, cols, xs, ys = win
        nxt = np.roll(corners, -1, axis=0)
        cross = [(q[0] - p[0]) * (ys - p[1]) - (q[1] - p[1]) * (xs - p[0])
                 for p, q in zip(corners, nxt, strict=True)]
        inside = np.logical_and.reduce([c >= 0 for c in cross]) | \
            np.logical_and.reduce([c <= 0 for c in cross])
        self._paint(img, rows, cols, inside, color, 1.0)

    def _points(self, img: np.ndarray | None, xs: np.ndarray, ys: np.ndarray,
                colors: np.ndarray | tuple[int, int, int] | None = None) -> None:
        """Set the pixels under these mm points (to ``colors``, or in the trail)."""
        col, row = self.px(xs, ys)
        col, row = col.astype(int), row.astype(int)
        h, w = self.shape
        ok = (row >= 0) & (row < h) & (col >= 0) & (col < w)
        if img is None:
            self.trail[row[ok], col[ok]] = True
        else:
            img[row[ok], col[ok]] = colors if not isinstance(colors, np.ndarray) else colors[ok]

    def _extend_trail(self, path: Sequence[tuple[float, float]]) -> None:
        """Draw the path's new pieces into the trail (each point once: a frame need not
        redraw the whole path)."""
        if len(path) < self._drawn:
            self.clear_path()
        start = max(self._drawn - 1, 0)
        if len(path) - start < 2:
            return
        pts = np.asarray(path[start:], dtype=float)
        step = np.hypot(*np.diff(pts, axis=0).T)
        for (x0, y0), (x1, y1), d in zip(pts[:-1], pts[1:], step, strict=True):
            n = max(int(d * self.scale * 2), 1) + 1
            t = np.linspace(0.0, 1.0, n)
            self._points(None, x0 + t * (x1 - x0), y0 + t * (y1 - y0))
        self._drawn = len(path)

    def _robot(self, img: np.ndarray, pose: Sequence[float], proximity: np.ndarray | None) -> None:
        x, y, theta = (float(v) for v in pose)
        c, s = np.cos(theta), np.sin(theta)
        lay = self.layout
        heads = theta + lay.headings
        sx = x + c * lay.positions[:, 0] - s * lay.positions[:, 1]
        sy = y + s * lay.positions[:, 0] + c * lay.positions[:, 1]
        level = np.zeros(lay.count) if proximity is None else \
            np.clip(np.asarray(proximity, dtype=float) / self.robot.ir_max, 0.0, 1.0)
        n = max(int(self.robot.ir_range * self.scale * 1.5), 2)
        t = np.linspace(0.0, self.robot.ir_range, n)
        for i in range(lay.count):
            tint = (RAY_IDLE + level[i] * (RAY_HOT - RAY_IDLE)).astype(np.uint8)
            self._points(img, sx[i] + t * np.cos(heads[i]), sy[i] + t * np.sin(heads[i]),
                         (int(tint[0]), int(tint[1]), int(tint[2])))
        self._disc(img, x, y, self.robot.radius, ROBOT)
        self._segment(img, (x, y), (x + c * self.robot.radius, y + s * self.robot.radius),
                      max(1.5 / self.scale, self.robot.radius / 8), (255, 255, 255))


def _box(x: float, y: float, size: tuple[float, ...], angle: float) -> np.ndarray:
    w, h = size[0] / 2, size[1] / 2
    c, s = np.cos(angle), np.sin(angle)
    local = np.array([(-w, -h), (w, -h), (w, h), (-w, h)])
    return np.column_stack((x + c * local[:, 0] - s * local[:, 1],
                            y + s * local[:, 0] + c * local[:, 1]))
