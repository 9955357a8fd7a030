"""ens3 CLI: analysis — runs, best, lineage, export, edit, lesion, plot {run, net, paths}.

Thin adapters: queries go through the store's public read API (``ens3.coordinator.store.sqlite``,
``coordinator.reports``), pictures, edits and lesions live in the ``analysis`` package. A network argument is a ``ens3.network/1`` file or an individual of a
DB (``DB:ID``, ``DB:RUN/ID``, ``DB:best``; see ``cli.netref``). Every query command has
``--json``; heavy imports happen inside the commands so ``ens3 --help`` stays fast.
"""

from __future__ import annotations

from pathlib import Path
from typing import TYPE_CHECKING, Annotated, Any

import typer

from ens3.common.errors import Ens3Error
from ens3.coordinator.netref import find_individual, resolve_network, task_for

if TYPE_CHECKING:
    from ens3.common.network import Genome
    from ens3.coordinator.store.sqlite import Store

Db = Annotated[Path, typer.Argument(help="SQLite file of a run (ens3 run --db)")]
Net = Annotated[str, typer.Argument(help="network: FILE.json, DB:ID, DB:RUN/ID or DB:best")]
Ind = Annotated[str, typer.Argument(help="individual: ID, RUN/ID, best, RUN/best or champion")]
Json = Annotated[bool, typer.Option("--json", help="print JSON instead of a table")]
RunOpt = Annotated[int | None, typer.Option("--run", "-r", help="run id (default: the newest)")]
Out = Annotated[Path, typer.Option("--output", "-o", help="picture file: .png, .svg or .pdf")]
World = Annotated[str, typer.Option("--world", "-w", help="built-in world name or TOML file")]
Task = Annotated[str | None, typer.Option(
    "--task", help="obstacle | phototaxis (default: by the network's inputs, 8 or 16)")]
Episodes = Annotated[int, typer.Option("--episodes", "-k", min=1, help="episodes")]
Seed = Annotated[int, typer.Option("--seed", "-s", min=0, help="episode seed base")]
Steps = Annotated[int | None, typer.Option("--steps", "-t", min=1, help="steps per episode")]


def _store(db: Path) -> Store:
    from ens3.coordinator.store.sqlite import Store

    return Store.open(db, readonly=True)


def _echo(text: str) -> None:
    typer.echo(text)


# ---- queries ------------------------------------------------------------------------------------


def runs(db: Db, json_: Json = False) -> None:
    """The runs in a DB: seed, status, generations completed, best fitness."""
    from ens3.analysis.tables import table, to_json
    with _store(db) as store:
        found = store.run_summaries()
    if json_:
        return _echo(to_json(found))
    rows = [(r.id, r.name, r.seed, r.status, r.completed, r.generations, r.best,
             _when(r.created_at)) for r in found]
    _echo(table(["run", "name", "seed", "status", "done", "generations", "best", "started"], rows))


def _when(t: float) -> str:
    from datetime import datetime

    return datetime.fromtimestamp(t).strftime("%Y-%m-%d %H:%M")


def best(
    db: Db, run: RunOpt = None,
    generation: Annotated[int | None, typer.Option("--generation", "-g", min=0,
                                                   help="default: the last completed")] = None,
    top: Annotated[int, typer.Option("--top", "-n", min=1)] = 5, json_: Json = False,
) -> None:
    """The fittest individuals of a generation, with their network size."""
    from ens3.analysis.tables import table, to_json
    from ens3.coordinator.reports import completed_generation, pick_run

    with _store(db) as store:
        info = pick_run(store, run)
        g = completed_generation(store, info.id, generation)
        ranked = store.ranked(info.id, g, top)
        size = len(store.members(info.id, g))
        gen = store.generation(info.id, g)
    if json_:
        return _echo(to_json({"run": info.id, "generation": g, "members": size, "best": ranked}))
    where = f" (stage {gen.stage}, world {gen.world})" if gen else ""
    _echo(f"run {info.id} generation {g}{where}: top {len(ranked)} of {size} members")
    rows = [(k + 1, r.number, r.fitness, r.hidden, r.synapses, r.parent_number,
             r.birth_generation, r.role) for k, r in enumerate(ranked)]
    _echo(table(["rank", "individual", "fitness", "hidden", "synapses", "parent", "born",
                 "role"], rows))


def lineage(
    db: Db, individual: Ind,
    descendants: Annotated[bool, typer.Option("--descendants", help="forward: all offspring")]
    = False,
    json_: Json = False,
    dot: Annotated[bool, typer.Option("--dot", help="print a Graphviz digraph")] = False,
) -> None:
    """Ancestry of an individual back to the initial network, or its descendants.

    Each step shows its mutations and its fitness in the generations it lived (best, last).
    """
    from ens3.analysis.tables import to_json
    with _store(db) as store:
        run_id, me = find_individual(store, individual)
        steps = store.lineage(run_id, me.number, forward=descendants)
    if json_:
        return _echo(to_json({"run": run_id, "individual": me.number,
                              "direction": "descendants" if descendants else "ancestry",
                              "steps": steps}))
    _echo(_dot(run_id, steps) if dot else _lineage_text(run_id, me.number, steps, descendants))


def _lineage_text(run_id: int, number: int, steps: list[Any], forward: bool) -> str:
    from ens3.analysis.tables import table

    what = (f"{number} and its {len(steps) - 1} descendants" if forward else
            f"ancestry of {number}: {len(steps)} individuals, back to individual "
            f"{steps[-1].number} of the initial population")
    rows = [(s.number, s.parent_number, s.birth_generation, _lived(s), s.best_fitness,
             s.last_fitness, s.hidden, s.synapses, ", ".join(s.mutations) or "-") for s in steps]
    return f"run {run_id}: {what}\n" + table(
        ["individual", "parent", "born", "lived", "best", "last", "hidden", "synapses",
         "mutations"], rows)


def _lived(s: Any) -> str:
    if s.first_generation is None or s.first_generation == s.last_generation:
        return "-" if s.first_generation is None else str(s.first_generation)
    return f"{s.first_generation}-{s.last_generation}"


def _dot(run_id: int, steps: list[Any]) -> str:
    """A Graphviz digraph parent → child; edges name the structural mutations."""
    lines = [f'digraph "run {run_id}" {{', "  rankdir=TB;", '  node [shape=box, fontsize=10];']
    shown = {s.number for s in steps}
    for s in steps:
        fit = "-" if s.best_fitness is None else f"{s.best_fitness:.2f}"
        lines.append(f'  n{s.number} [label="{s.number}\\ngen {s.birth_generation}, '
                     f'f={fit}\\n{s.hidden}h {s.synapses}s"];')
        if s.parent_number in shown:
            structural = [m for m in s.mutations if m[0] in "+-"]
            label = "\\n".join(structural[:4]) + ("\\n…" if len(structural) > 4 else "")
            lines.append(f'  n{s.parent_number} -> n{s.number} [label="{label}", fontsize=8];')
    lines.append("}")
    return "\n".join(lines)


def export(
    db: Db, individual: Ind,
    output: Annotated[Path, typer.Option("--output", "-o", help="network file to write")],
) -> None:
    """Write an individual's network as an ens3.network/1 file."""
    from ens3.common.network import parse_genome

    with _store(db) as store:
        run_id, me = find_individual(store, individual)
    _save(parse_genome(me.genome, f"{db}:{individual}"), output)
    _echo(f"run {run_id} individual {me.number} ({me.hidden} hidden, {me.synapses} synapses) "
          f"-> {output}")


def _save(genome: Genome, output: Path) -> None:
    from ens3.common.network import save_genome

    if not output.parent.is_dir():
        raise Ens3Error(f"{output}: directory {output.parent} does not exist")
    try:
        save_genome(genome, output)
    except OSError as exc:
        raise Ens3Error(f"{output}: cannot write: {exc.strerror}") from None


# ---- editing and lesions ------------------------------------------------------------------------


def edit(
    network: Net,
    output: Annotated[Path, typer.Option("--output", "-o", help="network file to write")],
    set_: Annotated[list[str] | None, typer.Option("--set", help="SRC->DST=W: change a weight")]
    = None,
    delete: Annotated[list[str] | None, typer.Option("--delete", help="SRC->DST: remove")] = None,
    add: Annotated[list[str] | None, typer.Option("--add", help="SRC->DST=W: new synapse")] = None,
    remove_neuron: Annotated[list[str] | None, typer.Option(
        "--remove-neuron", help="N: remove a hidden neuron and its synapses")] = None,
) -> None:
    """Change a network by hand (each flag repeatable): remove neurons, delete, set, add."""
    from ens3.analysis.edit import apply_edits, parse_edits

    edits = parse_edits(set_ or (), delete or (), add or (), remove_neuron or ())
    genome = resolve_network(network)
    result = apply_edits(genome, edits, str(output))
    _save(result, output)
    _echo(f"{network}: {len(genome.synapses)} -> {len(result.synapses)} synapses, "
          f"{len(genome.hidden_ids)} -> {len(result.hidden_ids)} hidden -> {output}")


def lesion(
    network: Net, world: World, task: Task = None, episodes: Episodes = 5, seed: Seed = 0,
    steps: Steps = None,
    synapse: Annotated[list[str] | None, typer.Option(
        "--synapse", help="SRC->DST: lesion only these synapses (repeatable)")] = None,
    jobs: Annotated[int, typer.Option("--jobs", "-j", min=1, help="processes")] = 1,
    json_: Json = False,
) -> None:
    """Fitness with each synapse removed, each self-connection scaled (0, 0.5, 1.5).

    Every variant runs on the same episode seeds as the intact network; largest effect first.
    """
    from ens3.analysis.edit import parse_edge
    from ens3.analysis.lesion import Setting, episode_seeds, study
    from ens3.analysis.tables import table, to_json

    only = [parse_edge(s, "--synapse") for s in synapse or ()]
    genome = resolve_network(network)
    setting = Setting(_world(world), _robot(), task_for(task, genome, steps),
                      episode_seeds(seed, episodes))
    intact, rows = study(genome, setting, jobs, only)
    if json_:
        return _echo(to_json({"network": network, "world": setting.world.name,
                              "task": setting.task.kind, "seed": seed, "episodes": episodes,
                              "steps": setting.task.steps, "intact": intact, "lesions": rows}))
    _echo(f"{network} in {setting.world.name}, {setting.task.kind}, {episodes} episodes of "
          f"{setting.task.steps} steps, seed {seed}: intact fitness {intact.fitness:.2f} "
          f"({intact.bumped}/{episodes} bumped)")
    _echo(table(["lesion", "weight", "new", "fitness", "change", "change %", "bumped"],
                [(r.lesion, r.weight, r.new_weight, r.fitness, r.delta,
                  _percent(r.delta, intact.fitness), f"{r.bumped}/{episodes}") for r in rows]))


def _percent(delta: float, base: float) -> str:
    return f"{100 * delta / abs(base):+.1f}%" if base else "-"


def _world(name: str) -> Any:
    from ens3.common.world import load_world

    return load_world(name)


def _robot() -> Any:
    from ens3.common.robot import RobotConfig

    return RobotConfig()


# ---- plots --------------------------------------------------------------------------------------


def plot_run(db: Db, output: Out, run: RunOpt = None) -> None:
    """A run's fitness and network size per generation (paper fig. 3).

    Best and mean fitness, synapses and hidden neurons; stage and parameter changes marked.
    """
    from ens3.analysis.figure import check_output, save_figure
    from ens3.analysis.runplot import run_figure
    from ens3.coordinator.reports import pick_run

    check_output(output)
    with _store(db) as store:
        info = pick_run(store, run)
        points, changes = store.history(info.id), store.param_changes(info.id)
    title = f"{info.name}: run {info.id}, seed {info.seed}"
    save_figure(run_figure(points, changes, title), output)
    _echo(f"run {info.id}: {len(points)} generations -> {output}")


def plot_net(
    network: Net, output: Out,
    weights: Annotated[bool, typer.Option("--weights", help="label every synapse")] = False,
    title: Annotated[str | None, typer.Option(help="default: the network argument")] = None,
) -> None:
    """The network as in the paper's figs. 5 and 6."""
    from ens3.analysis.figure import check_output, save_figure
    from ens3.analysis.netdraw import network_figure

    check_output(output)
    genome = resolve_network(network)
    heading = title if title is not None else (
        f"{network}: {len(genome.hidden_ids)} hidden, {len(genome.synapses)} synapses")
    save_figure(network_figure(genome, weights, heading), output)
    _echo(f"{network} -> {output}")


def plot_paths(
    network: Net, world: World, output: Out, episodes: Episodes = 3, seed: Seed = 0,
    task: Task = None, steps: Steps = None,
) -> None:
    """Several episodes' paths of one network in one arena (paper fig. 7)."""
    from ens3.analysis.figure import check_output, save_figure
    from ens3.analysis.paths import paths_figure, run_traces

    check_output(output)
    genome = resolve_network(network)
    w, t = _world(world), task_for(task, genome, steps)
    traces = run_traces(genome, w, _robot(), t, seed, episodes)
    save_figure(paths_figure(w, traces, f"{network} in {w.name}: {episodes} episodes, "
                                        f"seed {seed}"), output)
    _echo(f"{network}: {episodes} episodes in {w.name} -> {output}")


def register(app: typer.Typer) -> None:
    """Add the analysis commands (and the ``plot`` group) to ``app``."""
    for command in (runs, best, lineage, export, edit, lesion):
        app.command()(command)
    plot_app = typer.Typer(help="Pictures: a run's course, a network, robot paths.",
                           no_args_is_help=True)
    plot_app.command("run")(plot_run)
    plot_app.command("net")(plot_net)
    plot_app.command("paths")(plot_paths)
    app.add_typer(plot_app, name="plot")
