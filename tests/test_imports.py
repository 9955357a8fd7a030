"""The package's import graph, read statically from the files (docs/design.md §1).

Every ``import`` statement counts: at the top of a module, inside a function, under
``if TYPE_CHECKING:``. An import is an arrow from the importing module to the imported one;
a room is one of the folders of docs/design.md §1's table (``ens3.coordinator.store`` for
``ens3/coordinator/store/sqlite.py``, ``ens3.worker`` for ``ens3/worker/sim/khepera.py``).
"""

from __future__ import annotations

import ast
import functools
import sys
from collections.abc import Iterable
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


@functools.cache  # read once: every test here looks at the same tree
def _graph() -> nx.DiGraph:
    known = _modules()
    graph = nx.DiGraph()
    graph.add_nodes_from(known)
    for module, path in known.items():
        graph.add_edges_from((module, target) for target in _imports(module, path, known))
    return graph


# docs/design.md §1's table as data: what each room may import. A room is a folder of the
# package (its sub-folders are in it: ``migrations/versions``), or the one module ``ens3.api``;
# ``ens3`` is the package's own two files. An ``ens3…`` entry allows that module or package
# and everything under it (``ens3.coordinator`` is the whole coordinator, sub-rooms included);
# any other entry is an outside library, by the name it is imported as. The standard library
# is free, but for ``sqlite3``: SQLite has one adapter, the store.
DATA = {"numpy", "pydantic"}
ALLOWED: dict[str, set[str]] = {
    "ens3": {"ens3.api", "ens3.cli", "ens3.common", "ens3.worker"},
    "ens3.common": DATA,
    "ens3.coordinator.algorithms": {"ens3.common", "neat", "cma", *DATA},
    "ens3.coordinator.store": {"ens3.common", "sqlalchemy", "alembic", "sqlite3", *DATA},
    "ens3.coordinator.dispatch": {"ens3.common", "ens3.coordinator.store.records",
                                  "ens3.deployment", "zenoh", *DATA},
    # Orchestration binds the worker's two entry points a coordinator process runs itself —
    # the inline evaluator and local worker processes (ens3/coordinator/local.py) — and hands
    # them to dispatch as arguments: nothing else of the coordinator imports the worker.
    "ens3.coordinator": {"ens3.common", "ens3.coordinator.algorithms", "ens3.coordinator.store",
                         "ens3.coordinator.dispatch", "ens3.deployment", "ens3.worker.job",
                         "ens3.worker.pool", "rich", *DATA},
    "ens3.worker": {"ens3.common", "ens3.deployment", "ens3.worker.sim", "ens3.worker.robot",
                    "numba", "zenoh", *DATA},
    # the simulator: the one room with pymunk; it uses its floor's jit, body and trace
    "ens3.worker.sim": {"ens3.common", "ens3.worker", "pymunk", "matplotlib", *DATA},
    # the Khepera bridge, emulator and calibration (its fit: scipy.optimize)
    "ens3.worker.robot": {"ens3.common", "ens3.worker", "ens3.deployment", "serial", "scipy",
                          *DATA},
    "ens3.deployment": {"ens3.common", "zenoh", "cryptography", *DATA},
    "ens3.analysis": {"ens3.common", "ens3.coordinator", "ens3.worker", "matplotlib", "scipy",
                      *DATA},
    # as analysis, and analysis itself; a live run is reached through coordinator.client
    "ens3.workbench": {"ens3.common", "ens3.coordinator", "ens3.worker", "ens3.analysis",
                       "starlette", *DATA},
    "ens3.api": {"ens3.common", "ens3.coordinator", "ens3.worker", *DATA},
    # the environments; sb3.py adapts them to Stable-Baselines3 and window.py shows "human"
    # frames (both imported lazily: neither library is a dependency of ens3)
    "ens3.gym": {"ens3.api", "ens3.common", "ens3.worker", "gymnasium", "stable_baselines3",
                 "matplotlib", *DATA},
    "ens3.cli": {"ens3", "typer", "rich", "uvicorn", *DATA},
    "ens3.migrations": {"ens3.coordinator.store", "alembic", "sqlalchemy"},
}
# Imports the table refuses that are left for now, each with its owner (the lead tightens):
TOLERATED = {
    # the dispatcher tells a storage fault (disk full, lock not had) from a bad message by the
    # store's own exception type; it belongs in store.records, beside the protocol
    ("ens3.coordinator.dispatch.dispatcher", "ens3.coordinator.store.database"),
}
# Rooms that are parts of one floor, for the circle test only: the worker drives its simulator
# and its robot bridge, and they use the worker's jit, body and trace.
PARTS = {"ens3.worker.sim": "ens3.worker", "ens3.worker.robot": "ens3.worker"}
FREE = frozenset(sys.stdlib_module_names) - {"sqlite3"}


def _room(module: str) -> str | None:
    """The room of ALLOWED a module sits in (the longest that holds it); None if none does."""
    if module in ("ens3", "ens3.__main__"):
        return "ens3"
    held = [r for r in ALLOWED if r != "ens3" and (module == r or module.startswith(r + "."))]
    return max(held, key=len, default=None)


def _covers(entry: str, module: str) -> bool:
    return module == entry or module.startswith(entry + ".")


def _room_violations(edges: Iterable[tuple[str, str]]) -> list[str]:
    """The arrows of ``edges`` that docs/design.md §1's table does not allow."""
    bad = []
    for source, target in edges:
        room = _room(source)
        if room is None or room == _room(target) or (source, target) in TOLERATED:
            continue
        if not any(_covers(e, target) for e in ALLOWED[room] if _covers("ens3", e)):
            bad.append(f"{source} -> {target} (room {room} may not import it)")
    return sorted(bad)


def _library_violations(imports: dict[str, set[str]]) -> list[str]:
    """The outside libraries of ``imports`` (module -> names it imports) its room may not."""
    bad = []
    for module, names in imports.items():
        room = _room(module)
        if room is None:
            continue
        for name in sorted(names - FREE - {"ens3"} - ALLOWED[room]):
            bad.append(f"{module} -> {name} (room {room} may not import it)")
    return sorted(bad)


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
    (the store never reaches up into the run loop, the workbench never into the CLI). The
    worker's simulator and robot bridge are parts of its floor here (``PARTS``)."""
    graph = _graph()
    rooms = nx.DiGraph()
    for source, target in graph.edges:
        a, b = (PARTS.get(r, r) for r in (_room(source) or source, _room(target) or target))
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


def _library_imports() -> dict[str, set[str]]:
    return {module: set(names) for module, names in _read_library_imports().items()}


@functools.cache
def _read_library_imports() -> dict[str, frozenset[str]]:
    return {module: frozenset(_external_imports(path)) for module, path in _modules().items()}


def test_every_module_is_in_a_room() -> None:
    """Every module of the package sits in a room of the table (a new module in an existing
    folder is in its room at once; a new folder needs its row), and every ens3 name the table
    allows exists (a misspelt entry would allow nothing)."""
    modules = _modules()
    assert sorted(m for m in modules if _room(m) is None) == []
    named = {e for allowed in ALLOWED.values() for e in allowed if _covers("ens3", e)}
    assert sorted(e for e in named | set(ALLOWED) if e not in modules) == []


def test_each_room_imports_only_what_the_table_allows() -> None:
    """Every arrow between rooms is one docs/design.md §1's table allows (``ALLOWED``): the
    algorithms see only common, dispatch only common, store.records and deployment, the
    simulator nothing of the coordinator; the few ``TOLERATED`` arrows are named with owners."""
    assert _room_violations(_graph().edges) == []


def test_each_room_imports_only_the_outside_libraries_the_table_allows() -> None:
    """Outside libraries stay in their rooms: zenoh never in the store or the algorithms,
    SQLAlchemy and sqlite3 only in the store and its migrations, pymunk only in the simulator."""
    assert _library_violations(_library_imports()) == []


def test_the_table_refuses_the_imports_issue_36_found_allowed() -> None:
    """The four imports that the old checks let through, each added alone to the real tree,
    are refused: the algorithms reaching SQLite, dispatch reaching analysis, the store reaching
    zenoh, the simulator reaching the store."""
    edges = list(_graph().edges)
    for extra in [("ens3.coordinator.algorithms.selection", "ens3.coordinator.store.sqlite"),
                  ("ens3.coordinator.dispatch.leases", "ens3.analysis.tables"),
                  ("ens3.worker.sim.draw", "ens3.coordinator.store.records")]:
        assert _room_violations([*edges, extra]) == [
            f"{extra[0]} -> {extra[1]} (room {_room(extra[0])} may not import it)"]
    libraries = _library_imports()
    libraries["ens3.coordinator.store.memory"] |= {"zenoh"}
    assert _library_violations(libraries) == [
        "ens3.coordinator.store.memory -> zenoh (room ens3.coordinator.store may not import it)"]
