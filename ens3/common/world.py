"""World files (TOML, docs/design.md §3): the arena, its walls, obstacles, lamps and start poses.

Pure models plus one reader. A world travels inside job messages as ``World.model_dump()``
and comes back with ``World.model_validate``. Millimetres; angles are degrees in the file and
radians only where ``sample_start`` hands a pose to the simulator. The format is described
field by field in ``docs/worlds.md``.

Validation rejects what the simulator could not honour: geometry outside the arena, and start
poses (or a start region) where a robot would already overlap or nearly touch something.
"""

from __future__ import annotations

import itertools
import math
from importlib import resources
from pathlib import Path
from typing import Annotated, Any

import numpy as np
from pydantic import BaseModel, ConfigDict, Field, model_validator

from ens3.common import limits as L
from ens3.common.errors import Ens3Error, parse_toml, read_text, validated

Coordinate = Annotated[float, Field(ge=-L.MAX_COORDINATE_MM, le=L.MAX_COORDINATE_MM)]
Vec2 = tuple[Coordinate, Coordinate]
Range = tuple[float, float]
START_CLEARANCE = 40.0  # mm from a start's centre to anything: Khepera radius 27.5 + 12.5 margin
_WORLDS_PACKAGE = "ens3.worker.sim.worlds"
_GRID = 24  # grid points per axis when checking that a start region has free space
_MAX_TRIES = 10_000  # rejection-sampling attempts for a start in a region
_LAMP_STREAM = 0x1A4D  # the lamps' own generator per episode: the start's draws stay as they were

_CONFIG = ConfigDict(
    extra="forbid", frozen=True, allow_inf_nan=False, validate_by_name=True, validate_by_alias=True,
    serialize_by_alias=True,
)


class Arena(BaseModel):
    """The rectangle ``[0, width] × [0, height]``, closed by four walls."""

    model_config = _CONFIG
    width: float = Field(gt=0, le=L.MAX_ARENA_SIDE_MM)
    height: float = Field(gt=0, le=L.MAX_ARENA_SIDE_MM)

    @model_validator(mode="after")
    def _area(self) -> Arena:
        if self.width * self.height > L.MAX_ARENA_AREA_MM2:
            raise ValueError(f"area {self.width * self.height:.3g} mm² exceeds "
                             f"{L.MAX_ARENA_AREA_MM2:.3g} mm²")
        return self


class Wall(BaseModel):
    """A thin straight wall from one point to another."""

    model_config = _CONFIG
    start: Vec2 = Field(alias="from")
    end: Vec2 = Field(alias="to")

    @model_validator(mode="after")
    def _length(self) -> Wall:
        if self.start == self.end:
            raise ValueError("from and to are the same point")
        return self


class Box(BaseModel):
    """A rectangle ``size = [w, h]`` centred at ``center``, turned ``angle`` degrees CCW."""

    model_config = _CONFIG
    center: Vec2
    size: tuple[Coordinate, Coordinate]
    angle: float = 0.0
    movable: bool = False

    @model_validator(mode="after")
    def _size(self) -> Box:
        if min(self.size) <= 0:
            raise ValueError("size: both sides must be > 0")
        return self

    def corners(self) -> list[Vec2]:
        """The four corners in world coordinates, counter-clockwise."""
        c, s = math.cos(math.radians(self.angle)), math.sin(math.radians(self.angle))
        hw, hh = self.size[0] / 2, self.size[1] / 2
        local = [(-hw, -hh), (hw, -hh), (hw, hh), (-hw, hh)]
        cx, cy = self.center
        return [(cx + c * x - s * y, cy + s * x + c * y) for x, y in local]


class Cylinder(BaseModel):
    """A round obstacle."""

    model_config = _CONFIG
    center: Vec2
    radius: float = Field(gt=0, le=L.MAX_COORDINATE_MM)
    movable: bool = False


MAX_WAYPOINTS = 64  # of one lamp's path
MAX_LAMP_SPEED = 1000.0  # mm/s; the robot's top speed is 80


class LampPath(BaseModel):
    """Where a lamp moves: from its ``position`` through the ``waypoints`` in order and straight
    back to ``position``, round and round, at ``speed`` mm/s (a closed loop)."""

    model_config = _CONFIG
    waypoints: list[Vec2] = Field(min_length=1, max_length=MAX_WAYPOINTS)
    speed: float = Field(gt=0, le=MAX_LAMP_SPEED, description="mm/s along the path")


class LampRegion(BaseModel):
    """Where a lamp may stand: each episode draws its position uniformly from the box ``x`` ×
    ``y``, at least ``clearance`` mm from every wall and obstacle (:meth:`World.for_episode`)."""

    model_config = _CONFIG
    x: Range
    y: Range
    clearance: float = Field(100.0, ge=0, le=L.MAX_COORDINATE_MM,
                             description="mm from the drawn lamp to every wall and obstacle")

    @model_validator(mode="after")
    def _ordered(self) -> LampRegion:
        for name in ("x", "y"):
            lo, hi = getattr(self, name)
            if lo > hi:
                raise ValueError(f"{name}: lower bound {lo} is above upper bound {hi}")
        return self

    def contains(self, p: Vec2) -> bool:
        return self.x[0] <= p[0] <= self.x[1] and self.y[0] <= p[1] <= self.y[1]


class Light(BaseModel):
    """A lamp: a point light source (it is not an obstacle); it stands still, moves along a
    ``path``, or stands where each episode draws it from a ``region`` (``position`` is then
    only where drawings of the world show it, and must lie in the region)."""

    model_config = _CONFIG
    position: Vec2
    path: LampPath | None = None
    region: LampRegion | None = None

    @model_validator(mode="after")
    def _moves(self) -> Light:
        if self.path is not None and all(p == self.position for p in self.path.waypoints):
            raise ValueError("path: every waypoint is the lamp's position; it would not move")
        if self.region is not None and self.path is not None:
            raise ValueError("a lamp has a path or a region, not both")
        if self.region is not None and not self.region.contains(self.position):
            raise ValueError(f"position {list(self.position)} lies outside its region")
        return self

    def position_at(self, t: float) -> tuple[float, float]:
        """Where the lamp is ``t`` seconds into an episode (the same floats for the same ``t``,
        so an episode's lamps do not depend on its batch)."""
        if self.path is None:
            return self.position
        points = [self.position, *self.path.waypoints, self.position]
        legs = [math.dist(a, b) for a, b in itertools.pairwise(points)]
        s = (t * self.path.speed) % sum(legs)
        for (a, b), leg in zip(itertools.pairwise(points), legs, strict=True):
            if s <= leg and leg > 0:
                f = s / leg
                return a[0] + f * (b[0] - a[0]), a[1] + f * (b[1] - a[1])
            s -= leg
        return self.position  # rounding at the very end of a lap


class StartPose(BaseModel):
    """One start: ``pose = [x, y, theta_deg]``."""

    model_config = _CONFIG
    pose: tuple[float, float, float]


class StartRegion(BaseModel):
    """Starts drawn uniformly from a box of positions and headings (degrees)."""

    model_config = _CONFIG
    x: Range
    y: Range
    theta: Range = (-180.0, 180.0)
    min_lamp_distance: float = Field(
        0.0, ge=0, le=L.MAX_COORDINATE_MM,
        description="starts at least this far from every lamp, mm (0: anywhere): begin in the dark")

    @model_validator(mode="after")
    def _ordered(self) -> StartRegion:
        for name in ("x", "y", "theta"):
            lo, hi = getattr(self, name)
            if lo > hi:
                raise ValueError(f"{name}: lower bound {lo} is above upper bound {hi}")
        return self


class World(BaseModel):
    """A world file, validated. Exactly one of ``starts`` or ``start_region`` must be given."""

    model_config = _CONFIG
    name: str = Field(min_length=1)
    arena: Arena
    wall_thickness: float = Field(10.0, ge=0, le=L.MAX_COORDINATE_MM, description="of the walls inside the arena, mm")
    walls: list[Wall] = []
    boxes: list[Box] = []
    cylinders: list[Cylinder] = []
    lights: list[Light] = []
    starts: list[StartPose] = []
    start_region: StartRegion | None = None

    @model_validator(mode="before")
    @classmethod
    def _count(cls, data: Any) -> Any:
        """Count shapes before parsing them: 200,000 walls must fail at once, not hang."""
        if isinstance(data, dict):
            lists = ("walls", "boxes", "cylinders", "lights", "starts")
            n = sum(len(v) for k in lists if isinstance(v := data.get(k), list))
            if n > L.MAX_SHAPES:
                raise ValueError(f"{n} walls, boxes, cylinders, lights and starts; at most "
                                 f"{L.MAX_SHAPES} allowed")
        return data

    @model_validator(mode="after")
    def _check(self) -> World:
        _check_inside(self)
        _check_starts(self)
        _check_lamp_regions(self)
        return self

    @property
    def moving_lamps(self) -> bool:
        """Does any lamp have a path?"""
        return any(lamp.path is not None for lamp in self.lights)

    @property
    def drawn_lamps(self) -> bool:
        """Does any lamp stand where each episode draws it (a ``region``)?"""
        return any(lamp.region is not None for lamp in self.lights)

    def for_episode(self, seed: int) -> World:
        """The world as the episode with this seed sees it: every lamp with a ``region`` stands
        at a position drawn for that seed (the same seed, the same place, whoever asks); the
        world itself when no lamp has one. The draws come from their own generator, so the
        episode's start and noise are what they would be without them."""
        if not self.drawn_lamps:
            return self
        rng = np.random.default_rng([seed, _LAMP_STREAM])
        lights = [lamp if lamp.region is None else
                  Light(position=self._draw_lamp(i, lamp.region, rng))
                  for i, lamp in enumerate(self.lights)]
        return self.model_copy(update={"lights": lights})

    def _draw_lamp(self, i: int, region: LampRegion, rng: np.random.Generator) -> Vec2:
        lo, hi = np.array([region.x[0], region.y[0]]), np.array([region.x[1], region.y[1]])
        for _ in range(_MAX_TRIES):
            x, y = (float(v) for v in rng.uniform(lo, hi))
            if self.clearance(x, y)[0] >= region.clearance:
                return x, y
        raise Ens3Error(f"world {self.name}: lights.{i}.region: no place {region.clearance:g} mm "
                        f"clear of walls and obstacles found")

    def lamp_positions(self, t: float) -> np.ndarray:
        """(lamps, 2): every lamp's position ``t`` seconds into an episode."""
        return np.array([lamp.position_at(t) for lamp in self.lights], dtype=float).reshape(-1, 2)

    @property
    def obstacle_count(self) -> int:
        """Walls inside the arena, boxes and cylinders (the arena's own four walls not counted)."""
        return len(self.walls) + len(self.boxes) + len(self.cylinders)

    def clearance(self, x: float, y: float) -> tuple[float, str]:
        """Distance from a point to the nearest wall or obstacle (0 inside one), and what it is."""
        return min(_distances(self, (x, y)), key=lambda d: d[0])

    def sample_start(self, rng: np.random.Generator) -> tuple[float, float, float]:
        """A start pose ``(x mm, y mm, theta rad)``: one of ``starts``, or a free pose in the region."""
        if self.starts:
            x, y, theta = self.starts[int(rng.integers(len(self.starts)))].pose
            return x, y, math.radians(theta)
        region = self.start_region
        assert region is not None  # the validator demands one of the two
        lo = np.array([region.x[0], region.y[0], region.theta[0]])
        hi = np.array([region.x[1], region.y[1], region.theta[1]])
        for _ in range(_MAX_TRIES):
            x, y, theta = (float(v) for v in rng.uniform(lo, hi))
            if self.clearance(x, y)[0] >= START_CLEARANCE and self._dark(x, y, region):
                return x, y, math.radians(theta)
        raise Ens3Error(f"world {self.name}: start_region: no free start found")

    def _dark(self, x: float, y: float, region: StartRegion) -> bool:
        """Far enough from every lamp (``start_region.min_lamp_distance``)?"""
        d = region.min_lamp_distance
        return all(math.hypot(x - lx, y - ly) >= d for lx, ly in (p.position for p in self.lights))

    def check_start(self, x: float, y: float) -> None:
        """Raise ``ValueError`` if a robot centred at ``(x, y)`` would overlap or nearly touch anything."""
        gap, what = self.clearance(x, y)
        if gap < START_CLEARANCE:
            raise ValueError(
                f"start ({x:g}, {y:g}) is {gap:.0f} mm from {what}; "
                f"a start needs {START_CLEARANCE:g} mm of free space"
            )


def _distances(world: World, p: Vec2) -> list[tuple[float, str]]:
    a = world.arena
    out = [(min(p[0], a.width - p[0], p[1], a.height - p[1]), "the arena wall")]
    half = world.wall_thickness / 2
    out += [
        (max(0.0, _segment_distance(p, w.start, w.end) - half), f"walls.{i}")
        for i, w in enumerate(world.walls)
    ]
    out += [(_polygon_distance(p, b.corners()), f"boxes.{i}") for i, b in enumerate(world.boxes)]
    out += [
        (max(0.0, math.dist(p, c.center) - c.radius), f"cylinders.{i}")
        for i, c in enumerate(world.cylinders)
    ]
    return out


def _segment_distance(p: Vec2, a: Vec2, b: Vec2) -> float:
    ax, ay = b[0] - a[0], b[1] - a[1]
    t = ((p[0] - a[0]) * ax + (p[1] - a[1]) * ay) / (ax * ax + ay * ay)
    t = min(1.0, max(0.0, t))
    return math.dist(p, (a[0] + t * ax, a[1] + t * ay))


def _polygon_distance(p: Vec2, corners: list[Vec2]) -> float:
    """Distance to a convex CCW polygon; 0 inside."""
    edges = list(zip(corners, corners[1:] + corners[:1], strict=True))
    inside = all((b[0] - a[0]) * (p[1] - a[1]) - (b[1] - a[1]) * (p[0] - a[0]) >= 0 for a, b in edges)
    return 0.0 if inside else min(_segment_distance(p, a, b) for a, b in edges)


def _check_inside(world: World) -> None:
    """Every point of the geometry must lie within the arena."""
    points: list[tuple[str, Vec2]] = []
    for i, wall in enumerate(world.walls):
        points += [(f"walls.{i}.from", wall.start), (f"walls.{i}.to", wall.end)]
    for i, b in enumerate(world.boxes):
        points += [(f"boxes.{i}", c) for c in b.corners()]
    for i, c in enumerate(world.cylinders):
        r = c.radius
        points += [(f"cylinders.{i}", (c.center[0] + dx, c.center[1] + dy))
                   for dx, dy in ((r, 0), (-r, 0), (0, r), (0, -r))]
    points += [(f"lights.{i}.position", lamp.position) for i, lamp in enumerate(world.lights)]
    points += [(f"lights.{i}.path.waypoints.{j}", p) for i, lamp in enumerate(world.lights)
               if lamp.path is not None for j, p in enumerate(lamp.path.waypoints)]
    points += [(f"lights.{i}.region", corner) for i, lamp in enumerate(world.lights)
               if (box := lamp.region) is not None
               for corner in ((box.x[0], box.y[0]), (box.x[1], box.y[1]))]
    w, h = world.arena.width, world.arena.height
    for where, (x, y) in points:
        if not (0 <= x <= w and 0 <= y <= h):
            raise ValueError(f"{where}: ({x:g}, {y:g}) lies outside the {w:g} x {h:g} arena")


def _check_starts(world: World) -> None:
    if bool(world.starts) == (world.start_region is not None):
        raise ValueError("give exactly one of starts (a list of poses) or start_region")
    for i, s in enumerate(world.starts):
        try:
            world.check_start(s.pose[0], s.pose[1])
        except ValueError as exc:
            raise ValueError(f"starts.{i}: {exc}") from None
    if world.start_region is not None and not _region_has_room(world, world.start_region):
        raise ValueError(
            f"start_region: no position in it is {START_CLEARANCE:g} mm clear of walls and obstacles"
        )


def _check_lamp_regions(world: World) -> None:
    for i, lamp in enumerate(world.lights):
        r = lamp.region
        if r is None:
            continue
        xs, ys = np.linspace(r.x[0], r.x[1], _GRID), np.linspace(r.y[0], r.y[1], _GRID)
        if not any(world.clearance(float(x), float(y))[0] >= r.clearance for x in xs for y in ys):
            raise ValueError(f"lights.{i}.region: no position in it is {r.clearance:g} mm clear "
                             f"of walls and obstacles")


def _region_has_room(world: World, region: StartRegion) -> bool:
    xs = np.linspace(region.x[0], region.x[1], _GRID)
    ys = np.linspace(region.y[0], region.y[1], _GRID)
    return any(world.clearance(float(x), float(y))[0] >= START_CLEARANCE for x in xs for y in ys)


def builtin_worlds() -> list[str]:
    """Names of the worlds shipped in ``ens3/worker/sim/worlds/*.toml``."""
    folder = resources.files(_WORLDS_PACKAGE)
    return sorted(p.name.removesuffix(".toml") for p in folder.iterdir() if p.name.endswith(".toml"))


def parse_world(data: dict[str, Any], origin: str = "world") -> World:
    """Validate a decoded world document; errors name the origin and the field."""
    return validated(World, data, origin)


def load_world(name_or_path: str) -> World:
    """A built-in world by name, a world TOML file by path, or one world of a world set by
    ``path#name`` (a TOML file of ``[[worlds]]`` tables: many generated rooms in one file)."""
    if name_or_path in builtin_worlds():
        res = resources.files(_WORLDS_PACKAGE).joinpath(f"{name_or_path}.toml")
        return _parse_text(res.read_text(), f"worlds/{name_or_path}.toml")
    file, member = split_member(name_or_path)
    if member is not None:
        return _set_member(Path(file), member)
    path = Path(name_or_path)
    if not path.exists() and path.suffix != ".toml" and len(path.parts) == 1:
        raise Ens3Error(
            f"unknown world {name_or_path!r}: built-ins are {', '.join(builtin_worlds())}; "
            "or give the path of a .toml file"
        )
    return _parse_text(read_text(path), str(path))


def split_member(ref: str) -> tuple[str, str | None]:
    """``"rooms.toml#r7"`` → ``("rooms.toml", "r7")``; a reference without ``#`` (or a file
    whose own name holds one) has no member."""
    file, sep, member = ref.rpartition("#")
    if not sep or not file or Path(ref).exists():
        return ref, None
    return file, member


def resolve_world_ref(ref: str, base: Path) -> str:
    """A stage's world reference with its file made relative to ``base`` (the experiment's
    folder); a built-in name, or a file that is not there, is left as written."""
    file, member = split_member(ref)
    p = Path(file)
    candidate = p if p.is_absolute() else base / p
    if not candidate.exists():
        return ref
    return str(candidate) if member is None else f"{candidate}#{member}"


def world_set(path: Path) -> list[World]:
    """Every world of a world-set file, in file order (names must be unique)."""
    origin = str(path)
    data = parse_toml(read_text(path), origin)
    items = data.get("worlds")
    if set(data) != {"worlds"} or not isinstance(items, list) or not items:
        raise Ens3Error(f"{origin}: a world set holds one non-empty [[worlds]] array and nothing else")
    if len(items) > L.MAX_SHAPES:
        raise Ens3Error(f"{origin}: {len(items)} worlds; at most {L.MAX_SHAPES} allowed")
    worlds = [parse_world(w, f"{origin}: worlds.{i}") for i, w in enumerate(items)]
    names = [w.name for w in worlds]
    if len(set(names)) != len(names):
        dup = next(n for n in names if names.count(n) > 1)
        raise Ens3Error(f"{origin}: world name {dup!r} is given twice")
    return worlds


def _set_member(path: Path, member: str) -> World:
    worlds = {w.name: w for w in world_set(path)}
    if member not in worlds:
        raise Ens3Error(f"{path}: no world named {member!r} in this world set")
    return worlds[member]


def _parse_text(text: str, origin: str) -> World:
    return parse_world(parse_toml(text, origin), origin)
