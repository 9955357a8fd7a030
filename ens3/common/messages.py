"""Wire messages between coordinator and workers (zenoh payloads are these models as JSON).

Every message carries ``schema``; a peer speaking another version is refused with a clear error.
Every number and size is bounded here (``common.limits``), so whatever a peer sends, nothing
past ``decode`` sees an integer SQLite cannot store, a NaN, or a payload of 30 MB.
"""

from __future__ import annotations

from typing import Annotated, Any, Literal, TypeVar

from pydantic import BaseModel, ConfigDict, Field, ValidationError, model_validator

from ens3.common import limits as L
from ens3.common.errors import Ens3Error, describe

SCHEMA: Literal[1] = 1
Target = Literal["sim", "robot"]
Id = Annotated[int, Field(ge=0, le=L.MAX_ID)]
Name = Annotated[str, Field(min_length=1, max_length=200)]
Token = Annotated[str, Field(max_length=64)]
# A worker's identity: printable and bounded, one zenoh key chunk (``keys.IDENTITY``).
Identity = Annotated[str, Field(min_length=1, max_length=128,
                                pattern=r"^[A-Za-z0-9][A-Za-z0-9._-]{0,127}$")]


# Jobs a sim worker leases and runs as one lockstep batch, chosen by measurement
# (bench/batch_speed.py: throughput per core levels off between 32 and 128 episodes); the
# coordinator's fair share cuts a lease down when a generation has fewer jobs per worker.
DEFAULT_BATCH = 64
# The job contract's version, apart from the message ``schema``: what a lease's jobs mean. A
# coordinator refuses a worker of another protocol and a worker a lease reply of another, each
# in one line. A peer that sends none speaks 1 (the protocol before it was named): so an old
# peer stays refused once the contract changes (issue 36: a manifest per generation makes 2).
PROTOCOL = 1
Protocol = Annotated[int, Field(ge=0, le=1_000_000)]


def protocol_problem(theirs: int, who: str, ours: str) -> str | None:
    """One line naming the mismatch, or None if ``theirs`` is this release's protocol."""
    if theirs == PROTOCOL:
        return None
    return (f"{who} speaks job protocol {theirs}, {ours} {PROTOCOL}: run the same ens3 "
            "release on both")

class Message(BaseModel):
    model_config = ConfigDict(extra="forbid", allow_inf_nan=False)
    schema_version: Literal[1] = Field(SCHEMA, alias="schema")


class JobSpec(BaseModel):
    """All a stateless worker needs for one episode. Sizes are checked before the worker
    parses the genome and world in full (a job of 1.5 M neurons or 10**9 steps is refused)."""

    model_config = ConfigDict(extra="forbid", allow_inf_nan=False)
    genome: dict[str, Any]
    world: dict[str, Any]
    robot: dict[str, Any]
    task: dict[str, Any]
    seed: Id
    steps: int = Field(ge=1, le=L.MAX_STEPS)
    start: tuple[float, float, float] | None = None  # x mm, y mm, theta degrees
    trace: bool = False
    # A champion job (ens3/coordinator/champion.py): judge the episode by this suite criterion
    # (ens3.common.suite) and return 1.0 (success) or 0.0 as its fitness.
    criterion: dict[str, Any] | None = Field(None, max_length=16)

    @model_validator(mode="after")
    def _sizes(self) -> JobSpec:
        g, w = self.genome, self.world
        shapes = [w.get(k) for k in ("walls", "boxes", "cylinders", "lights", "starts")]
        n_shapes = sum(len(s) for s in shapes if isinstance(s, list))
        problem = (L.count_over(g.get("neurons"), L.MAX_NEURONS, "genome.neurons")
                   or L.count_over(g.get("synapses"), L.MAX_SYNAPSES, "genome.synapses")
                   or (f"world: {n_shapes} shapes, at most {L.MAX_SHAPES} allowed"
                       if n_shapes > L.MAX_SHAPES else None))
        if problem:
            raise ValueError(problem)
        return self


class Announce(Message):
    run: Name
    pending: int = Field(ge=0, le=L.MAX_ID)


class LeaseRequest(Message):
    """``worker_id`` must be the identity of the key the request came on; ``kind`` and
    ``capabilities`` are kept for old workers and ignored: the identity's role decides
    (``keys.target_of``). ``sim_version``: a coordinator leases sim jobs only to workers of
    its own simulator (``limits.sim_version``), whose episodes give the same lineage.
    ``request``: the worker's name for this request; ``abandoned``: its earlier requests whose
    reply it stopped waiting for — the coordinator gives back what it leased on them (a reply
    nobody collects must not hold a generation until its leases lapse)."""

    worker_id: Identity
    host: str = Field("", max_length=200, pattern=r"^[ -~]*$")
    kind: Target = "sim"
    capabilities: list[Target] = Field(["sim"], max_length=2)
    max_jobs: int = Field(DEFAULT_BATCH, ge=1, le=1024)
    sim_version: str = Field("", max_length=200, pattern=r"^[ -~]*$")
    request: str = Field("", max_length=32, pattern=r"^[0-9a-f]*$")
    abandoned: list[Annotated[str, Field(max_length=32, pattern=r"^[0-9a-f]+$")]] = Field(
        [], max_length=16)
    protocol: Protocol = 1  # absent: 1 (see ``PROTOCOL``)


class LeasedJob(BaseModel):
    model_config = ConfigDict(extra="forbid", allow_inf_nan=False)
    job_id: Id
    deadline: float
    target: Target = "sim"
    spec: JobSpec
    token: Token = ""  # the lease's secret: a result is taken only with it (docs/design.md §5)


class LeaseReply(Message):
    """A lease's jobs. A worker refuses the reply of a coordinator of another protocol (in
    ``decode``: one line), whose jobs it would misread."""

    run: Name
    jobs: list[LeasedJob] = Field(max_length=1024)
    protocol: Protocol = 1  # absent: 1 (see ``PROTOCOL``)

    @model_validator(mode="after")
    def _same_protocol(self) -> LeaseReply:
        problem = protocol_problem(self.protocol, "the coordinator", "this worker")
        if problem:
            raise ValueError(problem)
        return self


class Result(BaseModel):
    """One job's outcome. ``error`` set means the worker could not evaluate it. ``token``
    echoes the lease's: without the token of the job's current lease a result is refused."""

    model_config = ConfigDict(extra="forbid", allow_inf_nan=False)
    job_id: Id
    fitness: float = 0.0
    steps: int = Field(0, ge=0, le=L.MAX_STEPS)
    bumped: bool = False
    duration_s: float = Field(0.0, ge=0, le=1e7)
    target: Target = "sim"
    error: str | None = Field(None, max_length=L.MAX_TEXT)
    trace: dict[str, Any] | None = None
    token: Token = ""


class SubmitRequest(Message):
    worker_id: Identity
    results: list[Result] = Field(min_length=1, max_length=1024)


class SubmitReply(Message):
    outcomes: list[str] = Field(max_length=1024)


class TransferRequest(BaseModel):
    """Test an individual on the robot: queue ``episodes`` robot jobs for it."""

    model_config = ConfigDict(extra="forbid")
    number: Id
    episodes: int = Field(1, ge=1, le=L.MAX_EPISODES)


class ControlRequest(Message):
    """Parameter changes (``ens3 set``) or a transfer test (``ens3 transfer``)."""

    changes: dict[str, Annotated[str, Field(max_length=L.MAX_TEXT)]] = Field(
        {}, max_length=L.MAX_CHANGES)
    transfer: TransferRequest | None = None


class ControlReply(Message):
    ok: bool
    error: str | None = None
    generation: int | None = None  # the generation the change takes effect
    applied: dict[str, Any] = {}
    jobs: list[int] = []  # robot jobs queued by a transfer request


M = TypeVar("M", bound=BaseModel)


def decode(model: type[M], payload: bytes | str) -> M:
    """Parse a payload; any problem becomes one line naming the field. A payload over
    ``MAX_MESSAGE_BYTES`` is refused before parsing (zenoh's own cap is the same)."""
    if len(payload) > L.MAX_MESSAGE_BYTES:
        raise Ens3Error(f"bad {model.__name__}: {len(payload)} bytes, at most "
                        f"{L.MAX_MESSAGE_BYTES} allowed")
    try:
        return model.model_validate_json(payload)
    except ValidationError as exc:
        raise Ens3Error(f"bad {model.__name__}: {describe(exc)}") from None


def encode(message: BaseModel) -> bytes:
    return message.model_dump_json(by_alias=True).encode()


def submit_header(results: list[Result]) -> bytes:
    """The zenoh attachment of a submit: its ``job_id:token`` pairs, so the coordinator can
    check the tokens before it parses a body of up to 8 MiB (docs/limits.md)."""
    return ",".join(f"{r.job_id}:{r.token}" for r in results).encode()


def read_header(attachment: bytes | None) -> dict[int, str]:
    """job id → token from a submit's attachment; an Ens3Error if it is absent or malformed."""
    if not attachment:
        raise Ens3Error("bad SubmitRequest: no job_id:token header (the zenoh attachment)")
    if len(attachment) > L.MAX_HEADER_BYTES:
        raise Ens3Error(f"bad SubmitRequest: header of {len(attachment)} bytes, at most "
                        f"{L.MAX_HEADER_BYTES} allowed")
    out: dict[int, str] = {}
    try:
        for pair in attachment.decode("ascii").split(","):
            job, token = pair.split(":")
            if not job.isdigit() or len(job) > 19 or len(token) > 64 or (token and not token.isalnum()):
                raise ValueError(pair)
            out[int(job)] = token
    except (UnicodeDecodeError, ValueError):
        raise Ens3Error("bad SubmitRequest: the header is not job_id:token,…") from None
    return out
