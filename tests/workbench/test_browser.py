"""The workbench in a real browser (Debian's headless chromium, driven by Playwright), against
a real `ens3 ui` serving a run that a real coordinator and worker are writing."""

from __future__ import annotations

import io
import json
import re
from pathlib import Path
from typing import Any

import numpy as np
from matplotlib.image import imread

from tests.integration.helpers import ens3, query
from tests.workbench.conftest import Live, quiet_query, screenshot

READY = "body[data-ready]"


def _best(db: Path) -> int:
    """The fittest member of the newest completed generation (it has synapses by then)."""
    rows = query(db, "SELECT m.number FROM members m JOIN individuals i USING (run_id, number) "
                     "WHERE m.fitness IS NOT NULL AND i.synapses >= 3 "
                     "ORDER BY m.generation DESC, m.fitness DESC LIMIT 1")
    return int(rows[0][0])


def _open(page: Any, url: str) -> None:
    page.goto(url)
    page.wait_for_selector(READY, timeout=30_000)


def _not_blank(png: bytes, what: str) -> None:
    """At least 3 % of the pixels differ from the commonest colour, in at least 8 colours."""
    pixels = np.asarray(imread(io.BytesIO(png)))[..., :3]
    flat = (pixels.reshape(-1, 3) * 255).round().astype(int)
    colours, counts = np.unique(flat, axis=0, return_counts=True)
    ink = 1 - counts.max() / counts.sum()
    assert ink > 0.03, f"{what}: {ink:.1%} of the pixels differ from the background"
    assert len(colours) >= 8, f"{what}: only {len(colours)} colours"


def test_every_page_loads_without_a_console_error(live: Live, page: Any) -> None:
    """The runs list, the live run page, an individual page (with an episode run) and a stored
    robot episode all finish loading, and the browser logs no error on any of them."""
    number = _best(live.db)
    _open(page, live.url + "/")
    assert page.locator("table.runs a").count() == 2
    _open(page, live.url + "/runs/0/1")
    _open(page, live.url + f"/runs/0/1/individuals/{number}")
    page.click("#think")
    page.wait_for_selector("#episode-fitness", timeout=30_000)
    _open(page, live.url + f"/runs/1/1/traces/{live.trace_job}")
    assert page.locator("#arena").count() == 1
    assert page.errors == []


def test_the_live_curve_gains_points_while_the_run_writes(live: Live, page: Any) -> None:
    """Points arrive over server-sent events: the fitness curve has more points after a while
    than when the page loaded, without reloading it; the population follows."""
    _open(page, live.url + "/runs/0/1")
    first = int(page.get_attribute("#fitness-svg", "data-points") or 0)
    assert first >= 1
    page.wait_for_function(  # a function, not a string: the pages' CSP forbids eval
        f"() => Number(document.querySelector('#fitness-svg').dataset.points) > {first + 1}",
        timeout=60_000)
    done = query(live.db, "SELECT COUNT(*) FROM generations WHERE completed_at IS NOT NULL")[0][0]
    shown = int(page.get_attribute("#fitness-svg", "data-points") or 0)
    assert first + 1 < shown <= done
    assert page.locator("#population-table tbody tr").count() >= 4
    assert page.errors == []


def test_steering_from_the_form_lands_in_param_changes(live: Live, page: Any) -> None:
    """A change sent from the form is applied by the coordinator and recorded in
    param_changes; a bad one shows exactly the one line `ens3 set` prints, and changes nothing.
    The live status shows the worker and the jobs."""
    _open(page, live.url + "/runs/0/1")
    page.wait_for_selector("#live-workers", timeout=30_000)
    assert re.match(r"[1-9]", page.inner_text("#live-workers"))
    assert "pending" in page.inner_text("#live-jobs")

    page.fill("#assignments", "selection.gamma=1.7\nvariation.weight_step=[-0.3, 0.3]")
    page.click("#steer-send")
    page.wait_for_selector("#steer-result.ok", timeout=30_000)
    rows = query(live.db, "SELECT key, json(new) FROM param_changes ORDER BY id")
    assert ("selection.gamma", "1.7") in rows
    assert ("variation.weight_step", "[-0.3,0.3]") in rows
    page.wait_for_function("() => document.querySelector('#changes-table').innerText"
                           ".includes('selection.gamma')", timeout=30_000)

    assert page.errors == []

    bad = "selection.elites=99"
    page.fill("#assignments", bad)
    page.click("#steer-send")
    page.wait_for_selector("#steer-result.error", timeout=30_000)
    cli = ens3("set", "--connect", live.endpoint, bad, check=False)
    assert cli.returncode == 2
    assert page.inner_text("#steer-result") == cli.stderr.strip()
    assert len(query(live.db, "SELECT * FROM param_changes")) == len(rows)
    # the rejected change is an HTTP 400, which the browser logs; nothing else went wrong
    assert [e for e in page.errors if "status of 400" not in e] == []


_POINT_ON = """edge => {
  const g = document.querySelector(`g.synapse[data-edge="${edge}"]`), p = g.querySelector("path");
  for (const f of [0.5, 0.4, 0.6, 0.3, 0.7, 0.2, 0.8]) {
    const at = p.getPointAtLength(p.getTotalLength() * f);
    const q = new DOMPoint(at.x, at.y).matrixTransform(p.getScreenCTM());
    if (document.elementFromPoint(q.x, q.y)?.closest("g.synapse") === g) return [q.x, q.y];
  }
  return null;
}"""


def _select_synapse(page: Any, edge: str) -> None:
    """Click on the drawn synapse (a point of its line that nothing covers), as a user does."""
    point = page.evaluate(_POINT_ON, edge)
    assert point is not None, f"synapse {edge} is covered everywhere"
    page.mouse.click(*point)
    page.wait_for_selector("#weight")
    assert page.inner_text("#selection b") == f"synapse {edge}"


def _edges(page: Any) -> list[str]:
    return page.eval_on_selector_all("g.synapse", "gs => gs.map(g => g.dataset.edge)")


def _save(page: Any, name: str) -> Path:
    page.fill("#save-name", name)
    page.click("#save")
    page.wait_for_selector("#saved-path", timeout=30_000)
    return Path(page.inner_text("#saved-path").removeprefix("saved: "))


def test_an_edited_weight_saves_and_evaluates_to_the_fitness_shown(live: Live, page: Any) -> None:
    """Change a weight in the editor (by 10 %), run the robot in `simple` with seed 3, save: `ens3
    evaluate` of the saved file with the same world and seed prints the fitness the page
    showed, and the file holds the new weight. Screenshots of the arena and the network are
    not blank."""
    number = _best(live.db)
    _open(page, live.url + f"/runs/0/1/individuals/{number}")
    edge = next(e for e in _edges(page) if e.split("->")[0] != e.split("->")[1]
                and page.evaluate(_POINT_ON, e) is not None)
    _select_synapse(page, edge)
    weight = round(0.9 * float(page.get_attribute(f'g.synapse[data-edge="{edge}"]',
                                                  "data-weight") or "nan"), 4)
    page.fill("#weight", str(weight))
    page.click("#set-weight")
    assert page.get_attribute(f'g.synapse[data-edge="{edge}"]', "data-weight") == str(weight)
    page.select_option("#think-world", "simple")
    page.fill("#think-seed", "3")
    page.click("#think")
    page.wait_for_selector("#episode-fitness", timeout=30_000)
    shown = float(page.get_attribute("#episode-fitness", "data-fitness") or "nan")
    saved = _save(page, f"edited-{number}.json")

    doc = json.loads(saved.read_text())
    src, dst = (int(v) for v in edge.split("->"))
    assert [s["weight"] for s in doc["synapses"] if (s["source"], s["target"]) == (src, dst)] \
        == [weight]
    assert shown > 0  # the champion drives: the fitness compared is not a trivial zero
    out = ens3("evaluate", str(saved), "--world", "simple", "--seed", "3", "--json")
    assert json.loads(out.stdout)["mean_fitness"] == shown

    # the animation replays the episode from its start to its end, slider and all
    page.select_option("#speed", "1000")
    page.click("#play")
    page.wait_for_selector("#episode[data-played]", timeout=30_000)
    assert page.input_value("#scrub") == page.get_attribute("#scrub", "max")
    _not_blank(screenshot(page.locator("#arena")), "arena")
    _not_blank(screenshot(page.locator("#net-svg")), "network")
    assert page.errors == []


def test_a_deleted_synapse_is_missing_from_the_saved_file(live: Live, page: Any) -> None:
    """Delete one synapse in the editor and save: the file lacks exactly that synapse; the
    download holds the same network."""
    number = _best(live.db)
    _open(page, live.url + f"/runs/0/1/individuals/{number}")
    edges = _edges(page)
    gone = next(e for e in edges if page.evaluate(_POINT_ON, e) is not None)
    _select_synapse(page, gone)
    page.click("#delete-synapse")
    assert page.locator(f'g.synapse[data-edge="{gone}"]').count() == 0
    saved = _save(page, f"deleted-{number}")
    kept = [f"{s['source']}->{s['target']}" for s in json.loads(saved.read_text())["synapses"]]
    assert sorted(kept) == sorted(e for e in edges if e != gone)
    with page.expect_download() as download:
        page.click("#download")
    assert json.loads(Path(download.value.path()).read_text()) == json.loads(saved.read_text())
    assert page.errors == []


def test_screenshots_of_the_run_page(live: Live, page: Any) -> None:
    """The curves of the live run are drawn (not blank)."""
    _open(page, live.url + "/runs/0/1")
    page.wait_for_function("() => Number(document.querySelector('#fitness-svg').dataset.points) > 2",
                           timeout=60_000)
    _not_blank(screenshot(page.locator("#fitness-svg")), "curves")
    screenshot(page.locator("main"), "workbench-run.png")
    assert page.errors == []


def test_a_finished_run_reads_as_finished_and_is_not_polled(live: Live, page: Any) -> None:
    """The finished run says "finished after 4 generations" (not "generation 3 of 4"); its
    event stream sends one update and ends, and the page closes it (no polling of a run that
    cannot move); hovering a curve shows the generation and the values under the pointer."""
    _open(page, live.url + "/runs/1/1")
    assert page.inner_text("#run-generation") == "finished after 4 generations"
    page.wait_for_selector("body[data-stream-ended]", timeout=30_000)
    box = page.locator("#fitness-svg").bounding_box()
    assert box is not None
    page.mouse.move(box["x"] + box["width"] * 0.95, box["y"] + box["height"] * 0.5)
    hover = page.get_attribute("#fitness-svg", "data-hover") or ""
    best = quiet_query(live.finished, "SELECT json_extract(stats, '$.best') FROM generations "
                                "WHERE generation = 3")[0][0]
    assert hover.startswith("generation 3: best ") and f"{best:.5g}"[:5] in hover, hover
    assert page.errors == []


def test_the_lesion_table_says_which_network_and_counts_bumps_of_episodes(live: Live,
                                                                          page: Any) -> None:
    """The lesion study runs the network as stored unless asked for the edited one, and its
    bumped column reads as `ens3 lesion`'s: bumps / episodes. (The finished run's champion:
    the live run's grows past the 100 synapses a lesion study here takes.)"""
    number = quiet_query(live.finished, "SELECT number FROM members WHERE fitness IS NOT NULL "
                                        "ORDER BY fitness DESC LIMIT 1")[0][0]
    _open(page, live.url + f"/runs/1/1/individuals/{number}")
    assert page.input_value("#lesion-net") == "stored"
    page.fill("#lesion-episodes", "2")
    page.fill("#lesion-steps", "200")
    page.click("#lesion")
    page.wait_for_selector("#lesion-table, #lesions .error", timeout=60_000)
    assert page.locator("#lesions .error").count() == 0, page.inner_text("#lesions")
    assert "as stored" in page.inner_text("#lesions p")
    cells = page.eval_on_selector_all("#lesion-table tbody tr td:last-child",
                                      "tds => tds.map(td => td.textContent)")
    assert cells and all(re.fullmatch(r"[0-2]/2", c) for c in cells), cells
    assert page.errors == []
