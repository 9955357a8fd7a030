"""ens3: distributed ENS³ evolution of recurrent neuro-controllers for Khepera robots.

One package, one real tree (docs/design.md, "Layout"): ``common`` (the pure ground floor:
genomes and eq. (1), configs, wire messages, seeds), ``coordinator`` (``algorithms``, ``store``,
``dispatch`` and the run loop above them), ``worker`` (episodes, fitness, the simulator and the
Khepera bridge), ``deployment`` (zenoh sessions, certificates, access control), ``analysis``,
``workbench``, ``cli`` and ``migrations``.
"""

from ens3.common.version import __version__ as __version__
