"""The store's read API, ens3/coordinator/reports.py and the DB:REF parsing of ens3/coordinator/netref.py, on a DB
produced by a real small run."""

from __future__ import annotations

from collections.abc import Iterator
from itertools import pairwise
from pathlib import Path

import pytest

from ens3.common.errors import Ens3Error
from ens3.common.network import Genome
from ens3.coordinator import netref, reports
from ens3.coordinator.algorithms.variation import parse_record
from ens3.coordinator.store.sqlite import Store
from tests.analysis.rundb import build_run_db


@pytest.fixture(scope="module")
def db(tmp_path_factory: pytest.TempPathFactory) -> Path:
    return build_run_db(tmp_path_factory.mktemp("lineage") / "tiny.sqlite")


@pytest.fixture
def store(db: Path) -> Iterator[Store]:
    with Store.open(db, readonly=True) as s:
        yield s


def _best_number(store: Store) -> int:
    g = reports.completed_generation(store, 1, None)
    return max(store.members(1, g), key=lambda m: (m.fitness, -m.number)).number


def test_run_summary_counts_generations_and_best(store: Store) -> None:
    """`ens3 runs`: one run, its seed and status, 4 of 4 generations, best = max member fitness."""
    [r] = store.run_summaries()
    assert (r.id, r.name, r.seed, r.status, r.generations, r.completed) == \
        (1, "tiny", 5, "finished", 4, 4)
    fitness = [m.fitness for g in range(4) for m in store.members(1, g)]
    assert r.best == pytest.approx(max(f for f in fitness if f is not None))


def test_best_of_generation_is_sorted_and_matches_members(store: Store) -> None:
    """The top N of a generation are its N fittest members, best first, sizes from the row."""
    members = store.members(1, 3)
    ranked = store.ranked(1, 3, top=3)
    expected = sorted(members, key=lambda m: (-(m.fitness or 0), m.number))[:3]
    assert [r.number for r in ranked] == [m.number for m in expected]
    assert [r.fitness for r in ranked] == sorted((r.fitness for r in ranked), reverse=True)
    by_number = {m.number: m for m in members}
    for r in ranked:
        assert (r.hidden, r.synapses, r.role) == \
            (by_number[r.number].hidden, by_number[r.number].synapses, by_number[r.number].role)


def test_completed_generation_defaults_to_last_and_refuses_unknown(store: Store) -> None:
    """No generation given: the last completed one; a generation that does not exist: error."""
    assert reports.completed_generation(store, 1, None) == 3
    assert reports.completed_generation(store, 1, 1) == 1
    with pytest.raises(Ens3Error, match="generation 9 does not exist"):
        reports.completed_generation(store, 1, 9)


def test_ancestry_is_a_chain_back_to_an_initial_empty_network(store: Store) -> None:
    """Each step's parent is the next step; the last was born in generation 0 with no parent
    and no mutations, as an empty network (inputs and outputs only)."""
    steps = store.lineage(1, _best_number(store))
    for child, parent in pairwise(steps):
        assert child.parent_number == parent.number
        assert child.birth_generation > parent.birth_generation
    root = steps[-1]
    assert (root.parent_number, root.birth_generation, root.mutations) == (None, 0, [])
    genome = Genome.model_validate(store.individual(1, root.number).genome)  # type: ignore[union-attr]
    assert genome.synapses == [] and genome.hidden_ids == []


def test_ancestry_steps_carry_parsable_mutations_and_their_fitness(store: Store) -> None:
    """Every mutation record parses; best/last fitness are those of the members rows."""
    steps = store.lineage(1, _best_number(store))
    assert len(steps) >= 2
    lived = {g: {m.number: m.fitness for m in store.members(1, g)} for g in range(4)}
    for s in steps:
        for record in s.mutations:
            parse_record(record)
        values = [float(lived[g][s.number] or 0) for g in range(4) if s.number in lived[g]]
        assert s.generations == len(values)
        assert s.best_fitness == max(values)
        assert s.last_fitness == values[-1]
        assert s.first_generation is not None and s.first_generation >= s.birth_generation
    assert any(s.mutations for s in steps[:-1])


def test_descendants_are_exactly_those_whose_ancestry_passes_through(store: Store) -> None:
    """Forward from an individual: itself first, then every individual whose line contains it."""
    root = store.lineage(1, _best_number(store))[-1].number
    forward = store.lineage(1, root, forward=True)
    assert forward[0].number == root
    everyone = {n for g in range(4) for n in (m.number for m in store.members(1, g))}
    expected = {n for n in everyone
                if root in {s.number for s in store.lineage(1, n)} and n != root}
    assert {s.number for s in forward[1:]} == expected
    assert [s.number for s in forward[1:]] == sorted(expected)


def test_unknown_individual_is_one_line_error(store: Store) -> None:
    """An individual number the run does not have is named in the error."""
    with pytest.raises(Ens3Error, match="run 1 has no individual 9999"):
        store.lineage(1, 9999)
    with pytest.raises(Ens3Error, match="no run 4"):
        netref.find_individual(store, "4/1")


def test_individual_references(store: Store) -> None:
    """ID and RUN/ID name a number of the newest/given run; best = fittest of the last
    completed generation; anything else is refused with the accepted forms."""
    best = _best_number(store)
    assert netref.find_individual(store, "best") == (1, store.individual(1, best))
    assert netref.find_individual(store, "1/best")[1].number == best
    assert netref.find_individual(store, "3")[1].number == 3
    assert netref.find_individual(store, "1/2")[1].number == 2
    with pytest.raises(Ens3Error, match="use ID, RUN/ID, best, RUN/best, champion or RUN/champion"):
        netref.find_individual(store, "first")


def test_history_has_every_generation_with_its_stage(store: Store) -> None:
    """Completed generations in order, with stage 0 then 1 (tiny.toml switches at 2)."""
    points = store.history(1)
    assert [p.generation for p in points] == [0, 1, 2, 3]
    assert [p.stage for p in points] == [0, 0, 1, 1]
    assert [p.world for p in points] == ["open_arena", "open_arena", "simple", "simple"]
    assert all({"best", "mean", "best_synapses", "mean_hidden"} <= set(p.stats) for p in points)


def test_db_ref_parsing() -> None:
    """`DB:REF` splits at the last colon when REF reads as an individual; otherwise None."""
    assert netref.split_db_ref("runs/a.sqlite:42") == (Path("runs/a.sqlite"), "42")
    assert netref.split_db_ref("a.sqlite:2/best") == (Path("a.sqlite"), "2/best")
    assert netref.split_db_ref("C:/nets/net.json") is None
    assert netref.split_db_ref("net.json") is None
    assert netref.split_db_ref(":42") is None


def test_network_from_db_and_errors(db: Path, tmp_path: Path) -> None:
    """A DB individual loads as a validated genome; a file that is not a DB is refused."""
    genome = netref.resolve_network(f"{db}:best")
    assert genome.inputs == 8 and genome.outputs == 2
    other = tmp_path / "net.json"
    other.write_text("{}")
    with pytest.raises(Ens3Error, match="not an SQLite database"):
        netref.resolve_network(f"{other}:1")
    assert netref.is_database(db) and not netref.is_database(other)
