"""An ens3 network as a Gymnasium policy: observations in, wheel commands out.

The network is stepped by eq. (1) exactly as ens3's episode loop steps it
(``ens3/worker/netbatch.py``: a fixed summation order, not BLAS), so a network driving
``KheperaEnv`` or ``KheperaVectorEnv`` through this policy earns ens3's fitness to the last bit.
"""

from __future__ import annotations

from pathlib import Path
from typing import Any

import numpy as np

from ens3.common.network import Genome, Network
from ens3.common.task import TaskConfig
from ens3.worker.netbatch import NetworkBatch


class NetworkPolicy:
    """``num_envs`` copies of one network, each with its own activities (all 0 at first).

    ``policy(obs)`` takes one observation (m,) with ``num_envs=1`` and returns (2,), or a
    batch (num_envs, m) and returns (num_envs, 2). ``reset(mask)`` zeroes the activities of
    the masked copies (all without a mask): do it whenever their episodes start anew.
    """

    def __init__(self, network: Genome | str | Path, num_envs: int = 1):
        """``network``: a ``Genome``, an ``ens3.network/1`` file or ``DB:REF`` of a run
        database (as ``ens3.load_network`` reads them); ``num_envs``: how many copies (one
        per sub-env of a vector env), each with activities of its own."""
        if isinstance(num_envs, bool) or not isinstance(num_envs, int) or num_envs < 1:
            raise ValueError(f"num_envs: expected an integer ≥ 1, got {num_envs!r}")
        if not isinstance(network, Genome):
            from ens3.api import load_network  # a file or DB:REF, read as everywhere

            network = load_network(network)
        self.genome = network
        self.num_envs = num_envs
        self._nets = NetworkBatch([Network(network)] * num_envs)

    @property
    def inputs(self) -> int:
        return self.genome.inputs

    def cost(self, task: TaskConfig) -> float:
        """The network's cost under ``task`` (``cost_neuron·hidden + cost_synapse·synapses``):
        ens3's fitness of the network is the mean of its returns minus this."""
        return task.network_cost(len(self.genome.hidden_ids), len(self.genome.synapses))

    def reset(self, mask: Any = None) -> None:
        """Zero the activities of the copies where ``mask`` (num_envs booleans) is true, or
        of all: do it when their episodes start anew (a network's state is its activities)."""
        if mask is None:
            self._nets.activity[:] = 0.0
            return
        rows = np.asarray(mask, dtype=bool)
        if rows.shape != (self.num_envs,):
            raise ValueError(f"mask: expected {self.num_envs} booleans, got shape {rows.shape}")
        self._nets.activity[rows] = 0.0

    def __call__(self, observation: Any) -> np.ndarray:
        """One update of eq. (1) per copy: the wheel commands (tanh of outputs 0 and 1)."""
        obs = np.asarray(observation, dtype=np.float64)
        single = obs.ndim == 1
        if single and self.num_envs == 1:
            obs = obs[None]
        if obs.shape != (self.num_envs, self.inputs):
            want = f"({self.inputs},) or " if self.num_envs == 1 else ""
            raise ValueError(f"observation: expected shape {want}({self.num_envs}, "
                             f"{self.inputs}), got {np.shape(observation)}")
        out = self._nets.step(obs)
        return out[0] if single else out
