"""The workbench's databases and the reads its pages need beyond ``queries``.

* **Reading leaves no file.** A ``mode=ro`` open of a WAL database in a writable directory
  creates ``-wal`` and ``-shm`` beside it, and a reader cannot remove them. A file with no WAL
  holding data has no live writer (a writer's WAL exists from its first transaction until it
  closes), so it is opened ``immutable=1`` (``Store``'s ``watched`` open): SQLite then reads
  the file as it is, locks nothing and creates nothing. Should a writer appear later (``ens3
  run --resume``), the file or its WAL changes under us: the next access notices (one
  ``stat``) and reopens it ``mode=ro``, which reads the writer's WAL as it grows. A file whose
  WAL holds data (a run being written, or a writer killed) is opened ``mode=ro`` from the
  start: that WAL holds committed generations ``immutable`` would not see.
* **A run's stored worlds.** Every stage's world is stored with the run (``runs.experiment``,
  ``worlds``), whatever its name: a stage world called ``simple`` may be an 800 × 800 file, not
  the built-in. The pages replay those, by stage (``stage:K``), and write one out as a TOML
  file for ``ens3 evaluate --world FILE``.
"""

from __future__ import annotations

import json
import os
import re
import threading
from pathlib import Path
from typing import Any

from ens3.common.errors import Ens3Error
from ens3.common.world import World, builtin_worlds, load_world, parse_world
from ens3.coordinator.store.database import current_revision, open_readonly
from ens3.coordinator.store.sqlite import Store

_BARE_KEY = re.compile(r"[A-Za-z0-9_-]+")
_FILE_PART = re.compile(r"[^A-Za-z0-9_.-]+")


class Database:
    """One database of the workbench: its store, reopened ``mode=ro`` when a writer appears."""

    def __init__(self, path: Path):
        self.path = path
        self._lock = threading.Lock()  # requests ask from several threads; one reopens
        self.store = self._open()

    def _open(self) -> Store:
        if self.path.is_file() and self.path.stat().st_size == 0:
            raise Ens3Error(f"{self.path}: empty file: not an ens3 database")
        if self.path.is_file() and current_revision(self.path, watched=True) is None:
            raise Ens3Error(f"{self.path}: an SQLite file with no tables: not an ens3 database")
        engine = open_readonly(self.path, watched=True)  # "no such database" and the checks
        self._seen = self._stamp()
        self.immutable = "immutable=1" in (engine.url.database or "")
        return Store(engine, self.path, readonly=True)

    def _stamp(self) -> tuple[int, int, bool]:
        st = self.path.stat()
        wal = self.path.with_name(self.path.name + "-wal")
        return st.st_mtime_ns, st.st_size, wal.exists() and wal.stat().st_size > 0

    def current(self) -> Store:
        """The store to read now (reopened if a writer changed an immutable-opened file)."""
        with self._lock:
            if self.immutable and self._stamp() != self._seen:
                self.store.close()
                self.store = self._open()
            return self.store

    def close(self) -> None:
        self.store.close()


def stage_worlds(store: Store, run_id: int) -> list[dict[str, Any]]:
    """The worlds stored with the run, one per stage, as stored (world documents)."""
    record = store.run(run_id).experiment
    worlds = record.get("worlds") if isinstance(record, dict) else None
    return [w for w in worlds or [] if isinstance(w, dict)]


def world_choices(store: Store, run_id: int) -> dict[str, Any]:
    """The worlds a run's pages offer: each stage's stored world (``stage:K``), then the
    built-ins; the default is the stored world of the stage the run is at."""
    stored = stage_worlds(store, run_id)
    last = store.last_generation(run_id)
    options = [{"value": f"stage:{k}", "label": f"{w.get('name')} (stage {k}, as stored with "
                "the run)", "name": w.get("name")} for k, w in enumerate(stored)]
    options += [{"value": n, "label": f"{n} (built-in)", "name": n} for n in builtin_worlds()]
    stage = 0 if last is None else last.stage
    default = f"stage:{stage}" if stage < len(stored) else builtin_worlds()[0]
    return {"options": options, "default": default}


def resolve_world(choice: str, store: Store | None, run_id: int | None) -> World:
    """A world a page names: ``stage:K`` of the page's run, or a built-in. Never a path: a page
    must not make the server read files."""
    if choice.startswith("stage:"):
        if store is None or run_id is None:
            raise Ens3Error(f"world {choice!r}: a stored world needs the run (db, run)")
        stored = stage_worlds(store, run_id)
        k = choice.removeprefix("stage:")
        if not k.isdigit() or int(k) >= len(stored):
            raise Ens3Error(f"world {choice!r}: run {run_id} has {len(stored)} stage world(s)")
        return parse_world(stored[int(k)], f"run {run_id} stage {k} world")
    if choice in builtin_worlds():
        return load_world(choice)
    raise Ens3Error(f"unknown world {choice!r}: built-ins are {', '.join(builtin_worlds())}, "
                    "or stage:K for a world stored with the run")


def world_toml(world: World) -> str:
    """The world as a TOML file ``ens3 evaluate --world FILE`` reads back to the same world:
    one ``key = value`` line per field, values inline (TOML's inline tables and arrays; JSON
    strings and numbers are TOML ones)."""
    data = world.model_dump(mode="json", by_alias=True, exclude_none=True)
    return "".join(f"{_key(k)} = {_inline(v)}\n" for k, v in data.items())


def _key(k: str) -> str:
    return k if _BARE_KEY.fullmatch(k) else json.dumps(k)


def _inline(v: Any) -> str:
    if isinstance(v, dict):
        return "{" + ", ".join(f"{_key(k)} = {_inline(x)}" for k, x in v.items()
                               if x is not None) + "}"
    if isinstance(v, list | tuple):
        return "[" + ", ".join(_inline(x) for x in v) + "]"
    if isinstance(v, bool):
        return "true" if v else "false"
    if isinstance(v, float):
        return repr(v) if "e" in repr(v) or "." in repr(v) else f"{v}.0"
    return json.dumps(v)


def write_world(world: World, folder: Path, run_id: int, stage: int) -> Path:
    """``folder/runR-stageK-NAME.toml`` holding ``world``; an existing file with the same text
    is reused, one with other text is never overwritten."""
    name = _FILE_PART.sub("_", world.name)[:60].strip("._") or "world"
    path = folder / f"run{run_id}-stage{stage}-{name}.toml"
    text = world_toml(world)
    if path.exists():
        if path.read_text() == text:
            return path.resolve()
        raise Ens3Error(f"{path}: exists with another world; move it away to write this one")
    folder.mkdir(parents=True, exist_ok=True)
    tmp = path.with_name(path.name + f".{os.getpid()}.tmp")
    tmp.write_text(text)
    tmp.rename(path)
    return path.resolve()
