"""Eq. (1) for a lockstep batch: K networks of any sizes stepped by one compiled kernel.

Each network's update is the literal sum of eq. (1), in a fixed order — recurrent terms
``w_ij·tanh(a_j)`` by source j (outputs, then hidden, genome order), then the input terms
``w'_ik·I_k`` by input k, from +0.0, then the bias — over that network's own neurons only.
So a network's activities are bit-identical whatever else the batch holds and however large
the largest network is; a BLAS or pairwise reduction would group the terms differently for
different sizes. ``Network.step`` (ens3/common/network.py) is the one-network reference it is
tested against.
"""

from __future__ import annotations

import math

import numpy as np

from ens3.common.network import Network
from ens3.worker.jit import jit


class NetworkBatch:
    """K networks padded to the largest: ``w`` (K, n, n) with ``w[k, i, j]`` from neuron j to
    neuron i, ``w_in`` (K, n, m), ``bias`` (K, n), ``sizes`` (K,), ``activity`` (K, n)."""

    def __init__(self, nets: list[Network]):
        if not nets:
            raise ValueError("a network batch needs at least one network")
        m = nets[0].n_inputs
        if any(net.n_inputs != m for net in nets):
            raise ValueError("the networks of a batch must take the same inputs")
        if any(net.n_outputs < 2 for net in nets):
            raise ValueError("a network of a batch drives two wheels: it needs two outputs")
        self.nets = list(nets)
        self.sizes = np.array([len(net.neuron_ids) for net in nets], dtype=np.int64)
        n = int(self.sizes.max())
        self.n, self.m = n, m
        k = len(nets)
        self.w, self.w_in, self.bias = np.zeros((k, n, n)), np.zeros((k, n, m)), np.zeros((k, n))
        for i, net in enumerate(nets):
            size = len(net.neuron_ids)
            self.w[i, :size, :size] = net.w
            self.w_in[i, :size] = net.w_in
            self.bias[i, :size] = net.bias
        self.activity = np.zeros((k, n))
        self._out = np.zeros((k, 2))

    def __len__(self) -> int:
        return len(self.nets)

    def step(self, inputs: np.ndarray) -> np.ndarray:
        """One update of eq. (1) for every network; returns ``tanh`` of outputs 0 and 1 (K, 2)."""
        eq1_step(self.w, self.w_in, self.bias, self.sizes, self.activity,
                 np.ascontiguousarray(inputs, dtype=float), self._out)
        return self._out.copy()

    def keep(self, rows: np.ndarray) -> None:
        """Keep only these rows (indices or a boolean mask): finished episodes drop out."""
        idx = np.flatnonzero(rows) if rows.dtype == bool else rows
        self.nets = [self.nets[i] for i in idx.tolist()]
        self.sizes, self.w, self.w_in = self.sizes[idx], self.w[idx], self.w_in[idx]
        self.bias, self.activity, self._out = self.bias[idx], self.activity[idx], self._out[idx]


@jit
def eq1_step(w: np.ndarray, w_in: np.ndarray, bias: np.ndarray, sizes: np.ndarray,
             activity: np.ndarray, inputs: np.ndarray, out: np.ndarray) -> None:
    """Eq. (1) in place on ``activity`` (K, n); ``out[k]`` = tanh of outputs 0 and 1."""
    n = activity.shape[1]
    fired = np.empty(n)
    new = np.empty(n)
    for k in range(len(sizes)):
        size = sizes[k]
        for j in range(size):
            fired[j] = math.tanh(activity[k, j])
        for i in range(size):
            acc = 0.0
            for j in range(size):
                acc += w[k, i, j] * fired[j]
            for q in range(inputs.shape[1]):
                acc += w_in[k, i, q] * inputs[k, q]
            new[i] = acc + bias[k, i]
        for i in range(size):
            activity[k, i] = new[i]
        out[k, 0], out[k, 1] = math.tanh(new[0]), math.tanh(new[1])
