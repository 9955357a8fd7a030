"""The generation manifest (issue 36, item 1): content-addressed, typed, resolved into the spec a
worker runs exactly as the inline job of today would have been."""

from __future__ import annotations

import json

import pytest

from ens3.common.errors import Ens3Error
from ens3.common.manifest import Manifest, ManifestJob, inline_payload, parse_manifest, resolve
from ens3.common.messages import JobSpec
from ens3.common.network import Genome
from ens3.common.robot import RobotConfig
from ens3.common.task import TaskConfig
from ens3.common.world import load_world


def _manifest(steps: int = 300) -> Manifest:
    worlds = [load_world("simple"), load_world("challenging")]
    return Manifest(worlds=worlds, robot=RobotConfig(), task=TaskConfig(steps=steps), steps=steps)


def test_digest_is_of_the_content_not_of_its_spelling() -> None:
    """The hash names the content: the same manifest parsed from JSON with its keys in
    another order hashes the same; one field changed (the steps) hashes otherwise."""
    m = _manifest()
    shuffled = json.dumps(dict(reversed(list(m.model_dump(mode="json").items()))))
    assert Manifest.model_validate_json(shuffled).digest() == m.digest()
    assert _manifest(steps=301).digest() != m.digest()
    assert len(m.digest()) == 64


def test_resolve_gives_the_inline_spec_of_today() -> None:
    """A job resolved against its manifest is the very JobSpec the whole-payload job gave
    (world by index, steps from the manifest), so a worker computes the same episode."""
    m, genome = _manifest(), Genome.empty(8, 2)
    job = ManifestJob(manifest=m.digest(), genome=genome, seed=12345, episode=1, world=1)
    inline = JobSpec.model_validate({
        "genome": genome.model_dump(mode="json", exclude_none=True),
        "world": m.worlds[1].model_dump(mode="json"), "robot": m.robot.model_dump(mode="json"),
        "task": m.task.model_dump(mode="json"), "seed": 12345, "steps": 300, "start": None,
        "trace": False})
    assert resolve(m, job) == inline
    # what the producers store today: the same keys as the hand-built payload before manifests
    assert inline_payload(m, job) == inline.model_dump(mode="json", exclude={"criterion"})
    assert list(inline_payload(m, job)) == ["genome", "world", "robot", "task", "seed", "steps",
                                            "start", "trace"]


def test_a_job_of_another_manifest_or_world_is_refused() -> None:
    """resolve refuses, in one line, a job naming another manifest or a world it lacks."""
    m = _manifest()
    other = ManifestJob(manifest="0" * 64, genome=Genome.empty(8, 2), seed=1)
    with pytest.raises(Ens3Error, match="names manifest"):
        resolve(m, other)
    with pytest.raises(Ens3Error, match="names world 5"):
        resolve(m, other.model_copy(update={"manifest": m.digest(), "world": 5}))


def test_a_fetched_manifest_must_hash_to_its_name() -> None:
    """A peer cannot swap a manifest under a job: a body that parses but hashes to another
    name is refused, and so is one that does not parse, each in one line."""
    m = _manifest()
    assert parse_manifest(m.canonical(), m.digest()) == m
    with pytest.raises(Ens3Error, match="does not hash to its name"):
        parse_manifest(_manifest(steps=7).canonical(), m.digest())
    with pytest.raises(Ens3Error, match="bad manifest") as err:
        parse_manifest(b'{"worlds": []}', m.digest())
    assert "\n" not in str(err.value)
