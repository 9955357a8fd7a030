"""The robots of a vector env: one lockstep batch, row i is sub-env i for good.

``ens3/worker/episode.py``'s :class:`Lockstep` starts its episodes together and drops them as
they end; an environment instead restarts an ended sub-env while the others run on. Here the
batch never splits: an ended row is restarted in place (``SimBodies.restart``: its own
generator, noise blocks, step count and, for moving lamps, scene) and every step is one
compiled call per kernel for all rows, whatever the bumps.

A step is the lockstep step row by row — wheel commands, ``advance``, the fitness term of
eq. (2)/(3) on the inputs acted on, the bump rule on the raw readings acted on, then the
next reading — so each row's episode is bit for bit the one ``ens3 evaluate`` runs for its
seed (``tests/gym`` holds it to ``SyncVectorEnv`` of single envs and to ``ens3 evaluate``).
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np

from ens3.common.errors import Ens3Error
from ens3.common.robot import RobotConfig
from ens3.common.task import TaskConfig
from ens3.common.world import World
from ens3.worker.episode import _inputs  # the preprocessing Lockstep.sense runs
from ens3.worker.evaluate import StartDegrees, start_pose
from ens3.worker.fitness import SearchTerm, add_step_terms, task_terms
from ens3.worker.sim.khepera import SimBodies


class Slots:
    """``n`` sub-envs' robots. ``running[i]``: sub-env i's episode is on; ``done[i]`` its
    steps so far; ``inputs``/``prox`` the last observation (network inputs, raw IR) of each."""

    def __init__(self, worlds: Sequence[World], robot: RobotConfig, task: TaskConfig):
        n = len(worlds)
        dark = [w.name for w in worlds if task.kind == "phototaxis" and not w.lights]
        if dark:
            raise Ens3Error(f"world {dark[0]}: no lamps, so a phototaxis task has nothing to "
                            "seek (give a world with lamps, or task='obstacle')")
        self.worlds, self.robot, self.task = list(worlds), robot, task
        self.terms = task_terms(task)
        self.with_light = task.kind == "phototaxis"
        self.bodies: SimBodies | None = None
        self.running = np.zeros(n, dtype=bool)
        self.done = np.zeros(n, dtype=np.int64)
        self.inputs = np.zeros((n, task.inputs))
        self.prox = np.zeros((n, 8))
        self.search: SearchTerm | None = None
        self.closed = False
        self._no_light = np.empty((n, 0))
        self._constants = (robot.ir_max, robot.light_dark, robot.light_gain)

    def start(self, rows: np.ndarray, seeds: Sequence[int],
              starts: Sequence[StartDegrees | None], read: bool = True) -> np.ndarray:
        """New episodes in these sub-envs (none running): every row anew (a fresh batch),
        or some rows in place. Returns the first observations of these rows (``read``
        False: reads nothing yet, returns an empty array; the next :meth:`sense` does)."""
        worlds = [self.worlds[i].for_episode(seed) for i, seed in zip(rows.tolist(), seeds,
                                                                        strict=True)]
        rngs = [np.random.default_rng(seed) for seed in seeds]
        poses = [start_pose(w, s, g) for w, s, g in zip(worlds, starts, rngs, strict=True)]
        every = self.bodies is None or len(rows) == len(self.worlds)
        if every:
            self.close()
            self.bodies = SimBodies(worlds, self.robot, rngs, poses)
            self._new_search()
        else:
            assert self.bodies is not None
            self.bodies.restart(rows.tolist(), worlds, rngs, poses)
            if self.search is not None:
                self.search.forget(rows)
        self.running[rows] = True
        self.done[rows] = 0
        if not read:
            return np.empty((0, self.task.inputs))
        return self.sense(None if every else rows)

    def sense(self, rows: np.ndarray | None = None) -> np.ndarray:
        """Read the sensors of every row (or of these rows): their network inputs (a copy)."""
        assert self.bodies is not None
        prox = self.bodies.read_proximity(rows)
        light = self.bodies.read_light(rows) if self.with_light else None
        inputs = np.empty((len(prox), self.task.inputs))
        _inputs(prox, self._no_light[: len(prox)] if light is None else light,
                *self._constants, inputs)
        where = slice(None) if rows is None else rows
        self.prox[where], self.inputs[where] = prox, inputs
        return inputs

    def act(self, actions: np.ndarray,
            moving: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Drive the ``moving`` rows with their ``actions`` (n, 2) for one step, on their last
        observation: each moving row's reward (its fitness term), bump and end (bump or last
        step), zeros for the others. The rows that end stop running."""
        assert self.bodies is not None
        n = len(self.worlds)
        moving = moving & self.running
        everyone = bool(moving.all())
        rows: np.ndarray | slice = slice(None) if everyone else np.flatnonzero(moving)
        self.bodies.set_wheel_speeds(actions[:, 0], actions[:, 1])
        self.bodies.advance(None if everyone else moving)
        out, inputs = actions[rows], self.inputs[rows]
        terms = np.zeros(len(out))
        add_step_terms(*self.terms, out, inputs, terms)
        if self.search is not None:
            episodes = np.arange(n)[rows]
            terms += self.search(episodes, self.bodies.poses()[rows], inputs)
        bumped = np.array(self.bodies.touching(), dtype=bool)[rows]
        bumped |= self.prox[rows].max(axis=1) >= self.robot.bump_ir
        self.done[rows] += 1
        ended = bumped | (self.done[rows] >= self.task.steps)
        rewards, terminated, truncated = np.zeros(n), np.zeros(n, dtype=bool), \
            np.zeros(n, dtype=bool)
        rewards[rows], terminated[rows], truncated[rows] = terms, bumped, ended & ~bumped
        self.running[terminated | truncated] = False
        return rewards, terminated, truncated

    def close(self, for_good: bool = False) -> None:
        """Take the batch's physics apart now (not by pymunk's finalizers); ``for_good``:
        the env is closed (``closed``), nothing may step it again."""
        if self.bodies is not None:
            self.bodies.stop()
            self.bodies.close()
        self.bodies = None
        self.running[:] = False
        self.closed = self.closed or for_good

    def _new_search(self) -> None:
        task = self.task
        self.search = (SearchTerm(task.k8, len(self.worlds), task.search_pays == "at_lamp")
                       if self.with_light and task.k8 > 0 else None)
