"""Fit the robot model to a calibration recording: replay it in the simulator, least squares.

:func:`replay` re-plays a :class:`Recording`'s moves in the simulator from the protocol's start
pose, noise off: for each sample, as many control steps as its wheel counters say passed since
the last one (so the replay follows the robot's clock, not the link's), then the model's raw
IR and light readings. :func:`fit` adjusts the physical fields (:data:`FIELDS`, each with its
bounds) by ``scipy.optimize.least_squares`` on the residuals of the steady samples; for every
trial the per-sensor gains and offsets are solved in closed form (a linear fit of what the robot
read on what the model predicts, per sensor: variable projection), so the optimiser only sees
the few physical fields. Residuals are in units of the sensor noise (IR: ``ir_noise_sd``,
light: the ±``light_noise`` relative noise as an s.d. at the dark level), so a perfect model
leaves an RMS residual near 1. Uncertainties: the s.d. from the Jacobian at the optimum,
``s²·(JᵀJ)⁻¹`` with ``s²`` the residual variance.

A field the traces cannot identify (no lamp seen: the light fields; no wall seen: the IR
fields) is refused if it was asked for (:class:`Unidentifiable`, one line naming it) and left at
its value with a note if it was not. Same recording and seed ⇒ same fit: the only random numbers
are the seeded restarts.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass, field

import numpy as np
from scipy.optimize import least_squares

from ens3.common.errors import Ens3Error
from ens3.common.robot import RobotConfig
from ens3.common.world import World
from ens3.worker.robot.calibration import PULSES_PER_UNIT_SECOND, START, Recording
from ens3.worker.robot.protocol import SENSOR, SPEED
from ens3.worker.sim.khepera import PoseSensors, SimBody

# The physical fields the protocol can identify, with their bounds (what a Khepera I could be).
FIELDS: dict[str, tuple[float, float]] = {
    "mm_per_unit": (4.0, 16.0),
    "wheel_bias": (-0.05, 0.05),
    "ir_range": (40.0, 200.0),
    "ir_c": (2.0, 30.0),  # the IR curve's shape; its scale ir_m is the per-sensor gains'
    "light_range": (100.0, 800.0),
    "light_ref": (30.0, 300.0),
}
IR_FIELDS = ("ir_range", "ir_c")
LIGHT_FIELDS = ("light_range", "light_ref")
MIN_SWING = {"ir": 150.0, "light": 60.0}  # a sensor's predicted swing that identifies its gain
SEEN = {"ir": 200.0, "light": 60.0}  # a reading this far off its resting level: something seen


class Unidentifiable(Ens3Error):
    """A field asked for that the traces cannot identify."""


@dataclass
class Fit:
    """The outcome: the fitted model and per field its value, uncertainty and a note."""

    robot: RobotConfig
    fitted: dict[str, float]
    sd: dict[str, float]
    notes: dict[str, str]
    residual_before: float
    residual_after: float
    gains: dict[str, list[float]] = field(default_factory=dict)

    def summary(self) -> dict[str, object]:
        return {"fitted": {k: round(v, 6) for k, v in self.fitted.items()},
                "sd": {k: round(v, 6) for k, v in self.sd.items()},
                "notes": self.notes,
                "gains": {k: [round(g, 4) for g in v] for k, v in self.gains.items()},
                "residual_before": round(self.residual_before, 4),
                "residual_after": round(self.residual_after, 4)}


# --- replay ----------------------------------------------------------------------------------


def steps_per_sample(rec: Recording, dt: float) -> tuple[np.ndarray, np.ndarray]:
    """(steps, speeds): control steps of ``dt`` that passed before each sample, from the
    counters, and the wheel speeds (units) to run them at.

    Steps counted at the start of a standing move belong to the move before it (the robot was
    still moving when the last sample of that move was read); the protocol puts a pause
    between two moves, so a moving move's steps are all its own. A standing sample is one
    step at speed 0: the recording samples once a step, and the physics goes on (a robot
    pressed into a wall settles back when its motors stop).
    """
    n = len(rec)
    steps = np.zeros(n, dtype=int)
    speeds = np.zeros((n, 2), dtype=float)
    last = np.zeros(2)
    moving = (0.0, 0.0)
    for i in range(n):
        move = rec.moves[int(rec.move[i])]
        if move.moving:
            moving = (float(move.left), float(move.right))
        delta = np.abs(rec.before[i] - last)
        last = rec.before[i]
        top = max(abs(moving[0]), abs(moving[1]))
        if top > 0 and delta.max() > 0:
            seconds = float(delta.max()) / (top * PULSES_PER_UNIT_SECOND)
            steps[i] = round(seconds / dt)
            speeds[i] = moving
        elif not move.moving:
            steps[i] = 1  # standing: the counters are still, but time (and contact) goes on
    return steps, speeds


def quiet(robot: RobotConfig) -> RobotConfig:
    """The model without noise, per-sensor calibration or origin, at the firmware's speed range."""
    return robot.model_copy(update={
        "ir_noise_sd": 0.0, "light_noise": 0.0, "wheel_noise": (1.0, 1.0), "ir_gains": None,
        "ir_offsets": None, "light_gains": None, "light_offsets": None, "origin": None,
        "max_speed": float(SPEED[1])})


TRAJECTORY_FIELDS = ("mm_per_unit", "wheel_bias", "dt", "radius", "wheel_base")


def trajectory(rec: Recording, world: World, robot: RobotConfig,
               start: tuple[float, float, float] = START) -> np.ndarray:
    """(samples, 3): where the model's robot is at every sample of ``rec`` (x, y mm, theta
    rad), wheel noise off. Only the TRAJECTORY_FIELDS of ``robot`` matter."""
    model = quiet(robot)
    x, y, theta = start
    body = SimBody(world, model, np.random.default_rng(0), (x, y, math.radians(theta)))
    steps, speeds = steps_per_sample(rec, model.dt)
    poses = np.empty((len(rec), 3))
    top = model.max_speed
    for i in range(len(rec)):
        body.set_wheel_speeds(speeds[i, 0] / top, speeds[i, 1] / top)
        for _ in range(int(steps[i])):
            body.advance()
        poses[i] = body.pose()
    body.batch.close()
    return poses


def arcs(rec: Recording, robot: RobotConfig, start: tuple[float, float, float] = START,
         plan: tuple[np.ndarray, np.ndarray] | None = None) -> np.ndarray:
    """:func:`trajectory` in closed form: each sample's steps as one arc of the unicycle, which
    is exactly where the simulator puts a robot that touches nothing (its wheel kernel moves
    the body along the chord of that arc every step). The fit searches with this and scores
    its start and its end with the simulator itself."""
    steps, speeds = plan if plan is not None else steps_per_sample(rec, robot.dt)
    x, y, theta = start[0], start[1], math.radians(start[2])
    b, k, base = robot.wheel_bias, robot.mm_per_unit, robot.wheel_base
    poses = np.empty((len(rec), 3))
    for i in range(len(rec)):
        t = int(steps[i]) * robot.dt
        if t > 0:
            vl, vr = speeds[i, 0] * k * (1.0 - b), speeds[i, 1] * k * (1.0 + b)
            omega, v = (vr - vl) / base, 0.5 * (vl + vr)
            turn = omega * t
            if abs(turn) > 1e-12:
                x += v / omega * (math.sin(theta + turn) - math.sin(theta))
                y -= v / omega * (math.cos(theta + turn) - math.cos(theta))
            else:
                x += v * t * math.cos(theta)
                y += v * t * math.sin(theta)
            theta += turn
        poses[i] = (x, y, math.atan2(math.sin(theta), math.cos(theta)))
    return poses


def sense(poses: np.ndarray, world: World, robot: RobotConfig) -> tuple[np.ndarray, np.ndarray]:
    """The model's noiseless raw (IR, light) readings at each pose."""
    return PoseSensors(world).read(quiet(robot), poses)


def replay(rec: Recording, world: World, robot: RobotConfig,
           start: tuple[float, float, float] = START) -> tuple[np.ndarray, np.ndarray]:
    """The model's noiseless raw (IR, light) readings at every sample of ``rec``."""
    return sense(trajectory(rec, world, robot, start), world, robot)


# --- the per-sensor linear part ---------------------------------------------------------------


def _affine_fit(pred: np.ndarray, seen: np.ndarray,
                swing: float) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Per sensor (column): gain and offset of ``seen ≈ gain·pred + offset`` by least squares
    where the prediction swings by at least ``swing`` (else gain 1, offset the mean gap), and
    whether the gain was identified. Saturated readings (at the converter's top) are left out."""
    use = (seen < SENSOR[1]).astype(float)
    n = np.maximum(use.sum(axis=0), 1.0)
    sp, ss = (use * pred).sum(axis=0), (use * seen).sum(axis=0)
    spp, sps = (use * pred * pred).sum(axis=0), (use * pred * seen).sum(axis=0)
    var = n * spp - sp * sp
    with np.errstate(divide="ignore", invalid="ignore"):
        gain = (n * sps - sp * ss) / var
    masked = np.where(use > 0, pred, np.nan)
    wide = np.nan_to_num(np.nanmax(masked, axis=0) - np.nanmin(masked, axis=0)) \
        if use.any() else np.zeros(pred.shape[1])
    known = (wide >= swing) & (var > 0) & (gain > 0) & (use.sum(axis=0) >= 3)
    gains = np.where(known, gain, 1.0)
    offsets = (ss - gains * sp) / n
    return gains, offsets, known


def _apply(pred: np.ndarray, gains: np.ndarray, offsets: np.ndarray) -> np.ndarray:
    return np.clip(pred * gains + offsets, SENSOR[0], SENSOR[1])


# --- the fit ----------------------------------------------------------------------------------


class _Problem:
    """The residuals of a recording as a function of the physical fields being fitted."""

    def __init__(self, rec: Recording, world: World, base: RobotConfig,
                 start: tuple[float, float, float]) -> None:
        self.rec, self.world, self.base, self.start = rec, world, base, start
        # fitted: the steady samples off the wall (a robot pressed into a wall is contact, not
        # the sensor curve, and the simulator's sensors misread inside a wall's skin)
        self.keep = rec.steady & (rec.ir.max(axis=1) < base.bump_ir)
        self.ir_scale = max(base.ir_noise_sd, 1.0)
        self.light_scale = max(base.light_noise * base.light_dark / math.sqrt(3.0), 1.0)
        self._poses: dict[tuple[float, ...], np.ndarray] = {}  # by the trajectory's fields
        self._sensors = PoseSensors(world)
        self._plan = steps_per_sample(rec, base.dt)
        self.exact = False  # True: trajectories by the simulator; False: by arcs (the search)

    def close(self) -> None:
        self._poses.clear()

    def replay(self, robot: RobotConfig) -> tuple[np.ndarray, np.ndarray]:
        """:func:`replay`, each trajectory simulated once (the sensor fields do not move it)."""
        key = (float(self.exact), *(float(getattr(robot, f)) for f in TRAJECTORY_FIELDS))
        if key not in self._poses:
            if len(self._poses) > 256:
                self._poses.clear()
            poses = trajectory(self.rec, self.world, robot, self.start) if self.exact \
                else arcs(self.rec, robot, self.start, self._plan)
            self._poses[key] = poses[self.keep]
        return self._sensors.read(quiet(robot), self._poses[key])

    def predict(self, robot: RobotConfig, calibrate: bool) -> tuple[np.ndarray, np.ndarray,
                                                                    dict[str, np.ndarray]]:
        """The model's readings at the kept samples, with the per-sensor gains and offsets
        fitted (``calibrate``) or the model's own."""
        ir, light = self.replay(robot)
        k = self.keep
        if calibrate:
            ig, io, ik = _affine_fit(ir, self.rec.ir[k], MIN_SWING["ir"])
            lg, lo, lk = _affine_fit(light, self.rec.light[k], MIN_SWING["light"])
        else:
            n = ir.shape[1]
            ig = np.asarray(robot.ir_gains or [1.0] * n)
            io = np.asarray(robot.ir_offsets or [0.0] * n)
            lg = np.asarray(robot.light_gains or [1.0] * n)
            lo = np.asarray(robot.light_offsets or [0.0] * n)
            ik = lk = np.zeros(n, dtype=bool)
        linear = {"ir_gains": ig, "ir_offsets": io, "light_gains": lg, "light_offsets": lo,
                  "ir_known": ik, "light_known": lk}
        return _apply(ir, ig, io), _apply(light, lg, lo), linear

    def residuals(self, robot: RobotConfig, calibrate: bool = True) -> np.ndarray:
        ir, light, _ = self.predict(robot, calibrate)
        k = self.keep
        return np.concatenate((((ir - self.rec.ir[k]) / self.ir_scale).ravel(),
                               ((light - self.rec.light[k]) / self.light_scale).ravel()))


def rms(r: np.ndarray) -> float:
    return float(np.sqrt(np.mean(r**2))) if len(r) else 0.0


def unidentifiable(rec: Recording, world: World) -> dict[str, str]:
    """The fields these traces cannot identify, with the reason."""
    out: dict[str, str] = {}
    keep = rec.steady
    ir, light = rec.ir[keep], rec.light[keep]
    if len(ir) == 0:
        return dict.fromkeys(FIELDS, "no steady sample in the traces")
    wall = float(np.max(ir - np.median(ir, axis=0)))
    lamp = float(np.max(np.median(light, axis=0) - light))
    if not world.lights or lamp < SEEN["light"]:
        why = "the world has no lamp" if not world.lights else "no light sensor saw the lamp"
        out.update(dict.fromkeys(LIGHT_FIELDS, why))
    if wall < SEEN["ir"]:
        out.update(dict.fromkeys(IR_FIELDS, "no IR sensor saw a wall"))
    moved = bool(np.any(rec.before != 0))
    if not moved or (wall < SEEN["ir"] and lamp < SEEN["light"]):
        for name in ("mm_per_unit", "wheel_bias"):
            out[name] = "the robot did not move past anything it could sense"
    return out


def fit(
    rec: Recording,
    world: World,
    base: RobotConfig | None = None,
    fields: Sequence[str] | None = None,
    seed: int = 0,
    restarts: int = 1,
    start: tuple[float, float, float] = START,
) -> Fit:
    """Fit ``fields`` (default: every identifiable one of :data:`FIELDS`) of ``base`` (default
    RobotConfig()) and the per-sensor gains and offsets to ``rec``; ``restarts`` more starting
    points drawn from the bounds with ``seed``. Raises :class:`Unidentifiable` for a field
    asked for that the traces cannot identify, Ens3Error for a field that is not fittable."""
    base = base or RobotConfig()
    if world.moving_lamps or world.drawn_lamps or \
            any(b.movable for b in world.boxes) or any(c.movable for c in world.cylinders):
        raise Ens3Error(f"world {world.name}: calibration needs a world that stands still "
                        "(no moving or drawn lamp, no movable obstacle)")
    asked = fields is not None
    wanted = list(FIELDS) if fields is None else list(dict.fromkeys(fields))
    for name in wanted:
        if name not in FIELDS:
            raise Ens3Error(f"--fields: {name} is not a field calibrate fits "
                            f"({', '.join(FIELDS)})")
    blind = unidentifiable(rec, world)
    notes: dict[str, str] = {}
    for name in wanted:
        if name in blind:
            if asked:
                raise Unidentifiable(f"{name}: the traces cannot identify it ({blind[name]})")
            notes[name] = f"left at {getattr(base, name):g}: {blind[name]}"
    names = [n for n in wanted if n not in blind]
    problem = _Problem(rec, world, base, start)
    try:
        problem.exact = True  # before and after: the simulator's own replay
        before = rms(problem.residuals(base, calibrate=False))
        problem.exact = False
        robot, sd = _solve(problem, names, base, np.random.default_rng(seed), restarts)
        problem.exact = True
        _, _, linear = problem.predict(robot, calibrate=True)
        robot = robot.model_copy(update={
            key: [round(float(v), 4) for v in linear[key]]
            for key in ("ir_gains", "ir_offsets", "light_gains", "light_offsets")})
        after = rms(problem.residuals(robot, calibrate=False))
    finally:
        problem.close()
    for kind in ("ir", "light"):
        blind_sensors = [str(j) for j, ok in enumerate(linear[f"{kind}_known"]) if not ok]
        if blind_sensors:
            notes[f"{kind}_gains"] = (f"sensors {', '.join(blind_sensors)}: gain left at 1 "
                                      "(the traces do not swing enough to identify it)")
    return Fit(robot, {n: float(getattr(robot, n)) for n in names}, sd, notes, before, after,
               {k: [float(v) for v in linear[k]] for k in ("ir_gains", "light_gains")})


GRID = "ir_range"  # fitted on a grid: a sensor's reading jumps to F(range) at its range
ROUNDS = 3  # alternations of the smooth fields' least squares and the grid


def _ssr(problem: _Problem, robot: RobotConfig) -> float:
    return float(np.sum(problem.residuals(robot) ** 2))


def _solve(problem: _Problem, names: list[str], base: RobotConfig, rng: np.random.Generator,
           restarts: int) -> tuple[RobotConfig, dict[str, float]]:
    """Alternate least squares on the smooth fields and a grid search on ir_range, from the
    base values and from ``restarts`` seeded draws; the best end, and its uncertainties."""
    smooth = [n for n in names if n != GRID]
    lo = np.array([FIELDS[n][0] for n in smooth])
    hi = np.array([FIELDS[n][1] for n in smooth])
    first = np.clip([float(getattr(base, n)) for n in smooth], lo, hi)
    starts = [first] + [lo + (hi - lo) * rng.uniform(0.25, 0.75, len(smooth))
                        for _ in range(restarts)]
    if "mm_per_unit" in smooth:  # the scale of every distance: found on a grid first, as
        # a wrong one puts every event at the wrong sample and least squares sees no slope
        at = smooth.index("mm_per_unit")
        first[at] = _scan(problem, base.model_copy(update={GRID: base.ir_range}), "mm_per_unit")
    best: tuple[float, RobotConfig, dict[str, float]] | None = None
    for x in starts:
        robot = base.model_copy(update=dict(zip(smooth, map(float, x), strict=True)))
        sd: dict[str, float] = {}
        for _ in range(ROUNDS):
            before = _ssr(problem, robot)
            if GRID in names:
                robot, sd[GRID] = _grid(problem, robot)
            if smooth:
                robot, smooth_sd = _least_squares(problem, robot, smooth, lo, hi)
                sd.update(smooth_sd)
            if _ssr(problem, robot) > before - 1e-3 * max(before, 1.0):
                break
        total = _ssr(problem, robot)
        if best is None or total < best[0]:
            best = (total, robot, sd)
    assert best is not None
    return best[1], {n: best[2].get(n, math.inf) for n in names}


def _scan(problem: _Problem, robot: RobotConfig, name: str, points: int = 241) -> float:
    """The best value of ``name`` on an even grid over its bounds, the rest held."""
    lo, hi = FIELDS[name]
    values = np.linspace(lo, hi, points)
    ssr = [_ssr(problem, robot.model_copy(update={name: float(v)})) for v in values]
    return float(values[int(np.argmin(ssr))])


def _least_squares(problem: _Problem, robot: RobotConfig, names: list[str], lo: np.ndarray,
                   hi: np.ndarray) -> tuple[RobotConfig, dict[str, float]]:
    def model(x: np.ndarray) -> RobotConfig:
        return robot.model_copy(update=dict(zip(names, map(float, x), strict=True)))

    x0 = np.clip([float(getattr(robot, n)) for n in names], lo, hi)
    out = least_squares(lambda x: problem.residuals(model(x)), x0, bounds=(lo, hi),
                        x_scale=hi - lo, diff_step=1e-3, xtol=1e-5, ftol=1e-5,
                        max_nfev=40 * (len(names) + 1))
    return model(out.x), _uncertainty(out.jac, out.fun, names)


def _grid(problem: _Problem, robot: RobotConfig) -> tuple[RobotConfig, float]:
    """ir_range on a 2 mm grid over its bounds, then 0.2 mm about the best; its s.d. is half
    the span of the values whose sum of squares is within one residual variance of the best."""
    lo, hi = FIELDS[GRID]
    coarse = np.arange(lo, hi + 1.0, 2.0)
    values, ssr = _profile(problem, robot, coarse)
    centre = float(values[int(np.argmin(ssr))])
    fine = np.arange(max(lo, centre - 2.0), min(hi, centre + 2.0) + 1e-9, 0.2)
    fv, fs = _profile(problem, robot, fine)
    values, ssr = np.concatenate((values, fv)), np.concatenate((ssr, fs))
    best = int(np.argmin(ssr))
    dof = max(1, 8 * 2 * int(problem.keep.sum()) - 1)
    near = values[ssr <= ssr[best] * (1.0 + 1.0 / dof) + 1e-12]
    sd = max(float(np.ptp(near)) / 2.0, 0.2 / math.sqrt(12.0))
    return robot.model_copy(update={GRID: round(float(values[best]), 4)}), sd


def _profile(problem: _Problem, robot: RobotConfig,
             values: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    ssr = np.array([_ssr(problem, robot.model_copy(update={GRID: float(v)})) for v in values])
    return values, ssr


def _uncertainty(jac: np.ndarray, fun: np.ndarray, names: list[str]) -> dict[str, float]:
    """s.d. of each field from ``s²·(JᵀJ)⁻¹`` (inf where the Jacobian is singular)."""
    dof = max(1, len(fun) - len(names))
    s2 = float(np.sum(fun**2)) / dof
    try:
        cov = np.linalg.inv(jac.T @ jac) * s2
        sd = np.sqrt(np.clip(np.diag(cov), 0.0, None))
    except np.linalg.LinAlgError:
        sd = np.full(len(names), math.inf)
    return {n: float(v) for n, v in zip(names, sd, strict=True)}


def robot_toml(robot: RobotConfig, header: str = "") -> str:
    """A robot file: the fields of ``robot`` that differ from the default model, as TOML."""
    lines = [f"# {line}" for line in header.splitlines()]
    data = robot.model_dump(mode="json", exclude_defaults=True)
    data.pop("origin", None)
    for key, value in data.items():
        lines.append(f"{key} = {_toml_value(value)}")
    return "\n".join(lines) + "\n"


def _toml_value(value: object) -> str:
    if isinstance(value, bool):
        return "true" if value else "false"
    if isinstance(value, int | float):
        return repr(float(value)) if isinstance(value, float) else str(value)
    if isinstance(value, list | tuple):
        return "[" + ", ".join(_toml_value(v) for v in value) + "]"
    if isinstance(value, str):
        return '"' + value.replace("\\", "\\\\").replace('"', '\\"') + '"'
    raise TypeError(f"no TOML for {value!r}")
