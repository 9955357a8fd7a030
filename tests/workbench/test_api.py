"""The workbench's JSON endpoints over HTTP, against the real `ens3 ui` of the browser tests:
what they answer, and how they refuse bad input (one line, the CLI's `ens3: error: …`)."""

from __future__ import annotations

import http.client
import json
import math
from typing import Any
from urllib.parse import urlsplit

from ens3.common.network import Genome
from ens3.common.robot import RobotConfig
from ens3.common.seeding import cli_episode_seed
from ens3.common.task import TaskConfig
from ens3.common.world import load_world
from ens3.worker.evaluate import evaluate_episode
from tests.integration.helpers import wait_for
from tests.workbench.conftest import LOGIN, TOKEN, Live, digest, get_json, post_json, quiet_query
from tests.workbench.test_episodes import six_self_loops


def _stored(live: Live) -> dict[str, Any]:
    """The genome of the finished run's champion, as the individual page gets it."""
    best = quiet_query(live.finished, "SELECT number FROM members WHERE fitness IS NOT NULL "
                                "ORDER BY fitness DESC LIMIT 1")[0][0]
    status, data = get_json(live.url + f"/api/runs/1/1/individuals/{best}")
    assert status == 200
    return dict(data["genome"])


def test_the_runs_list_names_every_run_with_its_progress(live: Live) -> None:
    """Both databases, each run with status, generation, best fitness and current world."""
    status, data = get_json(live.url + "/api/runs")
    assert status == 200 and data["live"] is True
    live_run, finished = (db["runs"][0] for db in data["databases"])
    assert live_run["status"] == "running" and live_run["world"] in ("open_arena", "simple")
    assert finished["status"] == "finished" and finished["generation"] == 3
    best = quiet_query(live.finished, "SELECT MAX(fitness) FROM members")[0][0]
    assert finished["best"] == best and finished["world"] == "simple"


def test_a_thought_episode_is_the_episode_ens3_evaluate_runs(live: Live) -> None:
    """/api/episode runs the replay loop with cli_episode_seed(seed, episode): the same fitness
    as evaluate_episode in this process; the fitness so far ends at it; the trace has a row
    per step."""
    genome = _stored(live)
    status, data = post_json(live.url + "/api/episode",
                             {"genome": genome, "world": "simple", "seed": 4, "episode": 1,
                              "steps": 300})
    assert status == 200, data
    expected = evaluate_episode(Genome.model_validate(genome), load_world("simple"),
                                RobotConfig(), TaskConfig(kind="obstacle", steps=300),
                                cli_episode_seed(4, 1))
    assert data["fitness"] == expected.fitness and data["steps"] == expected.steps
    assert data["fitness_so_far"][-1] == expected.fitness
    assert len(data["trace"]["pose"]) == len(data["fitness_so_far"]) == expected.steps


def test_bad_requests_are_one_line_errors(live: Live) -> None:
    """A world given as a path, an out-of-range seed, a NaN weight, a network that is not
    one, a missing database or run: 400/404 with one `ens3: error:` line naming the problem."""
    genome = _stored(live)
    cases = [
        ({"genome": genome, "world": "/etc/passwd"}, "unknown world '/etc/passwd'"),
        ({"genome": genome, "world": "simple", "seed": 2**64}, "seed"),
        ({"genome": genome, "world": "simple", "steps": 10**9}, "steps"),
        ({"genome": {**genome, "inputs": 0}, "world": "simple"}, "inputs"),
        ({"genome": genome, "world": "simple", "extra": 1}, "extra"),
    ]
    for body, words in cases:
        status, data = post_json(live.url + "/api/episode", body)
        assert status == 400 and data["error"].startswith("ens3: error: "), data
        assert words in data["error"] and "\n" not in data["error"]
    raw = json.dumps({"genome": genome, "world": "simple"}).replace(
        str(genome["synapses"][0]["weight"]), "NaN").encode()
    status, data = post_json(live.url + "/api/episode", None, raw=raw)
    assert status == 400 and "ens3: error: " in data["error"]
    status, data = post_json(live.url + "/api/episode", None, raw=b"x" * (5 * 1024 * 1024))
    assert status == 400 and "over" in data["error"]
    for path in ("/api/runs/7/1", "/api/runs/0/99", "/api/runs/1/1/individuals/99999",
                 "/api/runs/1/1/traces/99999"):
        status, data = get_json(live.url + path)
        assert status == 404 and data["error"].startswith("ens3: error: "), path


def test_networks_are_saved_as_new_files_only(live: Live) -> None:
    """A save writes a new ens3.network/1 file in --save-dir; the same name again, a name
    leaving the folder, or an invalid network is refused and writes nothing."""
    genome = _stored(live)
    status, data = post_json(live.url + "/api/networks", {"genome": genome, "name": "kept"})
    assert status == 200
    saved = live.save_dir / "kept.json"
    assert data["path"] == str(saved.resolve()) and json.loads(saved.read_text()) == genome
    for name in ("kept", "../escape.json", "a/b.json", ".hidden"):
        status, data = post_json(live.url + "/api/networks", {"genome": genome, "name": name})
        assert status == 400 and data["error"].startswith("ens3: error: "), name
    bad = {**genome, "synapses": [{"source": 9, "target": 0, "weight": 1.0}]}
    status, data = post_json(live.url + "/api/networks", {"genome": bad, "name": "bad"})
    assert status == 400 and "targets input 0" in data["error"]
    assert sorted(p.name for p in live.save_dir.iterdir() if p.name.startswith(("kept", "bad",
                                                                                "escape"))) \
        == ["kept.json"]


def test_a_stored_robot_episode_reads_back_as_stored(live: Live) -> None:
    """The traces endpoint returns the stored ens3.trace/1 data, its world and its result."""
    status, data = get_json(live.url + f"/api/runs/1/1/traces/{live.trace_job}")
    assert status == 200
    stored = json.loads(quiet_query(live.finished, "SELECT data FROM traces WHERE job_id = ?",
                              live.trace_job)[0][0])
    fitness = quiet_query(live.finished, "SELECT fitness FROM evaluations WHERE job_id = ?",
                    live.trace_job)[0][0]
    assert data["trace"] == stored and data["fitness"] == fitness
    assert data["world"]["name"] == "simple" and data["target"] == "robot"


def test_a_lesion_table_from_the_page(live: Live) -> None:
    """Every synapse removed (self-loops scaled by 0, 0.5, 1.5), on the same seeds; a row
    per lesion with its change in fitness."""
    genome = _stored(live)
    status, data = post_json(live.url + "/api/lesion", {"genome": genome, "world": "simple",
                                                        "seed": 1, "episodes": 1, "steps": 100})
    assert status == 200, data
    loops = sum(s["source"] == s["target"] for s in genome["synapses"])
    assert len(data["rows"]) == len(genome["synapses"]) + 2 * loops
    assert all(math.isclose(r["fitness"] - data["intact"]["fitness"], r["delta"])
               for r in data["rows"])


def test_steering_needs_assignments_and_the_databases_stay_untouched(live: Live) -> None:
    """An empty steering request is refused; after everything the tests asked, the finished
    database is byte for byte what it was (the workbench only reads)."""
    status, data = post_json(live.url + "/api/runs/0/1/steer", {"assignments": []})
    assert status == 400 and data["error"] == ("ens3: error: nothing to set: give one KEY=VALUE "
                                               "per line, e.g. selection.gamma=1.5")
    status, data = post_json(live.url + "/api/runs/0/1/steer", {"assignments": ["nokey"]})
    assert status == 400 and data["error"] == "ens3: error: 'nokey': expected KEY=VALUE"
    assert digest(live.finished) == live.finished_digest
    beside = sorted(p.name for p in live.finished.parent.iterdir()
                    if p.name.startswith(live.finished.name))
    assert beside == [live.finished.name]  # no -wal, no -shm: read immutable


def test_without_the_token_or_from_a_foreign_host_nothing_is_answered(live: Live) -> None:
    """No token: 401 for /api; a wrong token, the same; a Host header naming another host (a
    DNS rebinding) is refused even with the token; a script's POST without Origin needs the
    Authorization header and JSON. Every answer forbids framing."""
    for headers in ({}, {"Authorization": "Bearer wrong-token-wrong-token"},
                    {"Cookie": "ens3-workbench-1=forged"}):
        status, data = get_json(live.url + "/api/runs", headers=headers)
        assert status == 401 and data["error"].startswith("ens3: error: not logged in"), headers
    status, data = get_json(live.url + "/api/runs",
                            headers={**LOGIN, "Host": f"rebind.example:{urlsplit(live.url).port}"})
    assert status == 400 and "is not a name this workbench listens as" in data["error"]
    status, data = post_json(live.url + "/api/networks", None, raw=b"{}",
                             headers={**LOGIN, "Content-Type": "text/plain"})
    assert status == 415 and "application/json" in data["error"]
    req = http.client.HTTPConnection(urlsplit(live.url).netloc, timeout=30)
    try:
        for path in ("/", "/api/runs"):
            req.request("GET", path, headers={"Authorization": f"Bearer {TOKEN}"})
            answer = req.getresponse()
            answer.read()
            assert answer.getheader("X-Frame-Options") == "DENY"
            assert "frame-ancestors 'none'" in (answer.getheader("Content-Security-Policy") or "")
    finally:
        req.close()


def _heavy(hidden: int = 88, synapses: int = 900) -> dict[str, Any]:
    """A network with tiny weights (the robot all but stands still: it never bumps), as large
    as one 20,000-step request may be: 20,000 × (900 + 90) synapse-steps ≤ the cap."""
    ids = list(range(8, 10 + hidden))
    pairs = [(s, t) for t in ids for s in range(8 + len(ids))][:synapses]
    return {"format": "ens3.network/1", "inputs": 8, "outputs": 2,
            "neurons": [{"id": i, "bias": 0.0} for i in ids],
            "synapses": [{"source": s, "target": t, "weight": 1e-3} for s, t in pairs]}


def test_the_cost_of_one_request_is_bounded(live: Live) -> None:
    """The 70,000-synapse network with 20,000 steps is refused at once, as is a trace too big
    to send and a lesion study past its cap; nothing is run (the work counters stay)."""
    _, before = get_json(live.url + "/api/work")
    huge = _heavy(hidden=1000, synapses=70_000)
    status, data = post_json(live.url + "/api/episode", {"genome": huge, "world": "simple",
                                                         "steps": 20_000})
    assert status == 400 and "too much work for one request" in data["error"], data
    status, data = post_json(live.url + "/api/episode", {"genome": _heavy(300, 100),
                                                         "world": "simple", "steps": 20_000})
    assert status == 400 and "trace too big" in data["error"], data
    status, data = post_json(live.url + "/api/lesion", {"genome": _heavy(20, 100),
                                                        "world": "simple", "episodes": 20})
    assert status == 400 and "too much work" in data["error"], data
    assert get_json(live.url + "/api/work")[1] == before


def test_the_six_self_loop_lesion_of_issue_35_is_refused_at_once(live: Live) -> None:
    """6 self-loops × 20 episodes × 20,000 steps (admitted once: it counted synapse-steps only,
    and computed 36 s of CPU): 400 with the one line of the bound, giving the estimate in
    seconds of CPU; no episode process ran."""
    _, before = get_json(live.url + "/api/work")
    status, data = post_json(live.url + "/api/lesion", {"genome": six_self_loops(),
                                                        "world": "simple", "episodes": 20,
                                                        "steps": 20_000})
    assert status == 400, data
    assert data["error"].startswith("ens3: error: too much work for one request: 380 "
                                    "episode(s) × 20,000 steps × (12 synapses and neurons"), data
    assert "s of CPU > the " in data["error"]
    assert get_json(live.url + "/api/work")[1] == before


def test_a_full_workbench_says_429_and_a_client_that_leaves_stops_its_work(live: Live) -> None:
    """With every episode slot taken (``--jobs 1``), another request is 429 at once; when the
    client of the running one disconnects, its child is killed: the work counters show it
    cancelled, not finished, and the slot is free again."""
    _, before = get_json(live.url + "/api/work")
    assert before["slots"] == 1 and before["running"] == 0
    body = json.dumps({"genome": _heavy(), "world": "simple", "steps": 20_000}).encode()
    client = http.client.HTTPConnection(urlsplit(live.url).netloc, timeout=60)
    client.request("POST", "/api/episode", body=body,
                   headers={"Content-Type": "application/json", **LOGIN})
    wait_for(lambda: get_json(live.url + "/api/work")[1]["running"] == 1, timeout=30)
    status, data = post_json(live.url + "/api/episode", {"genome": _heavy(), "world": "simple",
                                                         "steps": 100})
    assert status == 429 and data["error"].startswith("ens3: error: busy"), data
    client.close()  # the user closed the tab
    wait_for(lambda: get_json(live.url + "/api/work")[1]["running"] == 0, timeout=30)
    after = get_json(live.url + "/api/work")[1]
    assert after["cancelled"] == before["cancelled"] + 1
    assert after["finished"] == before["finished"]
    assert after["refused"] == before["refused"] + 1


def test_a_stored_world_is_replayed_as_stored(live: Live) -> None:
    """``stage:K`` of a run is the world stored with that run; written out as a file it reads
    back as the same world."""
    genome = _stored(live)
    stored = json.loads(quiet_query(live.finished, "SELECT experiment FROM runs WHERE id = 1")[0][0])
    status, data = post_json(live.url + "/api/episode", {"genome": genome, "world": "stage:0",
                                                         "db": 1, "run": 1, "steps": 50})
    assert status == 200, data
    assert data["world"] == load_world_json(stored["worlds"][0])
    status, data = post_json(live.url + "/api/runs/1/1/worlds", {"stage": 0})
    assert status == 200, data
    assert load_world(data["path"]) == load_world_model(stored["worlds"][0])
    status, data = post_json(live.url + "/api/episode", {"genome": genome, "world": "stage:9",
                                                         "db": 1, "run": 1})
    assert status == 400 and "stage world" in data["error"]


def load_world_model(doc: dict[str, Any]) -> Any:
    from ens3.common.world import parse_world
    return parse_world(doc)


def load_world_json(doc: dict[str, Any]) -> Any:
    return load_world_model(doc).model_dump(mode="json", by_alias=True)
