"""Screenshots of the workbench on a finished run, for the README (not a test).

    .venv/bin/python -m tests.workbench.screenshots runs/obstacle_avoidance-….sqlite docs/figures

Starts `ens3 ui DB` (a real process), opens the run page and the page of the run's champion
(``DB:best``, the best of the last completed generation) in
Debian's headless chromium, runs the champion in `challenging` (seed 1) and stops the
animation half way, then writes workbench-makerun.png (the run page) and
workbench-champion.png (network, robot thinking) to the folder. The browser tests write the
live-run screenshots (``ENS3_SCREENSHOTS``).
"""

from __future__ import annotations

import argparse
from pathlib import Path

from playwright.sync_api import sync_playwright

from ens3.coordinator.store.sqlite import Store
from tests.integration.helpers import free_port, start, stop, wait_for
from tests.workbench.conftest import CHROMIUM, CHROMIUM_ARGS, TOKEN, _answers, log_in


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("db", type=Path)
    ap.add_argument("out", type=Path)
    ap.add_argument("--world", default="challenging")
    ap.add_argument("--seed", default="1")
    args = ap.parse_args()
    with Store.open(args.db, readonly=True) as store:  # `DB:best`: the last generation's best
        last = store.last_completed(1)
        assert last is not None, "the run has no completed generation"
        champion = store.ranked(1, last, 1)[0].number
    port = free_port()
    ui = start("ui", str(args.db), "--port", str(port), "--save-dir", "/tmp", "--token", TOKEN)
    url = f"http://127.0.0.1:{port}"
    try:
        wait_for(lambda: _answers(url), timeout=60, every=0.2)
        with sync_playwright() as p:
            browser = p.chromium.launch(executable_path=str(CHROMIUM), args=CHROMIUM_ARGS)
            page = browser.new_page(viewport={"width": 1400, "height": 1000})
            log_in(page, url)
            page.goto(f"{url}/runs/0/1")
            page.wait_for_selector("body[data-ready]")
            page.locator("main").screenshot(path=args.out / "workbench-makerun.png")
            page.goto(f"{url}/runs/0/1/individuals/{champion}")
            page.wait_for_selector("body[data-ready]")
            page.select_option("#think-world", args.world)
            page.fill("#think-seed", args.seed)
            page.click("#think")
            page.wait_for_selector("#episode-fitness", timeout=60_000)
            page.eval_on_selector("#scrub", "s => { s.value = Math.round(s.max * 0.55); "
                                             "s.dispatchEvent(new Event('input')); }")
            top = page.locator("main > section").nth(0).bounding_box()
            bottom = page.locator("main > section").nth(1).bounding_box()
            assert top is not None and bottom is not None
            clip = {"x": top["x"], "y": top["y"], "width": top["width"],
                    "height": bottom["y"] + bottom["height"] - top["y"]}
            page.screenshot(path=args.out / "workbench-champion.png", clip=clip, full_page=True)
            print(f"champion {champion}: fitness "
                  f"{page.get_attribute('#episode-fitness', 'data-fitness')} in {args.world}")
            browser.close()
    finally:
        stop(ui)


if __name__ == "__main__":
    main()
