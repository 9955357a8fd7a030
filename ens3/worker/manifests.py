"""The worker's manifests: fetched once each, kept by hash in a bounded LRU (issue 36, item 1).

Pure: the fetch is a function given by the adapter (a zenoh query on ``keys.manifest``), so the
cache is tested without a session. A worker of a long campaign meets a new manifest per stage
and champion selection, not per job: a few dozen entries hold every manifest it still needs.
"""

from __future__ import annotations

from collections import OrderedDict
from collections.abc import Callable

from ens3.common.manifest import Manifest, parse_manifest

Fetch = Callable[[str], bytes]  # digest → the manifest's JSON; raises Ens3Error if none came
DEFAULT_ENTRIES = 32


class Manifests:
    """digest → Manifest, each fetched at most once while it stays among the ``entries``
    most recently used; a fetched body that does not hash to its name is refused (Ens3Error)."""

    def __init__(self, fetch: Fetch, entries: int = DEFAULT_ENTRIES) -> None:
        if entries < 1:
            raise ValueError("a manifest cache holds at least one entry")
        self._fetch, self._entries = fetch, entries
        self._held: OrderedDict[str, Manifest] = OrderedDict()
        self.fetches = 0

    def get(self, digest: str) -> Manifest:
        held = self._held.get(digest)
        if held is not None:
            self._held.move_to_end(digest)
            return held
        manifest = parse_manifest(self._fetch(digest), digest)
        self.fetches += 1
        self._held[digest] = manifest
        while len(self._held) > self._entries:
            self._held.popitem(last=False)
        return manifest

    def __len__(self) -> int:
        return len(self._held)
