"""The coordinator's door for requests: bounded work per peer (docs/limits.md, "Per peer").

zenoh hands each query to a callback on one of its threads; the callback asks ``Door.admit``
before the query joins the coordinator's inbox. A request is turned away (dropped unanswered:
the flooder waits out its own timeout) when its identity is over its rate (a token bucket of
requests and one of bytes), when the identity already has too many requests or bytes queued,
or when the inbox as a whole is full. So a flood costs the flooder: the queue, and with it the
coordinator's memory, stays bounded, and honest identities' requests still get in.
"""

from __future__ import annotations

import threading
import time
from collections import Counter
from dataclasses import dataclass, field

from ens3.common import limits as L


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
    refused: Counter[str] = field(default_factory=Counter)  # reason → count
    _lock: threading.Lock = field(default_factory=threading.Lock)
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
            self._count -= 1
            self._bytes -= size

    def _why(self, identity: str, size: int, now: float) -> str | None:
        if self._count >= self.messages or self._bytes + size > self.total_bytes:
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
