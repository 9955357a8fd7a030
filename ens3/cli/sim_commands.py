"""ens3 CLI, simulator commands: ``evaluate``, ``replay``, ``worlds``, ``world show|generate``.

Episode k of ``--seed S`` uses the seed ``common.seeding.cli_episode_seed(S, k)`` (a
``numpy.random.SeedSequence`` of (tag, S, k)), so the same flags give the same numbers, and
``ens3 replay --seed S --episode k`` re-runs exactly episode k of ``ens3 evaluate --seed S``.
"""

from __future__ import annotations

import json
from pathlib import Path
from typing import TYPE_CHECKING, Annotated

import typer

from ens3.common.errors import Ens3Error
from ens3.common.robot import RobotConfig
from ens3.common.world import World, builtin_worlds, load_world
from ens3.coordinator.netref import resolve_network, task_for

if TYPE_CHECKING:
    from ens3.worker.episode import EpisodeResult

NetArg = Annotated[str, typer.Argument(metavar="NET", help="network file, or DB:ID")]
WorldOpt = Annotated[str, typer.Option("--world", help="built-in world name or TOML file")]
TaskOpt = Annotated[str | None, typer.Option(
    "--task", help="obstacle or phototaxis (default: from the network's 8 or 16 inputs)")]
SeedOpt = Annotated[int, typer.Option("--seed", help="episode k uses cli_episode_seed(S, k)")]
StepsOpt = Annotated[int | None, typer.Option("--steps", min=1, help="control steps (default 2000)")]
RobotOpt = Annotated[Path | None, typer.Option(
    "--robot", help="robot model file (what ens3 calibrate writes; default: the default model)")]
StartOpt = Annotated[str | None, typer.Option(
    "--start", metavar="X,Y,THETA_DEG", help="start pose (default: drawn from the world)")]


def _start(text: str | None) -> tuple[float, float, float] | None:
    if text is None:
        return None
    try:
        x, y, theta = (float(v) for v in text.split(","))
    except ValueError:
        raise Ens3Error(f"--start: expected X,Y,THETA_DEG (mm, mm, degrees), got {text!r}") from None
    return x, y, theta


def evaluate(
    net: NetArg, world: WorldOpt, task: TaskOpt = None,
    episodes: Annotated[int, typer.Option("--episodes", min=1, max=100_000, help="how many episodes")] = 1,
    seed: SeedOpt = 0, steps: StepsOpt = None, start: StartOpt = None,
    as_json: Annotated[bool, typer.Option("--json", help="print one JSON object")] = False,
    robot: RobotOpt = None,
) -> None:
    """Run a network in the simulator: fitness, steps survived and bumps per episode."""
    from ens3.api import evaluate as evaluate_network  # the one evaluate, in lockstep batches

    genome, w = resolve_network(net), load_world(world)
    cfg = task_for(task, genome, steps)
    light = cfg.kind == "phototaxis"  # the behaviour metric reads the trace
    model = _robot(robot)
    done = evaluate_network(genome, w, episodes=episodes, seed=seed, task=cfg,
                            start=_start(start), trace=light, robot=model)
    results, mean = done.episodes, done.mean_fitness
    from ens3.common.seeding import cli_episode_seed

    # the world each episode ran in: its own lamps, where the world draws them per episode
    ran_in = [w.for_episode(cli_episode_seed(seed, k)) for k in range(len(results))]
    if as_json:
        rows = [r.summary() for r in results]
        if w.drawn_lamps:
            for row, drawn in zip(rows, ran_in, strict=True):
                row["lamps"] = [[round(v, 1) for v in lamp.position] for lamp in drawn.lights]
        if light:
            from ens3.worker.behaviour import phototaxis_behaviour

            for row, r, drawn in zip(rows, results, ran_in, strict=True):  # its own lamps
                row["behaviour"] = phototaxis_behaviour(r, drawn, model, cfg.steps)
        typer.echo(json.dumps({"episodes": rows, "mean_fitness": mean}))
        return
    lamps = ran_in if w.drawn_lamps else None
    _print_results(results, mean, f"{net} in {w.name} ({cfg.kind}, {cfg.steps} steps)", lamps)


def _robot(path: Path | None) -> RobotConfig:
    """The robot model of ``--robot`` (a robot TOML file), or the default."""
    from ens3.common.robot import load_robot

    return RobotConfig() if path is None else load_robot(path)


def _print_results(results: list[EpisodeResult], mean: float, title: str,
                   lamps: list[World] | None = None) -> None:
    """The per-episode table; ``lamps``: each episode's world, for a lamps column."""
    from rich.console import Console
    from rich.table import Table

    table = Table(title=title)
    cols = ["episode", "start x, y, θ°"] + (["lamps x, y"] if lamps else []) + \
        ["steps", "bumped", "fitness"]
    for col in cols:
        table.add_column(col, justify="right")
    for k, r in enumerate(results):
        where = "-" if r.start is None else "{:.0f}, {:.0f}, {:.0f}".format(*r.start)
        placed = [] if lamps is None else \
            ["; ".join("{:.0f}, {:.0f}".format(*lamp.position) for lamp in lamps[k].lights)]
        table.add_row(str(k), where, *placed, str(r.steps), "yes" if r.bumped else "no",
                      f"{r.fitness:.2f}")
    table.add_section()
    table.add_row("mean", *[""] * (len(cols) - 2), f"{mean:.2f}")
    Console().print(table)


def replay(
    net: NetArg, world: WorldOpt,
    output: Annotated[Path, typer.Option("-o", "--output", help="PNG to write")],
    task: TaskOpt = None, seed: SeedOpt = 0, steps: StepsOpt = None, start: StartOpt = None,
    episode: Annotated[int, typer.Option("--episode", min=0, help="which episode of --seed")] = 0,
    robot: RobotOpt = None,
    trace: Annotated[Path | None, typer.Option("--trace", help="also write the trace CSV")] = None,
    activity: Annotated[Path | None, typer.Option(
        "--activity", help="also draw inputs, activities, motor outputs over time (.png/.svg)")]
    = None,
) -> None:
    """Draw one episode's left and right wheel paths in the world (dots: start, crosses: end)."""
    from ens3.api import replay as replay_episode
    from ens3.worker.sim.draw import save_picture

    genome, w = resolve_network(net), load_world(world)
    result = replay_episode(genome, w, seed=seed, episode=episode,
                            task=task_for(task, genome, steps), start=_start(start),
                            robot=_robot(robot))
    assert result.trace is not None
    from ens3.common.seeding import cli_episode_seed

    save_picture(output, w.for_episode(cli_episode_seed(seed, episode)), [result.trace])
    if trace is not None:
        result.trace.to_csv(trace)
    if activity is not None:  # ens3/analysis/activity.py draws it
        from ens3.analysis.activity import save_activity

        save_activity(result.trace, genome, activity, f"{net} in {w.name}, episode {episode}")
    ending = "bumped" if result.bumped else "survived"
    typer.echo(f"{output}: {result.steps} steps, {ending}, fitness {result.fitness:.2f}")


def worlds() -> None:
    """List the built-in worlds."""
    from rich.console import Console
    from rich.table import Table

    table = Table(title="built-in worlds (ens3 world show NAME -o world.png)")
    for col in ("name", "size mm", "obstacles", "lamps", "starts"):
        table.add_column(col)
    for name in builtin_worlds():
        w = load_world(name)
        table.add_row(name, f"{w.arena.width:g} × {w.arena.height:g}", str(w.obstacle_count),
                      str(len(w.lights)), _starts(w))
    Console().print(table)


def _starts(w: World) -> str:
    if w.start_region is None:
        return f"{len(w.starts)} poses"
    r = w.start_region
    return f"region x {r.x[0]:g}..{r.x[1]:g}, y {r.y[0]:g}..{r.y[1]:g}"


def world_show(
    world: Annotated[str, typer.Argument(metavar="WORLD", help="built-in name or TOML file")],
    output: Annotated[Path, typer.Option("-o", "--output", help="PNG to write")],
) -> None:
    """Draw a world: walls, boxes, cylinders, lamps (with their 250 mm reach), start area."""
    from ens3.worker.sim.draw import save_picture

    w = load_world(world)
    save_picture(output, w)
    typer.echo(f"{output}: {w.name}")


def world_generate(
    output: Annotated[Path, typer.Option("-o", "--output", help="world-set TOML file to write")],
    seed: Annotated[int, typer.Option("--seed", min=0, max=2**63 - 1, help="generator seed")] = 1000,
    n: Annotated[int, typer.Option("-n", min=1, max=1000, help="how many worlds")] = 20,
    kinds: Annotated[str | None, typer.Option(
        "--kinds", help="comma-separated kinds to cycle through (mid, centre, wall, screen, bay, "
                        "moving, pursuit; default mid,screen,wall,moving,mid,screen,wall,mid)")] = None,
) -> None:
    """Draw fresh random rooms into one world-set file (stages and suites name one as FILE#NAME)."""
    from ens3.common.rooms import KINDS, generated_worlds, world_set_toml

    cycle = tuple(k.strip() for k in kinds.split(",")) if kinds else KINDS
    worlds = [w for _kind, w in generated_worlds(seed, n, cycle)]  # a bad kind fails before writing
    comment = (f"{n} rooms drawn by: ens3 world generate --seed {seed} -n {n} "
               f"--kinds {','.join(cycle)} -o {output.name}")
    try:
        output.write_text(world_set_toml(worlds, comment))
    except OSError as exc:
        raise Ens3Error(f"{output}: cannot write ({exc.strerror})") from None
    typer.echo(f"{output}: {n} worlds, {worlds[0].name} … {worlds[-1].name}")


def register(app: typer.Typer) -> None:
    """Add the simulator commands (and the ``world`` group) to ``app``."""
    app.command()(evaluate)
    app.command()(replay)
    app.command()(worlds)
    world_app = typer.Typer(help="Look at one world, or draw new ones.", no_args_is_help=True)
    world_app.command("show")(world_show)
    world_app.command("generate")(world_generate)
    app.add_typer(world_app, name="world")
