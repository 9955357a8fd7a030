"""Secure by default: who may reach a coordinator, and with what credentials.

* A coordinator listening anywhere but loopback must run on an encrypted, authenticated
  zenoh config (only ``tls/``/``quic/`` endpoints, mutual TLS: ``ens3 deploy init`` makes
  one); ``--insecure`` overrides that, and says so loudly.
* ``ens3 run`` with local workers listens on loopback with a fresh per-run secret (zenoh
  user/password authentication), so another user of the same machine cannot join the run.
  The secret is written to this user's private directory (``secret_dir``, 0700) under the
  run's port and removed when the run ends; ``ens3 status``/``set``/``ui`` of the same user
  connecting to that loopback port find it (``make_config``), nobody else can read it.
"""

from __future__ import annotations

import json
import secrets
import shutil
import sys
import tempfile
from collections.abc import Iterator, Sequence
from contextlib import contextmanager
from pathlib import Path
from typing import Any

from ens3.common import limits
from ens3.common.errors import Ens3Error
from ens3.deployment.secrets import is_loopback, secret_dir, write_private
from ens3.deployment.zenoh_config import make_config

ENCRYPTED = ("tls/", "quic/")


def check_exposure(listen: list[str], config_file: str | Path | None, insecure: bool,
                   connect: Sequence[str] = ()) -> None:
    """Refuse (one line) to listen off loopback without TLS and mutual authentication, or to
    dial a non-loopback address in clear (``--connect tcp/ROUTER``: whoever runs that router
    would read and steer the run); ``insecure`` allows both, loudly."""
    make_config(listen=list(listen), connect=list(connect))  # a malformed endpoint says so first
    config = make_config(config_file=config_file)
    _check_dialing(list(connect) or _from_config(config, "connect"), insecure)
    endpoints = listen or _from_config(config, "listen")  # given endpoints replace the config's
    exposed = [e for e in endpoints if not is_loopback(e)]
    if not exposed:
        return
    plain = [e for e in exposed if not e.startswith(ENCRYPTED)]
    mtls = json.loads(config.get_json("transport/link/tls/enable_mtls"))
    if not plain and mtls:
        return
    why = (f"{plain[0]} is not encrypted" if plain
           else "the zenoh config does not require mutual TLS (transport/link/tls/enable_mtls)")
    if not insecure:
        raise Ens3Error(f"listening on {', '.join(exposed)}: {why}; anyone who can reach it "
                        "could read genomes and forge results. Use a config from `ens3 deploy "
                        "init` (--zenoh-config), or pass --insecure to run wide open")
    print(f"ens3: WARNING: --insecure: listening on {', '.join(exposed)} with no encryption "
          "or authentication — anyone on the network can read genomes, steer the run and "
          "forge results", file=sys.stderr, flush=True)


def _from_config(config: Any, section: str) -> list[str]:
    from_file = json.loads(config.get_json(f"{section}/endpoints"))
    if isinstance(from_file, dict):  # per-mode lists
        from_file = from_file.get(json.loads(config.get_json("mode")), [])
    return [str(e) for e in from_file or []]


def _check_dialing(connect: list[str], insecure: bool) -> None:
    clear = [e for e in connect if not is_loopback(e) and not e.startswith(ENCRYPTED)]
    if not clear:
        return
    if not insecure:
        raise Ens3Error(f"--connect {clear[0]}: not encrypted, and not on this host; whoever "
                        "runs or watches that router could read genomes, steer the run and "
                        "forge results. Connect over tls/ with a config from `ens3 deploy "
                        "init` (--zenoh-config), or pass --insecure")
    print(f"ens3: WARNING: --insecure: connecting to {', '.join(clear)} in clear text — "
          "anyone on the way can read genomes, steer the run and forge results",
          file=sys.stderr, flush=True)


@contextmanager
def local_run_configs(listen: Sequence[str]) -> Iterator[tuple[Path, Path]]:
    """(coordinator config, client config) for one local run on ``listen`` (loopback): a
    fresh secret; the client config is where ``secret_for`` finds it until the run ends."""
    private = Path(tempfile.mkdtemp(prefix="ens3-run-"))  # 0700
    ports = [e.rsplit(":", 1)[-1] for e in listen]
    clients = [secret_dir() / f"run-{p}.json5" for p in ports]
    try:
        password = secrets.token_urlsafe(24)
        dictionary = private / "users.txt"
        _write(dictionary, f"ens3:{password}\n")
        coord, worker = private / "coordinator.json5", private / "worker.json5"
        login = {"user": "ens3", "password": password}
        _write(coord, json.dumps(_config({**login, "dictionary_file": str(dictionary)})))
        _write(worker, json.dumps(_config(login)))
        for c in clients:
            _write(c, json.dumps(_config(login)))
        yield coord, worker
    finally:
        shutil.rmtree(private, ignore_errors=True)
        for c in clients:
            c.unlink(missing_ok=True)


def _config(usrpwd: dict[str, str]) -> dict[str, Any]:
    link = {"rx": {"max_message_size": limits.MAX_MESSAGE_BYTES + 64 * 1024}}
    return {"mode": "peer",
            "scouting": {"multicast": {"enabled": False}, "gossip": {"enabled": False}},
            "transport": {"link": link, "auth": {"usrpwd": usrpwd}}}


def _write(path: Path, text: str) -> None:
    write_private(path, text.encode())
