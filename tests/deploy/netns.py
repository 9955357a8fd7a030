"""Real Linux network namespaces for the deployment tests: hosts on one bridge, or on two
subnets with a router namespace between them.

Each host is a namespace with one veth (``eth0``) into a switch namespace holding the bridge
``br0``, so a capture on ``br0`` sees every packet between hosts. Addresses come from
198.18.0.0/24 (reserved for network tests, RFC 2544) and exist only inside these namespaces.
With ``far`` hosts, those sit on a second bridge ``br1`` (198.18.1.0/24) and reach the first
subnet only through the namespace ``router`` (198.18.0.254 / 198.18.1.254, forwarding on).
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
FAR = "198.18.1"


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

    def __init__(self, hosts: dict[str, int], far: dict[str, int] | None = None):
        far = far or {}
        self.tag = secrets.token_hex(2)
        self.switch = f"e9{self.tag}-sw"
        self.ns = {h: f"e9{self.tag}-{h}" for h in [*hosts, *far]}
        self.addr = {h: f"{SUBNET}.{n}" for h, n in hosts.items()}
        self.addr.update({h: f"{FAR}.{n}" for h, n in far.items()})
        self._made: list[str] = []
        self._gateway: dict[str, str] = {}
        try:
            self._netns(self.switch)
            for br in ("br0", "br1") if far else ("br0",):
                _ip("-n", self.switch, "link", "add", br, "type", "bridge")
                _ip("-n", self.switch, "link", "set", br, "up")
            if far:
                self._router()
            for h in hosts:
                self._host(h, "br0", f"{SUBNET}.254" if far else None)
            for h in far:
                self._host(h, "br1", f"{FAR}.254")
        except BaseException:
            self.close()
            raise

    def _router(self) -> None:
        """The namespace ``router``: one leg on each bridge, forwarding between them."""
        self.ns["router"] = ns = f"e9{self.tag}-router"
        self._netns(ns)
        for i, (br, net) in enumerate((("br0", SUBNET), ("br1", FAR))):
            self._veth(ns, f"eth{i}", br, f"{net}.254")
        out = subprocess.run(["ip", "netns", "exec", ns, "sysctl", "-qw",
                              "net.ipv4.ip_forward=1"], capture_output=True, text=True)
        if out.returncode != 0:
            raise RuntimeError(f"router: cannot turn on forwarding: {out.stderr.strip()}")

    def _netns(self, name: str) -> None:
        _ip("netns", "add", name)
        self._made.append(name)
        _ip("-n", name, "link", "set", "lo", "up")

    def _host(self, h: str, bridge: str, gateway: str | None) -> None:
        self._netns(self.ns[h])
        self._veth(self.ns[h], "eth0", bridge, self.addr[h])
        if gateway:
            self._gateway[h] = gateway
            _ip("-n", self.ns[h], "route", "add", "default", "via", gateway)

    def _veth(self, ns: str, name: str, bridge: str, addr: str) -> None:
        """A link ``name`` in ``ns`` with ``addr``/24, its other end on ``bridge``."""
        stem = f"e9{self.tag}{ns[-4:]}{name[-1]}"[-13:]
        inner, outer = f"{stem}a", f"{stem}b"
        _ip("link", "add", inner, "type", "veth", "peer", "name", outer)
        _ip("link", "set", inner, "netns", ns)
        _ip("link", "set", outer, "netns", self.switch)
        _ip("-n", ns, "link", "set", inner, "name", name)
        _ip("-n", ns, "addr", "add", f"{addr}/24", "dev", name)
        _ip("-n", ns, "link", "set", name, "up")
        _ip("-n", self.switch, "link", "set", outer, "master", bridge)
        _ip("-n", self.switch, "link", "set", outer, "up")

    def link(self, h: str, up: bool) -> None:
        """Cut (or restore) a host's only link (and its default route, which the kernel drops
        with the link)."""
        _ip("-n", self.ns[h], "link", "set", "eth0", "up" if up else "down")
        if up and h in self._gateway:
            _ip("-n", self.ns[h], "route", "replace", "default", "via", self._gateway[h])

    def run(self, h: str, argv: list[str], **kw: Any) -> subprocess.CompletedProcess[str]:
        return subprocess.run(["ip", "netns", "exec", self.ns[h], *argv], capture_output=True,
                              text=True, env=_env(), **kw)

    def start(self, h: str, argv: list[str], log: Path) -> subprocess.Popen[str]:
        with open(log, "w") as sink:
            return subprocess.Popen(["ip", "netns", "exec", self.ns[h], *argv], stdout=sink,
                                    stderr=subprocess.STDOUT, text=True, env=_env(),
                                    start_new_session=True)

    def capture(self, path: Path, bridge: str = "br0") -> subprocess.Popen[bytes]:
        """tcpdump of everything crossing a bridge, whole packets, into ``path``."""
        return subprocess.Popen(["ip", "netns", "exec", self.switch, "tcpdump", "-i", bridge,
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
