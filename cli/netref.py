"""Network arguments of the CLI: a path to an ``ens3.network/1`` file, or ``DB:ID``.

Every command that takes a network (``evaluate``, ``replay``, the analysis commands) resolves
it here, so one place decides what a network argument may be:

* ``path/to/net.json`` — a network file;
* ``runs/x.sqlite:42``, ``runs/x.sqlite:3/42``, ``runs/x.sqlite:best`` — an individual stored
  in a run database (``coordinator.lineage`` reads it, read-only).
"""

from __future__ import annotations

from pathlib import Path

from ens3.common.errors import Ens3Error
from ens3.common.network import Genome, load_genome


def resolve_network(arg: str) -> Genome:
    """The genome a command-line network argument names."""
    from ens3.coordinator.lineage import is_database, network_from_db, split_db_ref

    ref = split_db_ref(arg)
    if ref is not None and ref[0].exists():
        return network_from_db(*ref)
    path = Path(arg)
    if is_database(path):
        raise Ens3Error(f"{arg}: is a run database; name an individual: {arg}:ID or {arg}:best")
    return load_genome(path)
