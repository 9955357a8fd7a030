"""Network and individual arguments (CLI, Python API), parsed in one place.

A network argument (``evaluate``, ``replay``, ``robot-episode``, the analysis commands) is

* ``path/to/net.json`` — an ``ens3.network/1`` file;
* ``DB:REF`` — an individual stored in a run database, read-only: ``runs/x.sqlite:42``,
  ``runs/x.sqlite:3/42``, ``runs/x.sqlite:best``, ``runs/x.sqlite:3/best``,
  ``runs/x.sqlite:champion`` (the champion the run chose, docs/experiment.md).

``REF`` alone (``42``, ``3/42``, ``best``, ``3/best``, ``champion``) names an individual where the DB is its
own argument (``lineage``, ``export``). ``best`` is the fittest of the last completed
generation; without ``RUN/`` the newest run is meant. :func:`task_for` is the one place a task
is inferred from a network's input count (8: obstacle, 16: phototaxis).
"""

from __future__ import annotations

import re
from dataclasses import dataclass
from pathlib import Path
from typing import TYPE_CHECKING

from ens3.common.errors import Ens3Error
from ens3.common.network import Genome, load_genome, parse_genome
from ens3.common.task import TaskConfig

if TYPE_CHECKING:
    from ens3.coordinator.store.records import IndividualInfo
    from ens3.coordinator.store.sqlite import Store

_REF = re.compile(r"(?:(?P<run>\d+)/)?(?P<who>\d+|best|champion)")
_BY_INPUTS = {8: "obstacle", 16: "phototaxis"}


@dataclass(frozen=True)
class IndividualRef:
    """``RUN/ID`` parsed: ``run`` None = the newest run, ``number`` None = ``best`` (or, with
    ``champion``, the champion the run chose: an experiment's ``[champion]``)."""

    run: int | None
    number: int | None
    champion: bool = False

    @classmethod
    def parse(cls, text: str) -> IndividualRef | None:
        m = _REF.fullmatch(text.strip())
        if m is None:
            return None
        who = m["who"]
        return cls(int(m["run"]) if m["run"] else None,
                   None if who in ("best", "champion") else int(who), who == "champion")


def parse_individual(text: str, where: Path) -> IndividualRef:
    """The individual ``text`` names; Ens3Error (naming ``where``) if it names none."""
    ref = IndividualRef.parse(text)
    if ref is None:
        raise Ens3Error(f"{where}: {text!r} names no individual (use ID, RUN/ID, best, "
                        f"RUN/best, champion or RUN/champion)")
    return ref


def find_individual(store: Store, text: str) -> tuple[int, IndividualInfo]:
    """(run id, individual) named by ``REF`` in an open store."""
    from ens3.coordinator.reports import find_individual as find

    ref = parse_individual(text, store.path)
    return find(store, ref.run, ref.number, ref.champion)


def split_db_ref(arg: str) -> tuple[Path, str] | None:
    """``"runs/x.sqlite:42"`` → (path, ``"42"``); None if ``arg`` does not end in ``:REF``."""
    path, sep, ref = arg.rpartition(":")
    if not sep or not path or IndividualRef.parse(ref) is None:
        return None
    return Path(path), ref


def is_database(path: Path) -> bool:
    """True if ``path`` is an SQLite file (so a network argument naming it lacks ``:REF``)."""
    from ens3.coordinator.store.database import SQLITE_MAGIC

    try:
        with path.open("rb") as f:
            return f.read(len(SQLITE_MAGIC)) == SQLITE_MAGIC
    except OSError:
        return False


def resolve_network(arg: str | Path) -> Genome:
    """The genome a command-line network argument names."""
    from ens3.coordinator.store.sqlite import Store

    text = str(arg)
    ref = split_db_ref(text)
    if ref is not None and ref[0].exists():
        with Store.open(ref[0], readonly=True) as store:
            _, found = find_individual(store, ref[1])
        return parse_genome(found.genome, text)
    path = Path(text)
    if is_database(path):
        raise Ens3Error(f"{text}: is a run database; name an individual: {text}:ID or "
                        f"{text}:best")
    return load_genome(path)


def task_for(kind: str | None, genome: Genome, steps: int | None = None) -> TaskConfig:
    """The task ``--task`` names or, without it, the one the network's input count implies;
    ``steps`` (if given) replaces the default episode length."""
    if kind is None:
        kind = _BY_INPUTS.get(genome.inputs)
        if kind is None:
            raise Ens3Error(f"network has {genome.inputs} inputs; give --task (8 or 16 fit one)")
    if kind not in ("obstacle", "phototaxis"):
        raise Ens3Error(f"--task: {kind!r} is not one of obstacle, phototaxis")
    task = TaskConfig(kind="obstacle" if kind == "obstacle" else "phototaxis")
    return task if steps is None else task.model_copy(update={"steps": steps})
