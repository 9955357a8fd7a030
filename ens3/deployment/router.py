"""``ens3 router``: a zenoh router of a deployment's mesh (docs/deploy.md, "Several sites").

zenoh's Python package holds the whole router, so no zenohd is needed: a session opened in
router mode forwards for every session connected to it, under the access control of its
config, until it is stopped.
"""

from __future__ import annotations

import json
import threading
from pathlib import Path

from ens3.common.errors import Ens3Error
from ens3.deployment.zenoh_config import make_config, open_session


def serve(config_file: Path, stop: threading.Event, listen: list[str] | None = None,
          connect: list[str] | None = None) -> None:
    """Route with ``config_file`` (endpoints given here replace its own) until ``stop``."""
    config = make_config(listen=listen, connect=connect, config_file=config_file)
    if json.loads(config.get_json("mode")) != "router":
        raise Ens3Error(f"{config_file}: not a router's config (mode is not \"router\"; "
                        "`ens3 deploy add-router` makes one)")
    session = open_session(config)
    try:
        stop.wait()
    finally:
        session.close()
