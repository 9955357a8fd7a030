"""ens3's version, written once (pyproject.toml reads it; ``ens3.__version__`` re-exports it).

On the ground floor so that what stores it (a run's ``code_version``) needs no import of the
``ens3`` package itself, the facade above every room."""

__version__ = "0.1.0"
