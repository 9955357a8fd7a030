"""Seeds derived from the run seed, so the same seed gives the same lineage however the work is spread.

* episode seed: (run seed, generation, individual number, episode) — every evaluation job carries it;
  the generation is part of it so a survivor meets new starting conditions each generation (the paper:
  "the different initial conditions from which robots in every generation have to start").
* breeding RNG: (run seed, generation) — selection and variation of generation g+1.
* lamp seed: (run seed, generation, episode) — where episode k of a generation puts the lamps a
  world draws (a lamp ``region``): the same for every individual of that generation, so they
  compete on the same lamps (common random numbers), and new lamps in the next.
"""

from __future__ import annotations

import numpy as np

_EPISODE, _BREED, _CLI, _LAMPS, _CHAMPION = 1, 2, 3, 4, 5  # domain tags keep the streams apart


def _seed(*words: int) -> int:
    state = np.random.SeedSequence([int(w) for w in words]).generate_state(2, np.uint32)
    return (int(state[0]) << 31) ^ int(state[1])  # 63 bits: fits SQLite's INTEGER


def episode_seed(run_seed: int, generation: int, number: int, episode: int) -> int:
    return _seed(_EPISODE, run_seed, generation, number, episode)


def lamp_seed(run_seed: int, generation: int, episode: int) -> int:
    return _seed(_LAMPS, run_seed, generation, episode)


def breeding_rng(run_seed: int, generation: int) -> np.random.Generator:
    return np.random.default_rng(_seed(_BREED, run_seed, generation))


def cli_episode_seed(seed: int, episode: int) -> int:
    """Seeds of ``ens3 evaluate --seed S``: episode k gets its own stream."""
    return _seed(_CLI, seed, episode)


def champion_seed(run_seed: int, world: int, episode: int) -> int:
    """Episode ``episode`` in validation world ``world`` of a run's champion selection: the same
    for every candidate (common random numbers), apart from every evolution stream."""
    return _seed(_CHAMPION, run_seed, world, episode)
