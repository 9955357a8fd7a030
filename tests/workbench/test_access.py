"""The workbench's databases and stored worlds, on real SQLite files (tests/analysis/rundb.py)."""

from __future__ import annotations

import shutil
from pathlib import Path

import pytest

from ens3.common.errors import Ens3Error
from ens3.common.world import load_world
from ens3.coordinator.runs import create_run, prepare
from ens3.coordinator.store.sqlite import Store
from ens3.workbench import queries
from ens3.workbench.access import Database, resolve_world, world_choices, world_toml, write_world


def _beside(db: Path) -> list[str]:
    return sorted(p.name for p in db.parent.iterdir() if p.name.startswith(db.name))


def test_a_finished_database_is_read_without_a_file_appearing(
        finished_db: tuple[Path, int], tmp_path: Path) -> None:
    """No WAL with data beside it: opened immutable, read, closed — and no ``-wal`` or
    ``-shm`` was ever created next to it (a ``mode=ro`` open would leave both)."""
    db = tmp_path / "done.sqlite"
    shutil.copyfile(finished_db[0], db)
    database = Database(db)
    try:
        assert database.immutable
        assert queries.runs_list(database.current())[0]["status"] == "finished"
        assert _beside(db) == ["done.sqlite"]
    finally:
        database.close()
    assert _beside(db) == ["done.sqlite"]


def test_a_writer_that_appears_is_seen(finished_db: tuple[Path, int], tmp_path: Path) -> None:
    """A file opened immutable is reopened ``mode=ro`` once a writer has changed it: a
    parameter change written after the workbench opened the file shows."""
    db = tmp_path / "resumed.sqlite"
    shutil.copyfile(finished_db[0], db)
    database = Database(db)
    try:
        before = queries.param_changes(database.current(), 1)
        with Store.open(db) as writer:
            writer.set_params(1, writer.run(1).params, [("selection.gamma", 2.0, 3.0)], 4)
            assert len(queries.param_changes(database.current(), 1)) == len(before) + 1
            assert not database.immutable
    finally:
        database.close()


@pytest.mark.parametrize(("content", "words"), [
    (b"", "empty file: not an ens3 database"),
    (b"hello", "not an SQLite database"),
])
def test_a_file_that_is_no_database_is_one_line(tmp_path: Path, content: bytes,
                                                words: str) -> None:
    """An empty file, or one that is not SQLite: one line naming it, the file untouched."""
    path = tmp_path / "x.sqlite"
    path.write_bytes(content)
    with pytest.raises(Ens3Error, match=words):
        Database(path)
    assert path.read_bytes() == content and _beside(path) == ["x.sqlite"]


def test_a_stored_world_named_like_a_built_in_is_the_stored_one(tmp_path: Path) -> None:
    """A run whose stage world file says ``name = "simple"`` but is 800 × 800 with one wall:
    ``stage:0`` is that world, not the built-in ``simple`` (1000 × 1000); it is the default
    choice; written out as TOML it reads back (``ens3 evaluate --world FILE``) as the same
    world; an existing different file is never overwritten."""
    world = tmp_path / "lab.toml"
    world.write_text('name = "simple"\n[arena]\nwidth = 800\nheight = 800\n'
                     '[[walls]]\nfrom = [400, 0]\nto = [400, 300]\n'
                     '[start_region]\nx = [100, 300]\ny = [100, 700]\n')
    experiment = tmp_path / "exp.toml"
    experiment.write_text(Path("tests/integration/tiny.toml").read_text()
                          .replace('world = "open_arena"', 'world = "lab.toml"'))
    with Store.open(tmp_path / "run.sqlite") as store:
        run_id = create_run(store, prepare(experiment), None)
        choices = world_choices(store, run_id)
        stored = resolve_world("stage:0", store, run_id)
    assert choices["default"] == "stage:0"
    assert (stored.name, stored.arena.width, len(stored.walls)) == ("simple", 800, 1)
    assert load_world("simple").arena.width == 1000
    path = write_world(stored, tmp_path / "out", run_id, 0)
    assert load_world(str(path)) == stored
    assert write_world(stored, tmp_path / "out", run_id, 0) == path  # the same text: reused
    other = load_world("open_arena").model_copy(update={"name": "simple"})
    with pytest.raises(Ens3Error, match="exists with another world"):
        write_world(other, tmp_path / "out", run_id, 0)
    assert load_world(str(path)) == stored


@pytest.mark.parametrize("name", ["challenging", "light_obstacles", "light_open", "open_arena",
                                  "simple"])
def test_every_built_in_world_survives_the_toml_round_trip(tmp_path: Path, name: str) -> None:
    """Boxes, cylinders, lights, starts, angles and movable flags all read back equal."""
    path = tmp_path / f"{name}.toml"
    path.write_text(world_toml(load_world(name)))
    assert load_world(str(path)) == load_world(name)
