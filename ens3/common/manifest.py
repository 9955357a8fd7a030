"""The generation manifest: what every job of a generation shares, sent once and named by its hash.

Issue 36, item 1. A job today carries its genome *and* the whole world, robot and task: ~2,450 B
an evaluation on the wire. What a generation's jobs share (their worlds, the robot, the task, the
step count, the trace flag, a champion criterion) is one :class:`Manifest`, content-addressed by
the sha256 of its canonical JSON (:meth:`Manifest.digest`); a :class:`ManifestJob` is what differs
(the genome, the episode's seed and index, which of the manifest's worlds) and the manifest's hash.
A peer that holds the manifest checks the hash it fetched against the name it asked for, so a
manifest cannot be swapped under a job. ``steps`` lives here only: one source of truth.

Jobs of this form are protocol 2 (``messages.PROTOCOL``), once the coordinator sends them.
Pure: no I/O. The zenoh key a worker fetches a manifest on is ``keys.manifest``.
"""

from __future__ import annotations

import hashlib
import json
from functools import cached_property
from typing import Annotated

from pydantic import BaseModel, ConfigDict, Field, TypeAdapter

from ens3.common import limits as L
from ens3.common.errors import Ens3Error
from ens3.common.messages import JobSpec
from ens3.common.network import Genome
from ens3.common.robot import RobotConfig
from ens3.common.suite import Criterion
from ens3.common.task import TaskConfig
from ens3.common.world import World

MAX_WORLDS = 256  # worlds of one manifest: a stage's worlds × a champion's episodes fit
Digest = Annotated[str, Field(pattern=r"^[0-9a-f]{64}$")]
_CRITERION: TypeAdapter[Criterion] = TypeAdapter(Criterion)


class Manifest(BaseModel):
    """What a generation's jobs share. Typed: a manifest that parses is one a worker can run
    (``World`` and ``Genome`` count their shapes and neurons before parsing them)."""

    model_config = ConfigDict(extra="forbid", allow_inf_nan=False, frozen=True)
    worlds: list[World] = Field(min_length=1, max_length=MAX_WORLDS)
    robot: RobotConfig
    task: TaskConfig
    steps: int = Field(ge=1, le=L.MAX_STEPS)
    trace: bool = False
    # A champion job (ens3/coordinator/champion.py): success against this criterion is its fitness.
    criterion: Criterion | None = None

    def canonical(self) -> bytes:
        """The manifest as canonical JSON (sorted keys, no spaces): what its hash is of."""
        return json.dumps(self.model_dump(mode="json"), sort_keys=True,
                          separators=(",", ":"), allow_nan=False).encode()

    @cached_property
    def _digest(self) -> str:  # frozen: worked out once per manifest, not once per job
        return hashlib.sha256(self.canonical()).hexdigest()

    def digest(self) -> str:
        return self._digest


class ManifestJob(BaseModel):
    """One episode of a generation: the genome, the episode's seed and index, which of the
    manifest's worlds it runs in, and the manifest's hash."""

    model_config = ConfigDict(extra="forbid", allow_inf_nan=False)
    manifest: Digest
    genome: Genome
    seed: Annotated[int, Field(ge=0, le=L.MAX_ID)]
    episode: Annotated[int, Field(ge=0, le=L.MAX_ID)] = 0
    world: int = Field(0, ge=0, lt=MAX_WORLDS)
    start: tuple[float, float, float] | None = None  # x mm, y mm, theta degrees


def parse_manifest(body: bytes | str, expected: str) -> Manifest:
    """A fetched manifest, refused in one line unless it parses and hashes to ``expected``."""
    if len(body) > L.MAX_MESSAGE_BYTES:
        raise Ens3Error(f"bad manifest: {len(body)} bytes, at most {L.MAX_MESSAGE_BYTES} allowed")
    try:
        manifest = Manifest.model_validate_json(body)
    except ValueError as exc:
        raise Ens3Error(f"bad manifest {expected[:12]}: {str(exc).splitlines()[0]}") from None
    if manifest.digest() != expected:
        raise Ens3Error(f"manifest {expected[:12]} does not hash to its name "
                        f"(got {manifest.digest()[:12]})")
    return manifest


def resolve(manifest: Manifest, job: ManifestJob) -> JobSpec:
    """The worker's whole view of one episode: the job with its manifest's shared parts."""
    if job.manifest != manifest.digest():
        raise Ens3Error(f"job names manifest {job.manifest[:12]}, not {manifest.digest()[:12]}")
    if job.world >= len(manifest.worlds):
        raise Ens3Error(f"job names world {job.world}; its manifest has {len(manifest.worlds)}")
    criterion = (None if manifest.criterion is None
                 else _CRITERION.dump_python(manifest.criterion, mode="json"))
    return JobSpec(genome=job.genome.model_dump(mode="json", exclude_none=True),
                   world=manifest.worlds[job.world].model_dump(mode="json"),
                   robot=manifest.robot.model_dump(mode="json"),
                   task=manifest.task.model_dump(mode="json"), seed=job.seed,
                   steps=manifest.steps, start=job.start, trace=manifest.trace,
                   criterion=criterion)


def inline_payload(manifest: Manifest, job: ManifestJob) -> dict[str, object]:
    """The job as protocol 1 stores and sends it: the whole spec (``criterion`` only for a
    champion job, as before). The producers build every job as a manifest and a ManifestJob,
    so the shared parts have one source, whichever form goes on the wire."""
    spec = resolve(manifest, job)
    return spec.model_dump(mode="json", exclude=None if spec.criterion else {"criterion"})
