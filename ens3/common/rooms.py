"""Random rooms: a seeded generator of phototaxis worlds (``ens3 world generate``).

Fresh worlds that no choice has seen are what a sealed test suite and a curriculum of
changing rooms need (docs/worlds.md). ``random_world(rng, name, kind)`` draws one world document
(a dict in the format of docs/worlds.md, validated with ``parse_world``);
``generated_worlds(seed, n, kinds)`` gives ``n`` of them, the same for the same seed and kinds.
Each world:

* an arena 1.0–1.6 m a side, square in half of them, rectangular in the others;
* a **kind**: ``mid`` (one or two lamps, the first ≥ 400 mm from every wall), ``centre`` (as
  ``mid``, but the first lamp ≥ 550 mm from every wall, in an arena ≥ 1.2 m a side), ``wall``
  (one or two lamps, the first 60–250 mm from a wall), ``screen`` (one lamp; a straight screen
  400–700 mm long, 150–300 mm from it, stands between it and every start), ``moving`` (one
  lamp on a closed path of 1–3 waypoints, 10–20 mm/s), ``bay`` (as ``screen``, but the wall juts
  from an arena wall across 45–70 % of the floor, so the only way to the lamp is round its free
  end), ``pursuit`` (one lamp going round a rectangle with sides of 400–700 mm, 12–22 mm/s).
  Kinds come in the cycle given (``KINDS`` by default: any 8 consecutive worlds hold 3 mid,
  2 screen, 2 wall, 1 moving);
* 1–4 boxes and cylinders, none within 150 mm of a lamp (or of a lamp's path), none on the screen;
* starts from a ``start_region`` (the whole floor, or the far side of the screen) with
  ``min_lamp_distance = 350``: every episode begins in the dark.

experiments/worlds/rooms.toml (phototaxis.toml's rooms) is ``generated_worlds(3000, 75,
("mid", "screen", "centre", "wall", "moving", "screen", "mid", "centre"))``, as a test checks.
"""

from __future__ import annotations

import itertools
import math
from typing import Any

import numpy as np

from ens3.common.errors import Ens3Error
from ens3.common.world import World, parse_world

KINDS = ("mid", "screen", "wall", "moving", "mid", "screen", "wall", "mid")
ALL_KINDS = ("mid", "centre", "wall", "screen", "bay", "moving", "pursuit")
DARK = 350.0  # min_lamp_distance of every generated world, mm
MID = 400.0  # a mid-floor lamp is at least this far from every arena wall, mm
CENTRE = 550.0  # a centre lamp is at least this far from every arena wall, mm
EDGE = 80.0  # the start region keeps this far from the arena walls, mm
LAMP_CLEAR = 150.0  # no obstacle this close to a lamp or its path, mm


def _u(rng: np.random.Generator, lo: float, hi: float) -> float:
    return round(float(rng.uniform(lo, hi)), 1)


def _lamp_mid(rng: np.random.Generator, w: float, h: float, gap: float = MID) -> tuple[float, float]:
    return _u(rng, gap, w - gap), _u(rng, gap, h - gap)


def _lamp_wall(rng: np.random.Generator, w: float, h: float) -> tuple[float, float]:
    """60–250 mm from one (random) wall, anywhere along it (≥ 60 mm from the others)."""
    gap, along = _u(rng, 60, 250), rng.uniform(0, 1)
    side = int(rng.integers(4))
    if side in (0, 1):  # left, right
        x = gap if side == 0 else round(w - gap, 1)
        return x, round(60 + float(along) * (h - 120), 1)
    y = gap if side == 2 else round(h - gap, 1)
    return round(60 + float(along) * (w - 120), 1), y


def _lamp_any(rng: np.random.Generator, w: float, h: float) -> tuple[float, float]:
    return _u(rng, 60, w - 60), _u(rng, 60, h - 60)


def _pursuit(rng: np.random.Generator, w: float, h: float) -> dict[str, Any]:
    """A lamp at a corner of a rectangle (sides 400–700 mm, ≥ 200 mm from the walls) that goes
    round it, either way, at 12–22 mm/s."""
    a, b = _u(rng, 400, min(700, w - 400)), _u(rng, 400, min(700, h - 400))
    x0, y0 = _u(rng, 200, w - 200 - a), _u(rng, 200, h - 200 - b)
    corners = [[x0, y0], [round(x0 + a, 1), y0], [round(x0 + a, 1), round(y0 + b, 1)],
               [x0, round(y0 + b, 1)]]
    if rng.uniform() < 0.5:
        corners = [corners[0], *corners[:0:-1]]
    return {"position": corners[0], "path": {"waypoints": corners[1:], "speed": _u(rng, 12, 22)}}


def _segment_distance(p: tuple[float, float], a: tuple[float, float], b: tuple[float, float]) -> float:
    ax, ay, bx, by = a[0], a[1], b[0], b[1]
    dx, dy = bx - ax, by - ay
    t = 0.0 if dx == dy == 0 else max(0.0, min(1.0, ((p[0] - ax) * dx + (p[1] - ay) * dy) / (dx * dx + dy * dy)))
    return math.hypot(p[0] - (ax + t * dx), p[1] - (ay + t * dy))


def _screen(rng: np.random.Generator, w: float, h: float) -> tuple[dict, tuple[float, float], dict] | None:
    """An axis-aligned screen, the lamp behind it, and the start region on the other side; None
    when the draw does not fit (the caller draws again)."""
    length, gap = _u(rng, 400, 700), _u(rng, 150, 300)
    side = int(rng.integers(4))  # which side of the screen the starts are: 0 left, 1 right, 2 below, 3 above
    span_w, span_h = (w, h) if side < 2 else (h, w)  # across the screen / along it
    if length > span_h - 300:
        return None
    pos = _u(rng, 350, span_w - gap - 200)  # the screen's coordinate across, from the start side
    lamp_across = pos + gap
    mid_along = _u(rng, 150 + length / 2, span_h - 150 - length / 2)
    lamp_along = _u(rng, mid_along - length / 2 + 100, mid_along + length / 2 - 100)

    def put(across: float, along: float) -> tuple[float, float]:
        """From (across, along) measured from the start side to arena (x, y)."""
        if side == 0:
            return round(across, 1), round(along, 1)
        if side == 1:
            return round(w - across, 1), round(along, 1)
        if side == 2:
            return round(along, 1), round(across, 1)
        return along, round(h - across, 1)  # unrounded, so the shipped rooms regenerate byte for byte

    a, b = put(pos, mid_along - length / 2), put(pos, mid_along + length / 2)
    lamp = put(lamp_across, lamp_along)
    far = round(pos - 60, 1)  # the start region ends 60 mm short of the screen
    if side == 0:
        region = {"x": [EDGE, far], "y": [EDGE, h - EDGE]}
    elif side == 1:
        region = {"x": [round(w - far, 1), w - EDGE], "y": [EDGE, h - EDGE]}
    elif side == 2:
        region = {"x": [EDGE, w - EDGE], "y": [EDGE, far]}
    else:
        region = {"x": [EDGE, w - EDGE], "y": [round(h - far, 1), h - EDGE]}
    return {"from": list(a), "to": list(b)}, lamp, region


def _bay(rng: np.random.Generator, w: float, h: float) -> tuple[dict, tuple[float, float], dict] | None:
    """A wall jutting from one arena wall across 45–70 % of the floor, the lamp in the bay behind
    it (150–300 mm from it) and every start on the other side: the only way in is round the
    wall's free end. None when the draw does not fit (the caller draws again)."""
    side = int(rng.integers(4))  # the arena wall it leaves: 0 left, 1 right, 2 bottom, 3 top
    flip = bool(rng.uniform() < 0.5)  # the bay on the high or the low side of the jut
    span_along, span_across = (w, h) if side < 2 else (h, w)
    length = _u(rng, 0.45 * span_along, 0.7 * span_along)
    pos, gap = _u(rng, 0.35 * span_across, 0.65 * span_across), _u(rng, 150, 300)
    if pos + gap > span_across - 120 or pos - 60 < EDGE + 150:
        return None
    lamp_along = _u(rng, 120, length - 120)

    def put(along: float, across: float) -> tuple[float, float]:
        """From (along the jut from its arena wall, across it) to arena (x, y)."""
        across = span_across - across if flip else across
        if side == 0:
            return round(along, 1), round(across, 1)
        if side == 1:
            return round(w - along, 1), round(across, 1)
        if side == 2:
            return round(across, 1), round(along, 1)
        return round(across, 1), round(h - along, 1)

    a, b = put(0.0, pos), put(length, pos)
    lamp = put(lamp_along, pos + gap)
    (x0, y0), (x1, y1) = put(EDGE, EDGE), put(span_along - EDGE, pos - 60)  # the start side
    region = {"x": [min(x0, x1), max(x0, x1)], "y": [min(y0, y1), max(y0, y1)]}
    return {"from": list(a), "to": list(b)}, lamp, region


def _obstacles(rng: np.random.Generator, w: float, h: float, keep_clear: list[tuple[tuple[float, float], tuple[float, float]]],
               screens: list[dict]) -> tuple[list[dict], list[dict]]:
    """1–4 boxes and cylinders, each ≥ LAMP_CLEAR from every segment in ``keep_clear`` (lamps
    as zero-length segments, lamp paths leg by leg) and ≥ 120 mm from every screen."""
    boxes: list[dict] = []
    cylinders: list[dict] = []
    for _ in range(int(rng.integers(1, 5))):
        for _try in range(50):
            c = (_u(rng, 150, w - 150), _u(rng, 150, h - 150))
            r = 80.0  # a bound on the obstacle's half extent
            if any(_segment_distance(c, a, b) < LAMP_CLEAR + r for a, b in keep_clear):
                continue
            if any(_segment_distance(c, tuple(s["from"]), tuple(s["to"])) < 120 + r for s in screens):
                continue
            if any(math.dist(c, o["center"]) < 2 * r + 60 for o in boxes + cylinders):
                continue
            if rng.uniform() < 0.5:
                boxes.append({"center": list(c), "size": [_u(rng, 60, 140), _u(rng, 40, 100)],
                              "angle": _u(rng, 0, 180)})
            else:
                cylinders.append({"center": list(c), "radius": _u(rng, 25, 50)})
            break
    return boxes, cylinders


def random_world(rng: np.random.Generator, name: str, kind: str | None = None) -> dict[str, Any]:
    """One world document (docs/worlds.md) of ``kind`` (one of ``ALL_KINDS``; drawn from
    ``KINDS`` if None)."""
    kind = kind or str(rng.choice(sorted(set(KINDS))))
    if kind not in ALL_KINDS:  # else it would quietly become a wall room
        raise Ens3Error(f"kinds: {kind} is not one of {', '.join(ALL_KINDS)}")
    least = 1200 if kind == "centre" else 1000
    while True:
        w = _u(rng, least, 1600)
        h = w if rng.uniform() < 0.5 else _u(rng, least, 1600)
        doc: dict[str, Any] = {"name": name, "arena": {"width": w, "height": h}}
        region: dict[str, Any] = {"x": [EDGE, round(w - EDGE, 1)], "y": [EDGE, round(h - EDGE, 1)]}
        lights: list[dict[str, Any]] = []
        walls: list[dict] = []
        if kind in ("screen", "bay"):
            drawn = _screen(rng, w, h) if kind == "screen" else _bay(rng, w, h)
            if drawn is None:
                continue
            wall, lamp, region = drawn
            walls.append(wall)
            lights.append({"position": list(lamp)})
        elif kind == "pursuit":
            lights.append(_pursuit(rng, w, h))
        elif kind == "moving":
            lamp = (_u(rng, 200, w - 200), _u(rng, 200, h - 200))
            points = [[_u(rng, 200, w - 200), _u(rng, 200, h - 200)] for _ in range(int(rng.integers(1, 4)))]
            lights.append({"position": list(lamp), "path": {"waypoints": points, "speed": _u(rng, 10, 20)}})
        else:
            first = (_lamp_mid(rng, w, h) if kind == "mid" else
                     _lamp_mid(rng, w, h, CENTRE) if kind == "centre" else _lamp_wall(rng, w, h))
            lights.append({"position": list(first)})
            if rng.uniform() < 0.4:  # a second lamp anywhere, ≥ 500 mm from the first
                second = _lamp_any(rng, w, h)
                if math.dist(first, second) >= 500:
                    lights.append({"position": list(second)})
        keep: list[tuple[tuple[float, float], tuple[float, float]]] = []
        for lamp_doc in lights:
            p = tuple(lamp_doc["position"])
            keep.append((p, p))
            if "path" in lamp_doc:
                pts = [p, *(tuple(q) for q in lamp_doc["path"]["waypoints"]), p]
                keep += list(itertools.pairwise(pts))
        boxes, cylinders = _obstacles(rng, w, h, keep, walls)
        doc.update(walls=walls, boxes=boxes, cylinders=cylinders, lights=lights,
                   start_region={**region, "min_lamp_distance": DARK})
        try:
            world = parse_world(doc, name)
            probe = np.random.default_rng(0)
            for _ in range(5):
                world.sample_start(probe)  # a dark, free start can be drawn
        except (Ens3Error, ValueError):  # a draw that does not fit: draw again
            continue
        return doc


def generated_worlds(seed: int, n: int, kinds: tuple[str, ...] = KINDS) -> list[tuple[str, World]]:
    """``n`` worlds from generator seed ``seed``: (kind, world), kinds cycling through ``kinds``."""
    if not kinds:
        raise Ens3Error("kinds: none given")
    rng = np.random.default_rng(seed)
    out = []
    for i in range(n):
        kind = kinds[i % len(kinds)]
        doc = random_world(rng, f"gen{seed}_{i:02d}_{kind}", kind)
        out.append((kind, parse_world(doc, doc["name"])))
    return out


def to_toml(doc: dict[str, Any]) -> str:
    """A world document as TOML text (inline tables; enough for these documents)."""
    def value(v: Any) -> str:
        if isinstance(v, dict):
            return "{ " + ", ".join(f"{k} = {value(x)}" for k, x in v.items()) + " }"
        if isinstance(v, list | tuple):
            return "[" + ", ".join(value(x) for x in v) + "]"
        if isinstance(v, str):
            return '"' + v + '"'
        return repr(float(v)) if isinstance(v, float) else str(v)

    lines = [f"{k} = {value(v)}" for k, v in doc.items() if not isinstance(v, list) or v]
    return "\n".join(lines) + "\n"


def world_set_toml(worlds: list[World], comment: str = "") -> str:
    """Worlds as one world-set file (``[[worlds]]`` tables, docs/worlds.md)."""
    lines = [f"# {line}" for line in comment.splitlines()]
    for world in worlds:
        lines += ["", "[[worlds]]", to_toml(world.model_dump(exclude_defaults=True)).rstrip()]
    return "\n".join(lines).lstrip("\n") + "\n"
