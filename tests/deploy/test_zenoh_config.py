"""The zenoh configuration every ens3 session starts from (ens3/deployment/zenoh_config.py)."""

from __future__ import annotations

import json
from pathlib import Path

import pytest
import zenoh

from ens3.common import limits
from ens3.common.errors import Ens3Error
from ens3.deployment.zenoh_config import make_config


def _get(config: zenoh.Config, key: str) -> object:
    return json.loads(config.get_json(key))


@pytest.mark.parametrize("from_file", [False, True], ids=["built", "from a file"])
def test_every_session_bounds_messages_and_shares_no_memory(tmp_path: Path,
                                                           from_file: bool) -> None:
    """Built or read from a file — even one that asks for shared memory — a session takes no
    message over the decoder's bound and maps no other process's shared-memory pool (each
    local peer's 16 MiB pool mapped into the coordinator: 705 MB of RSS with 32 workers)."""
    path = tmp_path / "zenoh.json5"
    path.write_text('{mode: "peer", transport: {shared_memory: {enabled: true}}}')
    config = make_config(listen=["tcp/127.0.0.1:0"], config_file=path if from_file else None)
    assert _get(config, "transport/shared_memory/enabled") is False
    assert _get(config, "transport/link/rx/max_message_size") == limits.MAX_MESSAGE_BYTES + 65536


def test_a_config_file_that_is_not_zenoh_is_one_line(tmp_path: Path) -> None:
    """A broken config file is refused with one line naming it."""
    path = tmp_path / "broken.json5"
    path.write_text("{mode: ")
    with pytest.raises(Ens3Error, match=r"broken\.json5: not a usable zenoh config"):
        make_config(connect=["tcp/127.0.0.1:7447"], config_file=path)
