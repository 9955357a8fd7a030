"""What ``import ens3`` shows a user: ``dir(ens3)`` the public names only, ``help(ens3)`` short.

Rules checked: ``dir(ens3)`` holds the public API (functions, results, models) and the
module's dunders, none of the names its own code imports (``Any``, ``TYPE_CHECKING``,
``annotations``, ``importlib``, ``typing``, subpackages), even after they have been imported;
``help(ens3)`` stays under 600 lines (pydantic's API is not printed once per model) yet names
every public function; every name of ``__all__`` resolves.
"""

from __future__ import annotations

import pydoc

import ens3
import ens3.gym  # a subpackage imported: ens3.gym must not show in dir


def test_dir_holds_the_public_names_only() -> None:
    """No import leaks into dir(); the models are there though not in __all__."""
    names = set(dir(ens3))
    assert not names & {"Any", "TYPE_CHECKING", "annotations", "importlib", "typing", "gym",
                        "api", "common", "worker", "_WHERE"}
    assert {"evaluate", "evaluate_many", "Genome", "World", "TaskConfig", "RobotConfig",
            "Experiment", "__version__"} <= names
    assert {n for n in names if not n.startswith("__")} == \
        {n for n in ens3.__all__ if not n.startswith("__")} | {
            "Experiment", "Genome", "RobotConfig", "TaskConfig", "World"}


def test_help_is_short_and_names_the_api() -> None:
    """help(ens3)'s text is under 600 lines (it was about 3,000) and mentions each function."""
    text = pydoc.render_doc(ens3, renderer=pydoc.plaintext)
    assert len(text.splitlines()) < 600
    for name in ("evaluate_many", "evaluate", "load_network", "open_db", "replay", "Genome"):
        assert name in text
    for name in ens3.__all__:
        assert getattr(ens3, name) is not None
