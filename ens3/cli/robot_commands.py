"""ens3 CLI: robot commands — the virtual Khepera, and checking a serial link.

``ens3 robot-emulator`` serves a simulated Khepera on a pseudo-terminal (or TCP) speaking the
firmware's serial protocol; ``ens3 robot-check`` talks to a robot (real or emulated) once and
prints what it answers, which is the first thing to try after wiring one up (docs/robot.md).
"""

from __future__ import annotations

import sys
from pathlib import Path
from typing import TYPE_CHECKING, Annotated

import typer

from ens3.common.errors import Ens3Error

if TYPE_CHECKING:
    from ens3.worker.robot.calibration import Recording

PortOption = Annotated[
    str, typer.Option("--port", help="serial device or URL: /dev/ttyUSB0, socket://host:port")
]


def robot_emulator(
    world: Annotated[str, typer.Option(help="built-in world name or TOML file")] = "simple",
    tcp: Annotated[
        int | None, typer.Option(help="serve on this TCP port (0: any free) instead of a pty")
    ] = None,
    speedup: Annotated[float, typer.Option(help="simulated seconds per real second")] = 1.0,
    log: Annotated[Path | None, typer.Option(help="append every D command here")] = None,
    seed: Annotated[int, typer.Option(help="seed of the simulator's noise")] = 0,
    host: Annotated[str, typer.Option(help="address to listen on with --tcp")] = "127.0.0.1",
    robot: Annotated[Path | None, typer.Option(
        help="robot TOML: RobotConfig fields plus an [emulator] table of hidden realities "
             "(per-sensor gain/offset, wheel_scale, latency); default: the default model")] = None,
    start: Annotated[str | None, typer.Option(
        metavar="X,Y,THETA_DEG", help="start pose (default: drawn from the world)")] = None,
    lockstep: Annotated[bool, typer.Option(
        help="one control step (dt) per D command instead of the clock: a late client does not "
             "let the robot run on (transfer tests on a loaded machine)")] = False,
) -> None:
    """Run a virtual Khepera; print its device path (or socket:// URL), serve until Ctrl-C."""
    import math

    from ens3.cli.sim_commands import _start
    from ens3.worker.robot.emulator import run_emulator

    pose = _start(start)
    where = None if pose is None else (pose[0], pose[1], math.radians(pose[2]))

    if speedup <= 0:
        raise Ens3Error(f"--speedup must be > 0, got {speedup}")
    if tcp is not None and not 0 <= tcp <= 65535:
        raise Ens3Error(f"--tcp {tcp}: not a port number")
    try:
        run_emulator(world, tcp=tcp, speedup=speedup, log_path=str(log) if log else None,
                     seed=seed, announce=lambda where: print(where, flush=True), host=host,
                     robot_path=str(robot) if robot else None, start=where,
                     lockstep=lockstep)  # fmt: skip
    except OSError as exc:
        raise Ens3Error(f"robot-emulator: {exc}") from None


def robot_check(
    port: PortOption,
    baud: Annotated[int, typer.Option(help="9600, 19200 or 38400 on a Khepera I")] = 9600,
    timeout: Annotated[float, typer.Option(help="seconds to wait for a reply")] = 0.5,
) -> None:
    """Ask the robot for its version, speeds and sensor readings; stop its motors."""
    from ens3.worker.robot.protocol import KheperaLink, SerialSettings

    settings = SerialSettings.build(port=port, baudrate=baud, timeout=timeout)
    with KheperaLink.from_settings(settings) as link:
        print("version  ", ",".join(link.version()))
        link.set_speed(0, 0)
        print("speed    ", *link.read_speed())
        print("position ", *link.read_position())
        print("proximity", *link.read_proximity())
        print("light    ", *link.read_light())


def robot_episode(
    genome: Annotated[str, typer.Argument(metavar="NET", help="network file, or DB:ID")],
    port: PortOption,
    task: Annotated[str | None, typer.Option(
        help="obstacle or phototaxis (default: from the network's 8 or 16 inputs)")] = None,
    steps: Annotated[int, typer.Option(min=1, help="control steps (episode length)")] = 2000,
    baud: Annotated[int, typer.Option(help="9600, 19200 or 38400 on a Khepera I")] = 9600,
    timeout: Annotated[float, typer.Option(help="seconds to wait for a reply")] = 0.5,
    clamp: Annotated[int, typer.Option(help="cap on |wheel speed|, units of 8 mm/s")] = 10,
    dt: Annotated[float, typer.Option(help="control step, seconds")] = 0.1,
    trace: Annotated[Path | None, typer.Option(help="write the per-step trace (CSV)")] = None,
) -> None:
    """Run one network on a robot (real or emulated) and print the result as JSON.

    The motors are stopped however the episode ends; Ctrl-C stops them and exits with 130.
    """
    import json

    from ens3.common.robot import RobotConfig
    from ens3.coordinator.netref import resolve_network, task_for
    from ens3.worker.robot.episode import run_robot_episode
    from ens3.worker.robot.protocol import KheperaLink, SerialSettings

    if dt <= 0 or not 0 <= clamp <= 127:
        raise Ens3Error(f"bad option: --dt {dt} --clamp {clamp}")
    net = resolve_network(genome)
    config = task_for(task, net, steps)
    settings = SerialSettings.build(port=port, baudrate=baud, timeout=timeout)
    robot = RobotConfig(dt=dt)
    try:
        with KheperaLink.from_settings(settings) as link:
            episode = run_robot_episode(net, link, config, robot, trace=trace is not None,
                                        clamp=clamp)  # fmt: skip
    except KeyboardInterrupt:
        print("ens3: interrupted; motors stopped", file=sys.stderr)
        raise typer.Exit(130) from None
    if trace is not None and episode.result.trace is not None:
        episode.result.trace.to_csv(trace)
    print(json.dumps(episode.summary()))


def robot_worker(
    port: PortOption,
    connect: Annotated[
        list[str], typer.Option("--connect", "-c", help="zenoh endpoint, e.g. tcp/HOST:7447")
    ],
    baud: Annotated[int, typer.Option(help="9600, 19200 or 38400 on a Khepera I")] = 9600,
    between: Annotated[
        str | None,
        typer.Option(help="before each episode: prompt (the default on a terminal: the "
                          "operator places the robot), reposition (back off and turn; the "
                          "default otherwise) or none"),
    ] = None,
    zenoh_config: Annotated[
        Path | None, typer.Option("--zenoh-config", help="zenoh config file (JSON5)")
    ] = None,
    clamp: Annotated[int, typer.Option(help="cap on |wheel speed|, units of 8 mm/s")] = 10,
    timeout: Annotated[float, typer.Option(help="seconds to wait for a reply")] = 0.5,
    recover: Annotated[float, typer.Option(
        min=0, max=3600, help="after a lost link, seconds to wait for the robot to answer "
                              "again before stopping")] = 10.0,
    speedup: Annotated[float, typer.Option(
        min=0.001, max=1000, help="an emulator's --speedup: a control step lasts dt / speedup "
                                  "real seconds")] = 1.0,
    insecure: Annotated[bool, typer.Option(
        "--insecure", help="allow dialing a remote router in clear")] = False,
) -> None:
    """Serve robot jobs (transfer tests) of any run on one robot, one at a time.

    The serial link is opened once and checked; the motors are stopped however a job ends.
    Ctrl-C or SIGTERM stops the worker (exit 0; a job it was running goes back to the queue);
    a lost link fails the job at hand; if the robot answers again within --recover seconds the
    worker serves on, otherwise it ends with exit code 1.
    """
    from ens3.deployment.exposure import check_exposure
    from ens3.worker.robot.protocol import SerialSettings
    from ens3.worker.robot.robot_worker import BETWEEN, open_robot, serve

    check_exposure([], zenoh_config, insecure, connect)  # before the robot is touched

    chosen = between or ("prompt" if sys.stdin.isatty() else "reposition")
    if chosen not in BETWEEN:
        raise Ens3Error(f"--between {chosen}: must be one of {', '.join(BETWEEN)}")
    if not 0 <= clamp <= 127:
        raise Ens3Error(f"--clamp {clamp}: must lie in 0..127 speed units")
    settings = SerialSettings.build(port=port, baudrate=baud, timeout=timeout)
    link, version = open_robot(settings)
    with link:
        print(f"robot on {port}: firmware {version}; motors stopped", flush=True)
        outcome = serve(link, connect, str(zenoh_config) if zenoh_config else None,
                        chosen, clamp, out=lambda line: print(line, flush=True),
                        recover_s=recover, speedup=speedup)
    print(outcome.message, file=sys.stderr if outcome.code else sys.stdout, flush=True)
    if outcome.code:
        raise typer.Exit(outcome.code)


def calibrate(
    output: Annotated[Path, typer.Option("-o", "--output", help="robot TOML to write")],
    port: Annotated[str | None, typer.Option(
        "--port", help="serial device or URL of the robot: /dev/ttyUSB0, socket://host:port")]
    = None,
    world: Annotated[str, typer.Option(help="the bench the robot stands in: built-in world "
                                            "name or TOML file")] = "calibration",
    start: Annotated[str | None, typer.Option(
        metavar="X,Y,THETA_DEG", help="where the robot stands at the start (default: the "
                                      "protocol's, 400,300,0 in the calibration world)")] = None,
    fields: Annotated[str | None, typer.Option(
        help="comma-separated fields to fit (default: every one the traces identify)")] = None,
    seed: Annotated[int, typer.Option(help="seed of the fit's restarts")] = 0,
    restarts: Annotated[int, typer.Option(min=0, max=20, help="extra starting points")] = 1,
    speedup: Annotated[float, typer.Option(
        help="an emulator's --speedup (it runs that much faster than real time)")] = 1.0,
    emulate: Annotated[Path | None, typer.Option(
        help="instead of --port: an emulated robot file, run in simulated time")] = None,
    emulator_seed: Annotated[int, typer.Option(help="with --emulate: its noise seed")] = 0,
    trace_in: Annotated[Path | None, typer.Option(
        "--trace", help="instead of --port: fit a recording saved by --save-trace")] = None,
    save_trace: Annotated[Path | None, typer.Option(help="also write the recording (JSON)")]
    = None,
    baud: Annotated[int, typer.Option(help="9600, 19200 or 38400 on a Khepera I")] = 9600,
    timeout: Annotated[float, typer.Option(help="seconds to wait for a reply")] = 0.5,
    retries: Annotated[int, typer.Option(min=0, max=20, help="re-sends of a lost reply")] = 3,
    as_json: Annotated[bool, typer.Option("--json", help="last line: one JSON object")] = False,
) -> None:
    """Calibrate the robot model: drive the protocol, re-play it in the simulator, fit.

    Writes a robot TOML (RobotConfig fields) for ``--robot`` and ``[robot] file``; prints per
    field the fitted value ± its s.d. and the trace residual before and after. The motors are
    stopped however the protocol ends; Ctrl-C stops them and exits with 130 (docs/robot.md).
    """
    import json

    from ens3.common.world import load_world
    from ens3.worker.robot import calibfit
    from ens3.worker.robot.calibration import START, Recording

    if sum(x is not None for x in (port, emulate, trace_in)) != 1:
        raise Ens3Error("calibrate: give exactly one of --port, --emulate or --trace")
    bench = load_world(world)
    pose = _pose(start)
    try:
        if trace_in is not None:
            rec = Recording.load(trace_in)
        else:
            rec = _record(port, emulate, emulator_seed, bench, pose, speedup, baud, timeout,
                          retries, quiet=as_json)
    except KeyboardInterrupt:
        print("ens3: interrupted; motors stopped", file=sys.stderr)
        raise typer.Exit(130) from None
    if save_trace is not None:
        rec.save(save_trace)
    wanted = [f.strip() for f in fields.split(",") if f.strip()] if fields else None
    done = calibfit.fit(rec, bench, fields=wanted, seed=seed, restarts=restarts,
                        start=pose or START)
    origin = port or (f"emulated {emulate}" if emulate else f"trace {trace_in}")
    header = (f"ens3 calibrate: fitted to {origin} in world {bench.name}; residual "
              f"{done.residual_before:.3f} -> {done.residual_after:.3f} (noise units)")
    try:
        output.write_text(calibfit.robot_toml(done.robot, header))
    except OSError as exc:
        raise Ens3Error(f"-o {output}: cannot write: {exc.strerror}") from None
    _print_fit(done, output)
    if as_json:
        print(json.dumps(done.summary()))


def _pose(text: str | None) -> tuple[float, float, float] | None:
    from ens3.cli.sim_commands import _start

    return _start(text)


def _record(port: str | None, emulate: Path | None, emulator_seed: int, bench: object,
            pose: tuple[float, float, float] | None, speedup: float, baud: int, timeout: float,
            retries: int, quiet: bool) -> Recording:
    """Drive the protocol on the robot at ``port``, or on an emulated robot in simulated time."""
    import math

    from ens3.common.world import World
    from ens3.worker.robot.calibration import START, record
    from ens3.worker.robot.protocol import KheperaLink, SerialSettings

    say = None if quiet else (lambda line: print(line, file=sys.stderr, flush=True))
    if emulate is not None:
        from ens3.worker.robot.emulator import EmulatedKhepera, emulated_body
        from ens3.worker.robot.virtual import VirtualPort, VirtualTime

        assert isinstance(bench, World)
        x, y, theta = pose or START
        body, latency, drop = emulated_body(bench, str(emulate), emulator_seed,
                                            (x, y, math.radians(theta)))
        emulator = EmulatedKhepera(body, latency=latency, drop_every=drop)
        clock = VirtualTime(emulator)
        link = KheperaLink(VirtualPort(emulator), retries=retries, name=f"emulated {emulate}")
        return record(link, clock=clock.clock, sleep=clock.sleep, out=say)
    assert port is not None
    settings = SerialSettings.build(port=port, baudrate=baud, timeout=timeout, retries=retries)
    with KheperaLink.from_settings(settings) as link:
        return record(link, speedup=speedup, out=say)


def _print_fit(done: object, output: Path) -> None:
    from ens3.worker.robot.calibfit import FIELDS, Fit

    assert isinstance(done, Fit)
    for name, value in done.fitted.items():
        lo, hi = FIELDS[name]
        print(f"{name:12} {value:10.4g} ± {done.sd[name]:.2g}   (bounds {lo:g}..{hi:g})")
    for kind in ("ir_gains", "light_gains"):
        print(f"{kind:12} " + " ".join(f"{g:.3f}" for g in done.gains[kind]))
    for name, note in done.notes.items():
        print(f"note: {name}: {note}")
    print(f"residual     {done.residual_before:.3f} before, {done.residual_after:.3f} after "
          f"(RMS, in units of the sensor noise); wrote {output}")


def register(app: typer.Typer) -> None:
    """Add the robot commands to ``app``."""
    app.command("robot-emulator")(robot_emulator)
    app.command("robot-check")(robot_check)
    app.command("robot-episode")(robot_episode)
    app.command("robot-worker")(robot_worker)
    app.command("calibrate")(calibrate)
