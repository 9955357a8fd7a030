"""The package's import graph, read statically from the files (docs/design.md §1).

Every ``import`` statement counts: at the top of a module, inside a function, under
``if TYPE_CHECKING:``. An import is an arrow from the importing module to the imported one;
a room is one of the folders of docs/design.md §1's table (``ens3.coordinator.store`` for
``ens3/coordinator/store/sqlite.py``, ``ens3.worker`` for ``ens3/worker/sim/khepera.py``).
"""

from __future__ import annotations

import ast
from pathlib import Path

import networkx as nx

ROOT = Path(__file__).resolve().parents[1] / "ens3"


def _module_name(path: Path) -> str:
    parts = list(path.relative_to(ROOT.parent).with_suffix("").parts)
    if parts[-1] == "__init__":
        parts.pop()
    return ".".join(parts)


def _modules() -> dict[str, Path]:
    return {_module_name(p): p for p in sorted(ROOT.rglob("*.py"))}


def _resolve(name: str, known: dict[str, Path]) -> str | None:
    """The ens3 module ``name`` names: itself, or the package holding a name imported from it."""
    while name:
        if name in known:
            return name
        name = name.rpartition(".")[0]
    return None


def _imports(module: str, path: Path, known: dict[str, Path]) -> set[str]:
    package = module if path.name == "__init__.py" else module.rpartition(".")[0]
    found: set[str] = set()
    for node in ast.walk(ast.parse(path.read_text(), str(path))):
        if isinstance(node, ast.Import):
            targets = [alias.name for alias in node.names]
        elif isinstance(node, ast.ImportFrom):
            base = node.module or ""
            if node.level:
                anchor = package.split(".")[: len(package.split(".")) - (node.level - 1)]
                base = ".".join([*anchor, base] if base else anchor)
            # `from pkg import mod` imports the module pkg.mod; `from mod import name` imports mod.
            targets = [f"{base}.{alias.name}" for alias in node.names]
        else:
            continue
        for target in targets:
            if target.split(".")[0] != "ens3":
                continue
            resolved = _resolve(target, known)
            if resolved is not None and resolved != module:
                found.add(resolved)
    return found


def _graph() -> nx.DiGraph:
    known = _modules()
    graph = nx.DiGraph()
    graph.add_nodes_from(known)
    for module, path in known.items():
        graph.add_edges_from((module, target) for target in _imports(module, path, known))
    return graph


# The rooms of docs/design.md §1's table, most specific first; a module's room is the first
# that holds it (worker/sim and worker/robot are part of the worker's room).
ROOMS = ("ens3.coordinator.algorithms", "ens3.coordinator.store", "ens3.coordinator.dispatch",
         "ens3.coordinator", "ens3.common", "ens3.worker", "ens3.deployment", "ens3.analysis",
         "ens3.workbench", "ens3.cli", "ens3.migrations")


def _room(module: str) -> str:
    """The room of docs/design.md §1 a module sits in; a module outside them (``ens3``,
    ``ens3.__main__``) is a room of its own."""
    return next((r for r in ROOMS if module == r or module.startswith(r + ".")), module)


def _circles(graph: nx.DiGraph) -> list[list[str]]:
    return [sorted(c) for c in nx.strongly_connected_components(graph) if len(c) > 1]


def test_the_reader_sees_the_real_tree() -> None:
    """The static reader follows the tree: the run path reaches the store, the loop and the
    dispatcher (a reader that resolved nothing would pass every other test here)."""
    graph = _graph()
    assert graph.number_of_nodes() > 100
    reached = nx.descendants(graph, "ens3.cli.service_commands")
    assert {"ens3.coordinator.runner", "ens3.coordinator.evolution",
            "ens3.coordinator.store.sqlite", "ens3.common.network"} <= reached


def test_no_circle_between_modules() -> None:
    """No module imports, directly or through others, a module that imports it back."""
    assert _circles(_graph()) == []


def test_no_circle_between_rooms() -> None:
    """Rooms form layers: no room imports, directly or through others, one that imports it back
    (the store never reaches up into the run loop, the workbench never into the CLI)."""
    graph = _graph()
    rooms = nx.DiGraph()
    for source, target in graph.edges:
        a, b = _room(source), _room(target)
        if a != b:
            rooms.add_edge(a, b, via=f"{source} -> {target}")
    circles = _circles(rooms)
    detail = [
        [rooms.edges[a, b]["via"] for a, b in rooms.subgraph(c).edges] for c in circles
    ]
    assert circles == [], detail


def test_common_imports_nothing_above_it() -> None:
    """ens3.common is the ground floor: it imports nothing of ens3 outside common."""
    graph = _graph()
    above = sorted(
        f"{source} -> {target}"
        for source, target in graph.edges
        if source.startswith("ens3.common") and not target.startswith("ens3.common")
    )
    assert above == []


def _external_imports(path: Path) -> set[str]:
    names: set[str] = set()
    for node in ast.walk(ast.parse(path.read_text(), str(path))):
        if isinstance(node, ast.Import):
            names |= {alias.name.split(".")[0] for alias in node.names}
        elif isinstance(node, ast.ImportFrom) and not node.level and node.module:
            names.add(node.module.split(".")[0])
    return names


def test_one_read_model_the_database_is_read_only_by_the_store() -> None:
    """No module outside the store (and Alembic's revisions) imports SQLAlchemy or sqlite3:
    the CLI, the workbench and ``ens3 compare`` read through the store's read model."""
    inside = ("ens3.coordinator.store", "ens3.migrations")
    offenders = sorted(
        module for module, path in _modules().items()
        if not module.startswith(inside) and _external_imports(path) & {"sqlalchemy", "sqlite3"}
    )
    assert offenders == []
