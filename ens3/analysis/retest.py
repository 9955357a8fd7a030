"""Re-test a network on a behaviour suite (docs/suites.md): per world, in how many of the
suite's episodes it succeeds, with a Wilson 95 % interval; the suite passes when every world's
share reaches the suite's bar.

Every episode of every world runs in one ``evaluate_episodes`` call (lockstep batches):
episode k of each world has seed ``cli_episode_seed(suite.seed, k)``, so a suite re-run gives
the same counts and two networks meet the same starts (common random numbers).
"""

from __future__ import annotations

import hashlib
import json
import time
from dataclasses import asdict, dataclass
from typing import Any

from scipy.stats import binomtest

from ens3.common.network import Genome
from ens3.common.robot import RobotConfig
from ens3.common.seeding import cli_episode_seed
from ens3.common.suite import Suite, suite_hash
from ens3.common.task import TaskConfig
from ens3.common.world import World
from ens3.coordinator.netref import task_for
from ens3.coordinator.store.records import SuiteUse
from ens3.worker.criteria import judge_all
from ens3.worker.evaluate import MAX_BATCH, evaluate_episodes

Network = Genome  # the codebase's name for a network file's model


@dataclass(frozen=True)
class WorldReport:
    """One world of a suite: ``successes`` of ``episodes``, Wilson 95 % [low, high], and
    whether the share reached the suite's bar."""

    world: str
    successes: int
    episodes: int
    low: float
    high: float
    passed: bool

    @property
    def rate(self) -> float:
        return self.successes / self.episodes


@dataclass(frozen=True)
class SuiteReport:
    suite: str
    sealed: bool
    worlds: tuple[WorldReport, ...]
    passed: bool

    def to_json(self) -> dict[str, Any]:
        return {"suite": self.suite, "sealed": self.sealed, "passed": self.passed,
                "worlds": [asdict(w) for w in self.worlds]}


def wilson(successes: int, n: int) -> tuple[float, float]:
    """The Wilson score 95 % interval of a binomial share."""
    ci = binomtest(successes, n).proportion_ci(confidence_level=0.95, method="wilson")
    return float(ci.low), float(ci.high)


def world_report(world: str, successes: int, episodes: int, bar: float) -> WorldReport:
    low, high = wilson(successes, episodes)
    return WorldReport(world, successes, episodes, low, high, successes >= bar * episodes - 1e-9)


def suite_report(suite: Suite, successes: list[int]) -> SuiteReport:
    """The report of per-world success counts (in the suite's world order)."""
    worlds = tuple(world_report(w, k, suite.episodes, suite.bar)
                   for w, k in zip(suite.worlds, successes, strict=True))
    return SuiteReport(suite.name, suite.sealed, worlds, all(w.passed for w in worlds))


def suite_task(suite: Suite, network: Genome) -> TaskConfig:
    """The task the suite's episodes run: the suite's ``task``, else the network's inputs'."""
    return task_for(suite.task, network, suite.steps)


def successes(network: Genome, suite: Suite, worlds: list[World] | None = None,
              robot: RobotConfig | None = None) -> list[int]:
    """Per world (suite order), how many of its episodes met the criterion."""
    robot = robot or RobotConfig()
    worlds = worlds if worlds is not None else suite.load_worlds()
    runs = [w for w in worlds for _ in range(suite.episodes)]
    seeds = [cli_episode_seed(suite.seed, k) for _ in worlds for k in range(suite.episodes)]
    task = suite_task(suite, network)
    ok: list[bool] = []
    for i in range(0, len(runs), MAX_BATCH):  # a batch's traces judged, then dropped
        cut = slice(i, i + MAX_BATCH)
        results = evaluate_episodes([network] * len(runs[cut]), runs[cut], robot, task,
                                    seeds[cut], trace=True)
        ok += judge_all(suite.criterion, results, runs[cut], seeds[cut], robot, suite.steps)
    return [sum(ok[i * suite.episodes:(i + 1) * suite.episodes]) for i in range(len(worlds))]


def retest(network: Genome, suite: Suite) -> SuiteReport:
    """Run the suite on the network and report it (no record of the use: the CLI records the
    uses of a sealed suite, ``ens3.coordinator.store``'s ``record_suite_use``)."""
    return suite_report(suite, successes(network, suite))


def network_hash(network: Genome) -> str:
    """A hash of what a network computes: its genome, canonical JSON (not the file's layout)."""
    doc = network.model_dump(mode="json", exclude_none=True)
    return hashlib.sha256(json.dumps(doc, sort_keys=True, separators=(",", ":")).encode()).hexdigest()


def suite_use(suite: Suite, report: SuiteReport, network: Genome, named: str,
              command: str) -> SuiteUse:
    """The record of one consultation of ``suite`` (``Store.record_suite_use`` stores it): the
    suite's hash, now, the command, the network as named and its hash, the verdict."""
    return SuiteUse(suite_hash(suite), suite.name, time.time(), command, named,
                    network_hash(network), report.passed)


def consultations(uses: list[SuiteUse]) -> dict[str, int]:
    """How many times each suite (by hash) was consulted."""
    out: dict[str, int] = {}
    for u in uses:
        out[u.suite_hash] = out.get(u.suite_hash, 0) + 1
    return out
