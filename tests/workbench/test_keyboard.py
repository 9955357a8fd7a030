"""The workbench from the keyboard alone, and checked by axe-core, in a real chromium against the
real `ens3 ui` of the other workbench tests.

axe-core comes from npm into tests/workbench/node_modules (gitignored; `.ci/run` installs it:
``npm install --prefix tests/workbench axe-core``); without it the accessibility check skips
and says so.
"""

from __future__ import annotations

import json
import shlex
from pathlib import Path
from typing import Any

import pytest

from tests.integration.helpers import ens3
from tests.workbench.conftest import Live, quiet_query
from tests.workbench.test_browser import READY, _best

AXE = Path(__file__).with_name("node_modules") / "axe-core" / "axe.min.js"


def _tab_to(page: Any, selector: str, limit: int = 600) -> str:
    """Press Tab until the focused element matches ``selector``; its outer HTML's start."""
    for _ in range(limit):
        page.keyboard.press("Tab")
        if page.evaluate("s => document.activeElement?.matches(s) ?? false", selector):
            return str(page.evaluate("document.activeElement.outerHTML.slice(0, 200)"))
    raise AssertionError(f"{selector}: not reached by {limit} Tabs")


def _focused(page: Any, attribute: str) -> str:
    return str(page.evaluate(f"document.activeElement.getAttribute('{attribute}')"))


def _replace(page: Any, text: str) -> None:
    page.keyboard.press("Control+A")
    page.keyboard.type(text)


def test_edit_delete_save_and_evaluate_from_the_keyboard_alone(live: Live, page: Any) -> None:
    """Tab to a synapse, Enter, type a weight, Enter: the weight is set and the focus is back on
    the synapse (with a visible ring); Tab to another synapse, Delete: it is gone. Run the robot
    in the run's stored world with seed 3, write that world out, save the network — all by
    keyboard. The command the page then shows (`ens3 evaluate FILE --world WORLD.toml --seed
    3`) prints the fitness the page showed; the file holds the new weight and lacks the
    deleted synapse."""
    number = _best(live.db)
    page.goto(live.url + f"/runs/0/1/individuals/{number}")
    page.wait_for_selector(READY, timeout=30_000)
    edges = page.eval_on_selector_all("g.synapse", "gs => gs.map(g => g.dataset.edge)")
    assert len(edges) >= 2

    _tab_to(page, "g.synapse")
    edge = _focused(page, "data-edge")
    assert page.evaluate("getComputedStyle(document.activeElement.querySelector("
                         "'path:last-of-type')).filter") != "none"  # the focus ring
    weight = round(0.9 * float(_focused(page, "data-weight")), 4) or 0.25
    page.keyboard.press("Enter")
    assert page.evaluate("document.activeElement.id") == "weight"
    _replace(page, str(weight))
    page.keyboard.press("Enter")
    assert _focused(page, "data-edge") == edge
    assert page.get_attribute(f'g.synapse[data-edge="{edge}"]', "data-weight") == str(weight)

    _tab_to(page, f'g.synapse:not([data-edge="{edge}"])')
    gone = _focused(page, "data-edge")
    page.keyboard.press("Delete")
    assert page.locator(f'g.synapse[data-edge="{gone}"]').count() == 0
    assert "deleted" in page.inner_text("#announce")

    _tab_to(page, "#think-seed")
    _replace(page, "3")
    _tab_to(page, "#think")
    page.keyboard.press("Enter")
    page.wait_for_selector("#episode-fitness", timeout=60_000)
    shown = float(page.get_attribute("#episode-fitness", "data-fitness") or "nan")
    assert page.input_value("#think-world").startswith("stage:")  # the run's own world
    _tab_to(page, "#world-file")
    page.keyboard.press("Enter")
    page.wait_for_function("() => !document.querySelector('#think-cli').textContent"
                           ".includes('WORLD.toml')", timeout=30_000)
    _tab_to(page, "#save-name")
    _replace(page, f"keyboard-{number}.json")
    _tab_to(page, "#save")
    page.keyboard.press("Enter")
    page.wait_for_selector("#saved-path", timeout=30_000)

    command = shlex.split(page.inner_text("#think-cli"))
    assert command[:2] == ["ens3", "evaluate"] and "--world" in command
    saved = Path(command[2])
    doc = json.loads(saved.read_text())
    kept = {f"{s['source']}->{s['target']}": s["weight"] for s in doc["synapses"]}
    assert gone not in kept and kept[edge] == weight
    out = ens3(*command[1:], "--json")
    assert json.loads(out.stdout)["mean_fitness"] == shown
    assert page.errors == []


def test_a_hidden_neuron_is_removed_from_the_keyboard(live: Live, page: Any) -> None:
    """Tab to a hidden neuron, Delete: it and every synapse to or from it are gone, in the
    drawing and in the file saved (by keyboard); `ens3 evaluate` takes that file."""
    number = quiet_query(live.finished, "SELECT number FROM individuals WHERE hidden >= 1 "
                                        "ORDER BY number LIMIT 1")[0][0]
    page.goto(live.url + f"/runs/1/1/individuals/{number}")
    page.wait_for_selector(READY, timeout=30_000)
    _tab_to(page, 'g.neuron[data-kind="hidden"]')
    hidden = int(_focused(page, "data-id"))
    page.keyboard.press("Delete")
    assert page.locator(f'g.neuron[data-id="{hidden}"]').count() == 0
    edges = page.eval_on_selector_all("g.synapse", "gs => gs.map(g => g.dataset.edge)")
    assert all(str(hidden) not in e.split("->") for e in edges)
    _tab_to(page, "#save-name")
    _replace(page, f"no-hidden-{number}.json")
    _tab_to(page, "#save")
    page.keyboard.press("Enter")
    page.wait_for_selector("#saved-path", timeout=30_000)
    saved = Path(page.inner_text("#saved-path").removeprefix("saved: "))
    doc = json.loads(saved.read_text())
    assert hidden not in [n["id"] for n in doc["neurons"]]
    assert sorted(f"{s['source']}->{s['target']}" for s in doc["synapses"]) == sorted(edges)
    ens3("evaluate", str(saved), "--world", "simple", "--steps", "50")
    assert page.errors == []


def test_the_key_table_rows_insert_from_the_keyboard(live: Live, page: Any) -> None:
    """On the run page, the key table's rows are reachable by Tab, the focus stays on a row
    while the run's live updates come in (they redrew the table and took it: a flake in CI),
    and Enter inserts the key with its current value into the steering form."""
    page.goto(live.url + "/runs/0/1")
    page.wait_for_selector(READY, timeout=30_000)
    _tab_to(page, "details summary")
    page.keyboard.press("Enter")
    _tab_to(page, ".keys tbody tr")
    key = page.evaluate("document.activeElement.dataset.key")
    seen = int(page.evaluate("Number(document.body.dataset.updates || 0)"))
    page.wait_for_function("n => Number(document.body.dataset.updates || 0) >= n",
                           arg=seen + 2, timeout=60_000)
    assert page.evaluate("document.activeElement.dataset.key") == key
    page.keyboard.press("Enter")
    # the page's key handler runs after the press returns: wait for it (a loaded machine)
    page.wait_for_function("document.querySelector('#assignments').value !== ''",
                           timeout=10_000)
    assert page.input_value("#assignments").startswith(f"{key}=")
    assert page.evaluate("document.activeElement.id") == "assignments"


def _finished_best(live: Live) -> int:
    return int(quiet_query(live.finished, "SELECT number FROM members WHERE fitness IS NOT NULL "
                                          "ORDER BY fitness DESC LIMIT 1")[0][0])


def _serious(page: Any) -> list[str]:
    """axe-core's serious and critical violations on the page, one line each."""
    page.evaluate(AXE.read_text())
    found = page.evaluate("""async () => (await axe.run()).violations
        .filter(v => v.impact === "serious" || v.impact === "critical")
        .map(v => `${v.id} (${v.impact}): ${v.nodes.slice(0, 3).map(n => n.target.join(" ")).join(", ")}`)""")
    return [str(v) for v in found]


def test_no_page_has_a_serious_accessibility_violation(live: Live, page: Any) -> None:
    """axe-core (from npm) on every page — the runs list, a live run, an individual as it
    loads and again with an episode and a lesion table shown, a stored robot episode — finds
    nothing serious or critical."""
    if not AXE.is_file():
        pytest.skip(f"no axe-core: {AXE} is missing (npm install --prefix tests/workbench "
                    "axe-core; .ci/run does it)")
    # the finished run's champion: the live run's grows past what a lesion study here takes
    number = _finished_best(live)
    pages = {"runs": "/", "run": "/runs/0/1", "individual": f"/runs/1/1/individuals/{number}",
             "trace": f"/runs/1/1/traces/{live.trace_job}"}
    problems = {}
    for name, path in pages.items():
        page.goto(live.url + path)
        page.wait_for_selector(READY, timeout=30_000)
        problems[name] = _serious(page)
        if name == "individual":
            page.fill("#think-steps", "200")
            page.click("#think")
            page.wait_for_selector("#episode-fitness", timeout=60_000)
            page.fill("#lesion-episodes", "1")
            page.fill("#lesion-steps", "200")
            page.click("#lesion")
            page.wait_for_selector("#lesion-table, #lesions .error", timeout=60_000)
            assert page.locator("#lesions .error").count() == 0, page.inner_text("#lesions")
            problems["individual, episode and lesions shown"] = _serious(page)
    assert problems == {name: [] for name in problems}
