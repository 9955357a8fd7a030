"""ens3: distributed ENS³ evolution of recurrent neuro-controllers for Khepera robots.

The subpackages live at the repository root (``common/``, ``coordinator/``, ``worker/``,
``analysis/``, ``cli/``, ``migrations/``); this directory links them under one import name, so
the installed wheel holds a single top-level package and every tool (Python, mypy, pytest,
editors) sees the same real tree — no import hook in between.
"""

__version__ = "0.1.0"
