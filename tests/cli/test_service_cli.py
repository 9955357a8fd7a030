"""The service commands meet bad input with one clear line and exit code 2, never a traceback."""

from __future__ import annotations

from pathlib import Path

import pytest

from tests.integration.helpers import TINY, ens3, free_port, query


def fails(*args: str) -> str:
    out = ens3(*args, check=False, timeout=60)
    assert out.returncode == 2, out.stderr
    assert "Traceback" not in out.stderr
    lines = [line for line in out.stderr.splitlines() if line.strip()]
    assert len(lines) == 1, out.stderr
    return lines[0]


def test_missing_and_invalid_experiment_files(tmp_path: Path) -> None:
    """A missing file, bad TOML, a bad field and a bad stage (an unknown world among several, both
    world and worlds, an empty list) each name the file and the problem."""
    assert "cannot read" in fails("run", str(tmp_path / "nope.toml"), "--inline")
    bad = tmp_path / "bad.toml"
    bad.write_text("name = 'x'\n[[stages]]\nworld = 'simple'\n[selection]\ngamma = -1\n")
    assert "bad.toml: selection.gamma: Input should be greater than 0" in fails("run", str(bad))
    bad.write_text("name = 'x'\nstages = [")
    assert "bad.toml: not valid TOML" in fails("run", str(bad))
    bad.write_text("name = 'x'\n[[stages]]\nworld = 'atlantis'\n")
    assert "unknown world 'atlantis'" in fails("run", str(bad), "--inline")
    bad.write_text("name = 'x'\n[[stages]]\nworlds = ['simple', 'atlantis']\n")
    assert "unknown world 'atlantis'" in fails("run", str(bad), "--inline")
    bad.write_text("name = 'x'\n[[stages]]\nworld = 'simple'\nworlds = ['simple']\n")
    assert "stages.0: a stage names world or worlds (a list), exactly one" in fails("run", str(bad))
    bad.write_text("name = 'x'\n[[stages]]\nworlds = []\n")
    assert "stages.0.worlds: List should have at least 1 item" in fails("run", str(bad))


def test_a_file_that_is_not_a_database_is_refused_and_left_alone(tmp_path: Path) -> None:
    """`db upgrade` and `coordinator --resume` refuse a non-SQLite file without touching it."""
    notes = tmp_path / "notes.sqlite"
    notes.write_bytes(b"my precious notes\n")
    assert "notes.sqlite" in fails("db", "upgrade", str(notes))
    assert "notes.sqlite" in fails("coordinator", "--resume", str(notes))
    assert notes.read_bytes() == b"my precious notes\n"


def test_resume_of_a_finished_run_says_so(tmp_path: Path) -> None:
    """Resuming a DB whose runs are all finished is an error, and the DB is unchanged."""
    db = tmp_path / "done.sqlite"
    ens3("run", str(TINY), "--inline", "--db", str(db), "--generations", "1")
    before = query(db, "SELECT count(*) FROM individuals")
    assert "no unfinished run" in fails("coordinator", "--resume", str(db))
    assert query(db, "SELECT count(*) FROM individuals") == before


def test_bad_flags_and_endpoints() -> None:
    """Bad endpoints, assignments and unanswered queries are one-line errors."""
    assert "bad zenoh endpoint" in fails("worker", "--connect", "nonsense")
    nobody = f"tcp/127.0.0.1:{free_port()}"
    assert "no coordinator answered" in fails("status", "--connect", nobody)
    assert "expected KEY=VALUE" in fails("set", "--connect", nobody, "gamma")
    assert "not both" in fails("coordinator", str(TINY), "--resume", "x.sqlite")


@pytest.mark.parametrize("flag", [["--workers", "0"], ["--generations", "0"], ["--seed", "-1"]])
def test_out_of_range_options_exit_2(flag: list[str]) -> None:
    """typer's own range checks also exit with code 2."""
    out = ens3("run", str(TINY), *flag, check=False)
    assert out.returncode == 2 and "Traceback" not in out.stderr


@pytest.mark.slow
@pytest.mark.parametrize("mode", [["--inline"], ["--workers", "1"]])
def test_sigterm_saves_the_run_as_interrupted(tmp_path: Path, mode: list[str]) -> None:
    """SIGTERM mid-run: exit 130, one line saying how to resume, the run marked 'interrupted',
    the file intact (an interrupt never lands inside a store transaction); `run --resume`
    shows the run 'running' while it goes on (inline too: one run path) and ends with the
    lineage of an uninterrupted run."""
    import signal

    from tests.integration.helpers import (
        PACED,
        canonical_lineage,
        generations_done,
        start,
        wait_for,
    )

    db = tmp_path / "i.sqlite"
    log = tmp_path / "run.log"
    proc = start("run", str(PACED), "--generations", "16", "--db", str(db), *mode, log=log)
    try:
        wait_for(lambda: generations_done(db) >= 3)
        proc.send_signal(signal.SIGTERM)
        code = proc.wait(60)
        assert code == 130, f"exit {code}: {log.read_text()[-3000:]}"  # the why, if it flakes
    finally:
        if proc.poll() is None:
            proc.kill()
            proc.wait()
    lines = [ln for ln in log.read_text().splitlines() if not ln.startswith(("gen ", "coord"))]
    assert len(lines) == 1 and "ens3 run --resume" in lines[0], lines
    assert query(db, "SELECT status FROM runs") == [("interrupted",)]
    assert query(db, "PRAGMA integrity_check") == [("ok",)]
    done = generations_done(db)
    resumed = start("run", "--resume", str(db), *mode, log=tmp_path / "resume.log")
    try:
        wait_for(lambda: generations_done(db) > done)
        assert query(db, "SELECT status FROM runs") == [("running",)]
        assert resumed.wait(120) == 0
    finally:
        if resumed.poll() is None:
            resumed.kill()
            resumed.wait()
    assert query(db, "SELECT status FROM runs") == [("finished",)]
    whole = tmp_path / "whole.sqlite"
    ens3("run", str(PACED), "--generations", "16", "--db", str(whole), "--inline")
    assert canonical_lineage(db) == canonical_lineage(whole)


def test_status_shows_the_task_a_stage_scores_by(capsys: pytest.CaptureFixture[str]) -> None:
    """``ens3 status`` prints the task the current stage's episodes are scored by: the run's
    weights, with those the stage sets in their place and marked as the stage's."""
    from ens3.cli.service_commands import _print_status

    status = {"run": "r", "name": "n", "status": "running", "db": "x.sqlite", "generation": 3,
              "stage": 1, "world": "w", "workers": {}, "jobs": {}, "best": None,
              "counters": {}, "stage_task": {"k8": 5.0},
              "params": {"generations": 9, "variation": {}, "selection": {},
                         "task": {"kind": "phototaxis", "k5": 6.0, "k8": 0.0}}}
    _print_status(status)
    assert "  task: kind=phototaxis, k5=6.0, k8=5.0 (stage)\n" in capsys.readouterr().out
