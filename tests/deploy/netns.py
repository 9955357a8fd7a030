"""Real Linux network namespaces for the deployment tests: hosts on one bridge.

Each host is a namespace with one veth (``eth0``) into a switch namespace holding the bridge
``br0``, so a capture on ``br0`` sees every packet between hosts. Addresses come from
198.18.0.0/24 (reserved for network tests, RFC 2544) and exist only inside these namespaces.
"""

from __future__ import annotations

import contextlib
import os
import secrets
import shutil
import signal
import subprocess
import sys
from pathlib import Path
from typing import Any

SUBNET = "198.18.0"


def why_not() -> str | None:
    """Why namespaces cannot be made here, or None."""
    if sys.platform != "linux":
        return "network namespaces need Linux"
    if os.geteuid() != 0:
        return "network namespaces need root (CI runs as root)"
    if shutil.which("ip") is None:
        return "the `ip` command (iproute2) is not installed"
    probe = f"ens3probe{secrets.token_hex(3)}"
    made = subprocess.run(["ip", "netns", "add", probe], capture_output=True, text=True)
    if made.returncode != 0:
        return f"`ip netns add` fails here: {made.stderr.strip()}"
    subprocess.run(["ip", "netns", "del", probe], capture_output=True)
    return None


def _ip(*args: str) -> None:
    out = subprocess.run(["ip", *args], capture_output=True, text=True)
    if out.returncode != 0:
        raise RuntimeError(f"ip {' '.join(args)}: {out.stderr.strip()}")


class Lab:
    """Namespaces ``hosts`` (name → last address byte) joined by a bridge. Close it."""

    def __init__(self, hosts: dict[str, int]):
        self.tag = secrets.token_hex(2)
        self.switch = f"e9{self.tag}-sw"
        self.ns = {h: f"e9{self.tag}-{h}" for h in hosts}
        self.addr = {h: f"{SUBNET}.{n}" for h, n in hosts.items()}
        self._made: list[str] = []
        try:
            self._netns(self.switch)
            _ip("-n", self.switch, "link", "add", "br0", "type", "bridge")
            _ip("-n", self.switch, "link", "set", "br0", "up")
            for h in hosts:
                self._host(h)
        except BaseException:
            self.close()
            raise

    def _netns(self, name: str) -> None:
        _ip("netns", "add", name)
        self._made.append(name)
        _ip("-n", name, "link", "set", "lo", "up")

    def _host(self, h: str) -> None:
        ns, inner, outer = self.ns[h], f"e9{self.tag}{h}a", f"e9{self.tag}{h}b"
        self._netns(ns)
        _ip("link", "add", inner, "type", "veth", "peer", "name", outer)
        _ip("link", "set", inner, "netns", ns)
        _ip("link", "set", outer, "netns", self.switch)
        _ip("-n", ns, "link", "set", inner, "name", "eth0")
        _ip("-n", ns, "addr", "add", f"{self.addr[h]}/24", "dev", "eth0")
        _ip("-n", ns, "link", "set", "eth0", "up")
        _ip("-n", self.switch, "link", "set", outer, "master", "br0")
        _ip("-n", self.switch, "link", "set", outer, "up")

    def link(self, h: str, up: bool) -> None:
        """Cut (or restore) a host's only link."""
        _ip("-n", self.ns[h], "link", "set", "eth0", "up" if up else "down")

    def run(self, h: str, argv: list[str], **kw: Any) -> subprocess.CompletedProcess[str]:
        return subprocess.run(["ip", "netns", "exec", self.ns[h], *argv], capture_output=True,
                              text=True, env=_env(), **kw)

    def start(self, h: str, argv: list[str], log: Path) -> subprocess.Popen[str]:
        with open(log, "w") as sink:
            return subprocess.Popen(["ip", "netns", "exec", self.ns[h], *argv], stdout=sink,
                                    stderr=subprocess.STDOUT, text=True, env=_env(),
                                    start_new_session=True)

    def capture(self, path: Path) -> subprocess.Popen[bytes]:
        """tcpdump of everything crossing the bridge, whole packets, into ``path``."""
        return subprocess.Popen(["ip", "netns", "exec", self.switch, "tcpdump", "-i", "br0",
                                 "-s", "0", "-U", "-w", str(path)],
                                stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL,
                                start_new_session=True)

    def close(self) -> None:
        for name in reversed(self._made):
            for pid in subprocess.run(["ip", "netns", "pids", name], capture_output=True,
                                      text=True).stdout.split():
                with contextlib.suppress(ProcessLookupError, ValueError):
                    os.kill(int(pid), signal.SIGKILL)  # only processes inside our namespaces
            subprocess.run(["ip", "netns", "del", name], capture_output=True)
        self._made.clear()


def _env() -> dict[str, str]:
    env = dict(os.environ)
    env["PYTHONPATH"] = str(Path(__file__).resolve().parents[2])
    env.pop("COLUMNS", None)
    return env
