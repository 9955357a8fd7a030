"""Building the zenoh configuration of a coordinator or worker (docs/design.md §5).

Defaults: peer mode, no multicast scouting (runs on one machine never see each other by
accident), connections retried quickly so a worker may start before its coordinator and
reconnects when the coordinator restarts. A user's ``--zenoh-config FILE`` (routers, TLS,
user/password, access control) is loaded first; our flags only add endpoints to it.
"""

from __future__ import annotations

import json
import re
from pathlib import Path

import zenoh

from ens3.common import limits
from ens3.common.errors import Ens3Error

_RUST_LOCATION = re.compile(r"\s*at \S+\.rs:\d+\.?|Json5Err\(Message \{ msg: |, location: .*$")
RETRY = '{"period_init_ms": 100, "period_max_ms": 1000, "period_increase_factor": 1.5}'


def make_config(
    listen: list[str] | None = None,
    connect: list[str] | None = None,
    config_file: str | Path | None = None,
) -> zenoh.Config:
    """A zenoh.Config for ens3; endpoint strings like ``tcp/127.0.0.1:7447``."""
    if config_file is None and connect and not listen:
        from ens3.deployment.secrets import secret_for  # a local `ens3 run` of this user

        config_file = secret_for(connect)
    if config_file is not None:
        try:
            config = zenoh.Config.from_file(str(config_file))
        except (zenoh.ZError, OSError, ValueError) as exc:
            raise Ens3Error(f"{config_file}: not a usable zenoh config: {_clean(exc)}") from None
    else:
        config = zenoh.Config()
        config.insert_json5("mode", '"peer"')
        config.insert_json5("scouting/multicast/enabled", "false")
        # zenoh's peers listen on tcp/[::]:0 by default: any host could then connect to a
        # worker and serve it jobs. Listen only where asked to.
        config.insert_json5("listen/endpoints", "[]")
    try:
        # No payload beyond what decoding accepts (common.limits) even enters the process.
        config.insert_json5("transport/link/rx/max_message_size",
                            str(limits.MAX_MESSAGE_BYTES + 64 * 1024))
        # No shared memory between processes on one host: zenoh would map every local peer's
        # 16 MiB pool into this process (a coordinator with 32 local workers: 705 MB of RSS
        # against 63 MB without, docs/scale.md), and a peer's message would be read from a
        # segment its sender can still write. Our messages are kilobytes: a copy costs nothing.
        config.insert_json5("transport/shared_memory/enabled", "false")
        if listen:
            config.insert_json5("listen/endpoints", json.dumps(listen))
        if connect:
            config.insert_json5("connect/endpoints", json.dumps(connect))
            config.insert_json5("connect/timeout_ms", "500")
            config.insert_json5("connect/exit_on_failure", "false")
            config.insert_json5("connect/retry", RETRY)
    except zenoh.ZError as exc:
        raise Ens3Error(f"bad zenoh endpoint in {listen or connect}: {_clean(exc)}") from None
    return config


def open_session(config: zenoh.Config) -> zenoh.Session:
    """Open a session; a bad endpoint or a port in use is one clear line, not a panic."""
    try:
        return zenoh.open(config)
    except zenoh.ZError as exc:
        raise Ens3Error(f"cannot open zenoh session: {_clean(exc)}") from None


def _clean(exc: Exception) -> str:
    """zenoh's messages end in Rust source locations; a user needs only the reason."""
    return _RUST_LOCATION.sub("", str(exc)).strip().strip('"')
