"""A network as the page's SVG editor draws it: the genome plus where each neuron sits.

Positions come from ``analysis.netdraw.layout`` — the layout of ``ens3 plot net`` — so the
browser shows the network as the PNGs do: inputs in a row at the bottom, motor neurons on top,
hidden neurons between. Edits in the page never move a neuron (they change synapses and
biases only), so the layout is computed once, from the stored genome.
"""

from __future__ import annotations

import re
from pathlib import Path
from typing import Any

from ens3.analysis.netdraw import MOTOR, NODE_R, layout
from ens3.common.errors import Ens3Error
from ens3.common.network import Genome, save_genome

_NAME = re.compile(r"[A-Za-z0-9][A-Za-z0-9_.-]{0,99}")


def network_view(genome: Genome) -> dict[str, Any]:
    """``{"genome": …, "places": {id: {x, y, kind}}, "radius": r, "motors": {id: name}}``."""
    places = layout(genome)
    return {
        "genome": genome.model_dump(exclude_none=True),
        "places": {str(nid): {"x": p.x, "y": p.y, "kind": p.kind} for nid, p in places.items()},
        "radius": NODE_R,
        "motors": {str(nid): name for nid, name in zip(genome.output_ids, MOTOR, strict=False)},
    }


def save_new(genome: Genome, folder: Path, name: str) -> Path:
    """Write ``genome`` as a NEW ``ens3.network/1`` file ``folder/name`` (``.json`` added if
    missing); an existing file is never overwritten, and the name may not leave the folder."""
    if not name.endswith(".json"):
        name += ".json"
    if not _NAME.fullmatch(name):
        raise Ens3Error(f"file name {name!r}: use letters, digits, '.', '_' and '-' only")
    path = folder / name
    if path.exists():
        raise Ens3Error(f"{path}: exists; networks are saved as new files, choose another name")
    folder.mkdir(parents=True, exist_ok=True)
    save_genome(genome, path)
    return path.resolve()
