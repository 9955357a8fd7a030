"""Wire messages between coordinator and workers (zenoh payloads are these models as JSON).

Every message carries ``schema``; a peer speaking another version is refused with a clear error.
"""

from __future__ import annotations

from typing import Any, Literal, TypeVar

from pydantic import BaseModel, ConfigDict, Field, ValidationError

from ens3.common.errors import Ens3Error, describe

SCHEMA: Literal[1] = 1
Target = Literal["sim", "robot"]


# Jobs a sim worker leases and runs as one lockstep batch, chosen by measurement
# (bench/batch_speed.py: throughput per core levels off between 32 and 128 episodes); the
# coordinator's fair share cuts a lease down when a generation has fewer jobs per worker.
DEFAULT_BATCH = 64

class Message(BaseModel):
    model_config = ConfigDict(extra="forbid")
    schema_version: Literal[1] = Field(SCHEMA, alias="schema")


class JobSpec(BaseModel):
    """All a stateless worker needs for one episode."""

    model_config = ConfigDict(extra="forbid")
    genome: dict[str, Any]
    world: dict[str, Any]
    robot: dict[str, Any]
    task: dict[str, Any]
    seed: int
    steps: int
    start: tuple[float, float, float] | None = None  # x mm, y mm, theta degrees
    trace: bool = False


class Announce(Message):
    run: str
    pending: int


class LeaseRequest(Message):
    worker_id: str = Field(min_length=1, max_length=200)
    host: str = ""
    kind: Target = "sim"
    capabilities: list[Target] = ["sim"]
    max_jobs: int = Field(DEFAULT_BATCH, ge=1, le=1024)


class LeasedJob(BaseModel):
    model_config = ConfigDict(extra="forbid")
    job_id: int
    deadline: float
    target: Target = "sim"
    spec: JobSpec


class LeaseReply(Message):
    run: str
    jobs: list[LeasedJob]


class Result(BaseModel):
    """One job's outcome. ``error`` set means the worker could not evaluate it."""

    model_config = ConfigDict(extra="forbid", allow_inf_nan=False)
    job_id: int
    fitness: float = 0.0
    steps: int = Field(0, ge=0)
    bumped: bool = False
    duration_s: float = Field(0.0, ge=0)
    target: Target = "sim"
    error: str | None = None
    trace: dict[str, Any] | None = None


class SubmitRequest(Message):
    worker_id: str = Field(min_length=1, max_length=200)
    results: list[Result] = Field(min_length=1)


class SubmitReply(Message):
    outcomes: list[str]


class TransferRequest(BaseModel):
    """Test an individual on the robot: queue ``episodes`` robot jobs for it."""

    model_config = ConfigDict(extra="forbid")
    number: int = Field(ge=0)
    episodes: int = Field(1, ge=1, le=100)


class ControlRequest(Message):
    """Parameter changes (``ens3 set``) or a transfer test (``ens3 transfer``)."""

    changes: dict[str, str] = {}
    transfer: TransferRequest | None = None


class ControlReply(Message):
    ok: bool
    error: str | None = None
    generation: int | None = None  # the generation the change takes effect
    applied: dict[str, Any] = {}
    jobs: list[int] = []  # robot jobs queued by a transfer request


M = TypeVar("M", bound=BaseModel)


def decode(model: type[M], payload: bytes | str) -> M:
    """Parse a payload; any problem becomes one line naming the field."""
    try:
        return model.model_validate_json(payload)
    except ValidationError as exc:
        raise Ens3Error(f"bad {model.__name__}: {describe(exc)}") from None


def encode(message: BaseModel) -> bytes:
    return message.model_dump_json(by_alias=True).encode()
