"""The coordinator's door for requests: bounded work per peer (docs/limits.md, "Per peer").

zenoh hands each query to a callback on one of its threads; the callback asks ``Door.admit``
before the query joins the coordinator's inbox. A request is turned away (dropped unanswered:
the flooder waits out its own timeout) when its identity is over its rate (a token bucket of
requests and one of bytes), when the identity already has too many requests or bytes queued,
or when the inbox as a whole is full. So a flood costs the flooder: the queue, and with it the
coordinator's memory, stays bounded, and honest identities' requests still get in.

Every request has a door identity (``door_identity``): a lease or submit its key's, a status
or control query the identity its key ends in (``ens3/<run>/status/<CN>``: with ``ens3
deploy`` credentials only an operator's certificate may ask, and only at its own name) — so
each asker has its own bucket and queue, and a flooder fills only its own. A status or control
query on the bare key (a loopback run without certificates) shares the door ``~status`` or
``~control``. Operators go first: their requests have room of their own in the inbox (a
workers' flood that fills it does not keep them out) and a lane of their own in ``Inbox``,
served before anything else.
"""

from __future__ import annotations

import threading
import time
from collections import Counter, deque
from dataclasses import dataclass, field
from queue import Empty
from typing import Any

from ens3.common import keys
from ens3.common import limits as L

OPERATOR_MESSAGES = 64  # operators' requests queued at once, beside the inbox's bound


def door_identity(kind: str, key: str) -> str | None:
    """Whose request this is: the identity its key names (None if it names none), or the
    shared ``~status``/``~control`` door of a status or control query on the bare key."""
    if kind in keys.QUERIES and len(key.split("/")) == 3:
        return f"~{kind}"
    return keys.identity_of(key)


def first(identity: str) -> bool:
    """An operator's request: served before the others, with room of its own."""
    return keys.role_of(identity) == "operator"


class Inbox:
    """The admitted requests, ``(kind, identity, size, item)``, in two lanes: an operator's
    first (``first``), then the rest in arrival order. The calls of ``queue.SimpleQueue``."""

    def __init__(self) -> None:
        self._ready = threading.Condition(threading.Lock())
        self._lanes: tuple[deque[Any], deque[Any]] = (deque(), deque())

    def put(self, item: tuple[str, str, int, Any]) -> None:
        with self._ready:
            self._lanes[0 if first(item[1]) else 1].append(item)
            self._ready.notify()

    def get(self, block: bool = True, timeout: float | None = None) -> Any:
        with self._ready:
            if block and not self._ready.wait_for(lambda: any(self._lanes), timeout):
                raise Empty
            for lane in self._lanes:
                if lane:
                    return lane.popleft()
            raise Empty

    def get_nowait(self) -> Any:
        return self.get(block=False)


@dataclass
class _Bucket:
    level: float
    stamp: float

    def take(self, amount: float, rate: float, burst: float, now: float) -> bool:
        self.level = min(burst, self.level + (now - self.stamp) * rate)
        self.stamp = now
        if amount > self.level:
            return False
        self.level -= amount
        return True


@dataclass
class Door:
    messages: int = L.INBOX_MESSAGES
    total_bytes: int = L.INBOX_BYTES
    peer_messages: int = L.PEER_MESSAGES
    peer_bytes: int = L.PEER_BYTES
    rate: float = L.PEER_RATE
    burst: float = L.PEER_BURST
    bytes_rate: float = L.PEER_BYTES_RATE
    bytes_burst: float = L.PEER_BYTES_BURST
    operator_messages: int = OPERATOR_MESSAGES
    refused: Counter[str] = field(default_factory=Counter)  # reason → count
    _lock: threading.Lock = field(default_factory=threading.Lock)
    _first: int = 0  # operators' requests queued (not counted in _count)
    _queued: Counter[str] = field(default_factory=Counter)
    _queued_bytes: Counter[str] = field(default_factory=Counter)
    _count: int = 0
    _bytes: int = 0
    _buckets: dict[str, tuple[_Bucket, _Bucket]] = field(default_factory=dict)

    def admit(self, identity: str, size: int, now: float | None = None) -> str | None:
        """Why this request of ``size`` bytes is turned away, or None (then call ``done``
        once it has been handled)."""
        now = time.monotonic() if now is None else now
        with self._lock:
            why = self._why(identity, size, now)
            if why is None:
                self._queued[identity] += 1
                self._queued_bytes[identity] += size
                if first(identity):
                    self._first += 1
                else:
                    self._count += 1
                    self._bytes += size
            else:
                self.refused[why] += 1
            return why

    def done(self, identity: str, size: int) -> None:
        with self._lock:
            self._queued[identity] -= 1
            self._queued_bytes[identity] -= size
            if self._queued[identity] <= 0:
                del self._queued[identity], self._queued_bytes[identity]
            if first(identity):
                self._first -= 1
            else:
                self._count -= 1
                self._bytes -= size

    def _why(self, identity: str, size: int, now: float) -> str | None:
        if first(identity):
            if self._first >= self.operator_messages:
                return "inbox_full"
        elif self._count >= self.messages or self._bytes + size > self.total_bytes:
            return "inbox_full"
        if (self._queued[identity] >= self.peer_messages
                or self._queued_bytes[identity] + size > self.peer_bytes):
            return "peer_queue_full"
        if identity not in self._buckets:
            if len(self._buckets) >= 100_000:  # a Sybil of made-up identities: start over
                self._buckets.clear()
            self._buckets[identity] = (_Bucket(self.burst, now), _Bucket(self.bytes_burst, now))
        count, volume = self._buckets[identity]
        if not count.take(1, self.rate, self.burst, now):
            return "rate_limited"
        if not volume.take(size, self.bytes_rate, self.bytes_burst, now):
            return "rate_limited"
        return None
