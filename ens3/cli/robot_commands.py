"""ens3 CLI: robot commands — the virtual Khepera, and checking a serial link.

``ens3 robot-emulator`` serves a simulated Khepera on a pseudo-terminal (or TCP) speaking the
firmware's serial protocol; ``ens3 robot-check`` talks to a robot (real or emulated) once and
prints what it answers, which is the first thing to try after wiring one up (docs/robot.md).
"""

from __future__ import annotations

import sys
from pathlib import Path
from typing import Annotated

import typer

from ens3.common.errors import Ens3Error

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
) -> None:
    """Run a virtual Khepera; print its device path (or socket:// URL), serve until Ctrl-C."""
    from ens3.worker.robot.emulator import run_emulator

    if speedup <= 0:
        raise Ens3Error(f"--speedup must be > 0, got {speedup}")
    if tcp is not None and not 0 <= tcp <= 65535:
        raise Ens3Error(f"--tcp {tcp}: not a port number")
    try:
        run_emulator(world, tcp=tcp, speedup=speedup, log_path=str(log) if log else None,
                     seed=seed, announce=lambda where: print(where, flush=True), host=host)  # fmt: skip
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
                        recover_s=recover)
    print(outcome.message, file=sys.stderr if outcome.code else sys.stdout, flush=True)
    if outcome.code:
        raise typer.Exit(outcome.code)


def register(app: typer.Typer) -> None:
    """Add the robot commands to ``app``."""
    app.command("robot-emulator")(robot_emulator)
    app.command("robot-check")(robot_check)
    app.command("robot-episode")(robot_episode)
    app.command("robot-worker")(robot_worker)
