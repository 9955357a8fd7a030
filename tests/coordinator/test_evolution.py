"""The S·E·V loop over the in-memory store and a fake dispatcher (no simulator, no zenoh)."""

from __future__ import annotations

import time
from typing import Any

import numpy as np
import pytest

from ens3.common.experiment import Experiment
from ens3.common.live import LiveParams
from ens3.common.network import Genome
from ens3.coordinator.algorithms.registry import parse_experiment
from ens3.coordinator.algorithms.variation import parse_record
from ens3.coordinator.evolution import Evolution, generation_stats, next_stage, score
from ens3.coordinator.store.memory import MemoryStore
from ens3.coordinator.store.records import EvaluationInfo, EvaluationResult, MemberInfo


def world(name: str) -> dict[str, Any]:
    """The smallest valid world (a generation's manifest holds typed worlds)."""
    return {"name": name, "arena": {"width": 1000, "height": 1000},
            "starts": [{"pose": [500, 500, 0]}]}


WORLDS = [[world("a")], [world("b")]]  # per stage, its worlds


def experiment(**kw) -> Experiment:
    base = {"name": "t", "seed": 7, "generations": 6,
            "selection": {"size": 12, "min_size": 6, "max_size": 20, "elites": 1},
            "variation": {"insert_synapse": 0.2, "weight_change": 0.5},
            "task": {"steps": 10},
            "stages": [{"world": "a", "until_generation": 3}, {"world": "b"}]}
    base.update(kw)
    return parse_experiment(base)


class FakeDispatcher:
    """Scores each episode by the genome's summed positive weights: more excitation, more fitness."""

    def __init__(self, store: MemoryStore, crash_after: int | None = None):
        self.store, self.crash_after, self.waits = store, crash_after, 0

    def wait(self, run_id: int, generation: int) -> None:
        self.waits += 1
        if self.crash_after is not None and self.waits > self.crash_after:
            raise KeyboardInterrupt  # the coordinator dies mid-run
        for job in self.store.lease("fake", {"sim"}, 10_000, 60.0, time.time(), run_id):
            g = job.payload["genome"]
            f = sum(max(0.0, s["weight"]) for s in g["synapses"]) + (job.payload["seed"] % 7) * 0.01
            self.store.submit_many([(job.id, "fake", EvaluationResult(f, 10, False, 0.0))])


def run_to_end(exp: Experiment, store: MemoryStore | None = None, run_id: int | None = None,
               crash_after: int | None = None) -> tuple[MemoryStore, int]:
    store = store or MemoryStore()
    if run_id is None:
        run_id = store.create_run(exp.name, {}, exp.seed, "test", LiveParams.initial(exp).to_dict())
    evo = Evolution(store, FakeDispatcher(store, crash_after), run_id, exp, WORLDS,
                    lambda: LiveParams.from_dict(store.run(run_id).params))
    evo.run()
    return store, run_id


def lineage(store: MemoryStore, run_id: int) -> list[tuple]:
    out = []
    g = 0
    while store.generation(run_id, g) is not None:
        info = store.generation(run_id, g)
        out.append((g, info.stage, tuple((m.number, m.parent_number, m.role, m.fitness,
                                          tuple(m.mutations)) for m in store.members(run_id, g))))
        g += 1
    return out


def test_lineage_is_complete_and_consistent() -> None:
    """Every child's parent is a member of the previous generation, and every member is scored."""
    store, run_id = run_to_end(experiment())
    assert store.run(run_id).status == "finished"
    prev: set[int] = set()
    for g, _, members in lineage(store, run_id):
        for number, parent, role, fitness, _ in members:
            assert fitness is not None
            if g == 0:
                assert role == "initial" and parent is None
            elif role == "child":
                assert parent in prev
            else:
                assert number in prev
        prev = {m[0] for m in members}
    assert len(lineage(store, run_id)) == 6


def test_same_seed_same_lineage_and_different_seed_differs() -> None:
    """The lineage depends only on the seed."""
    a = lineage(*run_to_end(experiment()))
    b = lineage(*run_to_end(experiment()))
    c = lineage(*run_to_end(experiment(seed=8)))
    assert a == b
    assert a != c


def test_resume_after_crash_gives_the_uninterrupted_lineage() -> None:
    """A coordinator killed mid-run and restarted on the same store ends with the same lineage."""
    whole = lineage(*run_to_end(experiment()))
    store = MemoryStore()
    exp = experiment()
    run_id = store.create_run(exp.name, {}, exp.seed, "test", LiveParams.initial(exp).to_dict())
    with pytest.raises(KeyboardInterrupt):
        run_to_end(exp, store, run_id, crash_after=3)
    run_to_end(exp, store, run_id)
    assert lineage(store, run_id) == whole


def test_selection_follows_the_fitness_the_loop_scored() -> None:
    """The wiring from E to S: in every generation the elite of the next one is the member the
    loop scored best, and the parents of the children are fitter than the generation on
    average (a selection that ranked a random permutation fails both)."""
    store, run_id = run_to_end(experiment(generations=8))
    advantage = []
    for g in range(7):
        members = store.members(run_id, g)
        fitness = {m.number: m.fitness for m in members}
        best = max(members, key=lambda m: (m.fitness, -m.number))  # ties: lower number
        nxt = store.members(run_id, g + 1)
        assert [m.number for m in nxt if m.role == "elite"] == [best.number]
        parents = [fitness[m.parent_number] for m in nxt if m.role == "child"]
        advantage.append(np.mean(parents) - np.mean(list(fitness.values())))
    assert min(advantage) > 0, advantage


def _changes(parent: dict, child: dict) -> dict[str, set]:
    """The structural difference child − parent, computed from the two genomes alone."""
    a, b = Genome.model_validate(parent), Genome.model_validate(child)
    pa = {(s.source, s.target): s.weight for s in a.synapses}
    pb = {(s.source, s.target): s.weight for s in b.synapses}
    return {"+neuron": set(b.hidden_ids) - set(a.hidden_ids),
            "-neuron": set(a.hidden_ids) - set(b.hidden_ids),
            "+synapse": set(pb) - set(pa), "-synapse": set(pa) - set(pb),
            "w": {k for k in pa.keys() & pb.keys() if pa[k] != pb[k]}}


def test_mutation_records_are_the_difference_from_the_parent() -> None:
    """The real rule (V may leave a child unchanged): a child's records name exactly the
    neurons and synapses it gained or lost against its parent, and every weight that differs;
    a child without records is an exact copy of its parent."""
    store, run_id = run_to_end(experiment(generations=5))
    seen_full = 0
    for g in range(1, 5):
        for m in store.members(run_id, g):
            if m.role != "child" or m.birth_generation != g:
                continue
            parent = store.individual(run_id, m.parent_number)
            assert parent is not None
            diff = _changes(parent.genome, m.genome)
            records = [parse_record(r) for r in m.mutations]
            named = {k: {(r.source, r.target) if r.target is not None else r.source
                         for r in records if r.kind == k} for k in diff}
            assert {k: named[k] for k in diff if k != "w"} == {k: v for k, v in diff.items()
                                                              if k != "w"}
            assert diff["w"] <= named["w"]  # a record may name a change clipped to nothing
            if not m.mutations:
                assert m.genome == parent.genome
            seen_full += bool(m.mutations)
    assert seen_full > 0


def test_stage_advances_at_its_generation() -> None:
    """Stage 0 ends at until_generation; the world of later generations is stage 1's."""
    store, run_id = run_to_end(experiment())
    stages = [store.generation(run_id, g).stage for g in range(6)]
    assert stages == [0, 0, 0, 1, 1, 1]
    assert store.generation(run_id, 4).world == "b"


def test_next_stage_by_fitness_bar() -> None:
    """A stage with until_fitness is left as soon as the best fitness passes the bar."""
    exp = experiment(stages=[{"world": "a", "until_fitness": 5.0}, {"world": "b"}])
    assert next_stage(exp, 0, 1, 4.9) == 0
    assert next_stage(exp, 0, 1, 5.0) == 1
    assert next_stage(exp, 1, 99, 1e9) == 1


def member(number: int, hidden: int = 0, synapses: int = 0) -> MemberInfo:
    g = Genome.empty(8, 2).model_dump()
    return MemberInfo(number, g, None, 0, [], hidden, synapses, None, "initial")


def test_score_is_episode_mean_minus_costs_and_quarantined_scores_worst() -> None:
    """total = mean over episodes − c_n·hidden − c_s·synapses; no episodes → the generation's worst."""
    task = experiment(task={"cost_neuron": 1.0, "cost_synapse": 0.5}).task
    members = [member(0, hidden=2, synapses=4), member(1), member(2)]
    evals = [EvaluationInfo(0, 0, 10.0, 5, False, "w", "sim"),
             EvaluationInfo(0, 1, 20.0, 5, False, "w", "sim"),
             EvaluationInfo(1, 0, 3.0, 5, True, "w", "sim")]
    f = score(members, evals, task)
    assert f == {0: 15.0 - 2.0 - 2.0, 1: 3.0, 2: 3.0}
    stats = generation_stats(members, f)
    assert stats["best"] == 11.0 and stats["best_individual"] == 0 and stats["size"] == 3


def test_score_with_worst_share_is_the_mean_of_the_worst_episodes() -> None:
    """task.worst_share = 0.5: an individual's total is the mean of its worst half of
    episodes (here 2 of 4, in any episode order), minus its costs."""
    task = experiment(task={"worst_share": 0.5, "cost_synapse": 1.0}).task
    evals = [EvaluationInfo(0, k, f, 5, False, "w", "sim")
             for k, f in enumerate([9.0, 1.0, 7.0, 3.0])]
    assert score([member(0, synapses=2)], evals, task) == {0: 2.0 - 2.0}


def test_champions_get_robot_jobs_outside_selection() -> None:
    """robot_tests.evaluate_best_every = 2 queues robot jobs for the champion of every 2nd
    generation; they carry a trace request and never block or enter selection."""
    exp = experiment(robot_tests={"evaluate_best_every": 2, "episodes": 2, "steps": 7})
    store, run_id = run_to_end(exp)
    robot = store.lease("robot-1", {"robot"}, 100, 60.0, time.time(), run_id)
    assert len(robot) == 3 * 2  # champions of generations 1, 3 and 5, two episodes each
    assert all(j.target == "robot" and j.payload["trace"] and j.payload["steps"] == 7
               for j in robot)
    best_g1 = store.generation(run_id, 1).stats["best_individual"]
    tested = [store._jobs[j.id].spec.number for j in robot]
    assert tested[:2] == [best_g1, best_g1]
    assert lineage(store, run_id) == lineage(*run_to_end(experiment()))


class SeedRecordingStore(MemoryStore):
    """The in-memory store, noting every selection job's (generation, number, episode) → seed."""

    def __init__(self) -> None:
        super().__init__()
        self.seeds: dict[tuple[int, int, int], int] = {}

    def start_generation(self, run_id, index, stage, world, new_individuals, members, jobs,
                         finish=None):
        self.seeds.update(((j.generation, j.number, j.episode), j.seed) for j in jobs
                          if j.purpose == "selection")
        return super().start_generation(run_id, index, stage, world, new_individuals, members,
                                        jobs, finish)


def test_a_survivor_meets_new_starting_conditions_every_generation() -> None:
    """The episode seed depends on the generation (docs/design.md §4; the paper: robots "in
    every generation have to start" from different initial conditions): an individual kept
    from one generation to the next is evaluated on episodes with other seeds, and within a
    generation its episodes differ from each other."""
    store = SeedRecordingStore()
    run_to_end(experiment(task={"steps": 10, "episodes": 2}), store)
    kept = [(g, n, e) for g, n, e in store.seeds if (g + 1, n, e) in store.seeds]
    assert len(kept) >= 5  # survivors exist (elites at least), so the check below is not empty
    for g, n, e in kept:
        assert store.seeds[g, n, e] != store.seeds[g + 1, n, e]
    assert all(store.seeds[g, n, 0] != store.seeds[g, n, 1] for g, n, e in kept)


class LampRecordingStore(MemoryStore):
    """The in-memory store, noting every selection job's (generation, number, episode) → the
    first lamp's position in the world the job carries."""

    def __init__(self) -> None:
        super().__init__()
        self.lamps: dict[tuple[int, int, int], tuple[float, float]] = {}

    def start_generation(self, run_id, index, stage, world, new_individuals, members, jobs,
                         finish=None):
        self.lamps.update(((j.generation, j.number, j.episode),
                           tuple(j.payload["world"]["lights"][0]["position"])) for j in jobs
                          if j.purpose == "selection")
        return super().start_generation(run_id, index, stage, world, new_individuals, members,
                                        jobs, finish)


def test_a_generation_meets_the_same_drawn_lamps_and_the_next_new_ones() -> None:
    """With a lamp drawn per episode (a region), every individual of a generation gets episode
    k's job with the lamp at the same place (they compete on the same lamps); the places differ
    between episodes and between generations; every job's world is drawn (no region left)."""
    world = {"name": "drawn", "arena": {"width": 900, "height": 900},
             "lights": [{"position": [450, 450], "region": {"x": [150, 750], "y": [150, 750]}}],
             "start_region": {"x": [80, 820], "y": [80, 820]}}
    store = LampRecordingStore()
    exp = experiment(task={"steps": 10, "episodes": 3}, stages=[{"world": "drawn"}],
                     generations=3)
    run_id = store.create_run("t", {}, exp.seed, "test", LiveParams.initial(exp).to_dict())
    Evolution(store, FakeDispatcher(store), run_id, exp, [[world]],
              lambda: LiveParams.from_dict(store.run(run_id).params)).run()
    by_episode: dict[tuple[int, int], set[tuple[float, float]]] = {}
    for (g, _n, e), lamp in store.lamps.items():
        by_episode.setdefault((g, e), set()).add(lamp)
    assert len(by_episode) == 9 and all(len(v) == 1 for v in by_episode.values())
    places = [next(iter(v)) for v in by_episode.values()]
    assert len(set(places)) == 9 and (450, 450) not in places


class WorldRecordingStore(MemoryStore):
    """The in-memory store, noting every selection job's (generation, number, episode) → the
    name of the world it carries, and each generation's world label."""

    def __init__(self) -> None:
        super().__init__()
        self.worlds: dict[tuple[int, int, int], str] = {}
        self.tasks: dict[tuple[int, int, int], dict] = {}
        self.labels: dict[int, str] = {}

    def start_generation(self, run_id, index, stage, world, new_individuals, members, jobs,
                         finish=None):
        self.worlds.update(((j.generation, j.number, j.episode), j.payload["world"]["name"])
                           for j in jobs if j.purpose == "selection")
        self.tasks.update(((j.generation, j.number, j.episode), j.payload["task"])
                          for j in jobs if j.purpose == "selection")
        self.labels[index] = world
        return super().start_generation(run_id, index, stage, world, new_individuals, members,
                                        jobs, finish)


def test_a_stage_of_several_worlds_gives_episode_k_the_world_k_mod_n() -> None:
    """A stage that names several worlds: every individual's episode k runs in world k mod n,
    in every generation of the stage; a one-world stage after it gets its world in every
    episode; a generation is labelled with its stage's world names."""
    store = WorldRecordingStore()
    exp = experiment(task={"steps": 10, "episodes": 5}, generations=4,
                     stages=[{"worlds": ["a", "b"], "until_generation": 2}, {"world": "c"}])
    run_id = store.create_run("t", {}, exp.seed, "test", LiveParams.initial(exp).to_dict())
    worlds = [[world("a"), world("b")], [world("c")]]
    Evolution(store, FakeDispatcher(store), run_id, exp, worlds,
              lambda: LiveParams.from_dict(store.run(run_id).params)).run()
    assert {g for g, _n, _e in store.worlds} == {0, 1, 2, 3}
    for (g, _n, e), name in store.worlds.items():
        assert name == ("c" if g >= 2 else "ab"[e % 2]), (g, e, name)
    assert store.labels == {0: "a + b", 1: "a + b", 2: "c", 3: "c"}


def test_a_stage_scores_by_its_own_weights_and_the_runs_task_otherwise() -> None:
    """A stage's ``task`` weights replace the run's in the jobs of that stage only: earlier
    stages' jobs carry the run's weights, steps and episodes stay the run's everywhere, and a
    weight the stage does not name stays the run's, as ``ens3 set`` left it."""
    store = WorldRecordingStore()
    exp = experiment(task={"kind": "phototaxis", "steps": 10, "episodes": 2, "k5": 6.0,
                           "k6": 3.0}, generations=4,
                     stages=[{"world": "a", "until_generation": 2},
                             {"world": "b", "task": {"k8": 4.0, "k5": 2.0}}])
    run_id = store.create_run("t", {}, exp.seed, "test", LiveParams.initial(exp).to_dict())
    Evolution(store, FakeDispatcher(store), run_id, exp, WORLDS,
              lambda: LiveParams.from_dict(store.run(run_id).params)).run()
    assert {g for g, _n, _e in store.tasks} == {0, 1, 2, 3}
    for (g, _n, _e), task in store.tasks.items():
        k5, k8 = (2.0, 4.0) if g >= 2 else (6.0, 0.0)
        assert (task["k5"], task["k8"], task["k6"]) == (k5, k8, 3.0), (g, task)
        assert (task["steps"], task["episodes"], task["kind"]) == (10, 2, "phototaxis")
