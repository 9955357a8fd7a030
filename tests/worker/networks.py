"""Hand-made networks for the simulator tests."""

from __future__ import annotations

from ens3.common.network import Genome, load_genome

BRAITENBERG = "experiments/braitenberg.json"


def constant_drive(left_bias: float, right_bias: float, inputs: int = 8) -> Genome:
    """No synapses: the outputs are tanh(bias) from the first step on."""
    out = inputs
    return Genome.model_validate({
        "inputs": inputs, "outputs": 2,
        "neurons": [{"id": out, "bias": left_bias}, {"id": out + 1, "bias": right_bias}],
    })


def lamp_seeker(steer: float = 1.0, slow: float = 0.4, bias: float = 0.5) -> Genome:
    """Phototaxis by hand (16 inputs): turn toward the brighter side, slow down in bright light.

    Light inputs are negative when bright, so a positive weight from the left light sensors
    (inputs 8-10) slows the left wheel and turns the robot left, toward the light.
    """
    synapses = []
    for i in range(6):
        left_side = i < 3
        synapses.append({"source": 8 + i, "target": 16,
                         "weight": (steer if left_side else -steer) + slow})
        synapses.append({"source": 8 + i, "target": 17,
                         "weight": (-steer if left_side else steer) + slow})
    return Genome.model_validate({
        "inputs": 16, "outputs": 2, "synapses": synapses,
        "neurons": [{"id": 16, "bias": bias}, {"id": 17, "bias": bias}],
    })


def braitenberg() -> Genome:
    """The hand-made obstacle avoider shipped in experiments/braitenberg.json."""
    return load_genome(BRAITENBERG)
