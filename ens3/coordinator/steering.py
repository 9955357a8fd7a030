"""Live parameter changes (``ens3 set KEY=VALUE``): validated in full before anything applies.

Keys: ``variation.<field>``, ``selection.<field>``, ``task.<field>`` (cost terms, episodes,
steps, k1..k8; a stage that sets a weight overrides it while it lasts), ``generations`` and
``stage``. Values are JSON (``0.2``, ``[-0.3, 0.3]``) or bare words.
"""

from __future__ import annotations

import json
from typing import Any

from pydantic import BaseModel, ValidationError

from ens3.common import limits as L
from ens3.common.errors import Ens3Error, describe
from ens3.common.params import SelectionParams, VariationParams
from ens3.common.task import TaskConfig

SECTIONS: dict[str, type[BaseModel]] = {
    "variation": VariationParams,
    "selection": SelectionParams,
    "task": TaskConfig,
}
FIXED_TASK_FIELDS = {"kind"}  # the task itself cannot change under a running population
Change = tuple[str, Any, Any]


def parse_assignments(items: list[str]) -> dict[str, str]:
    """``["a.b=1", …]`` → ``{"a.b": "1"}``; a malformed item is a clear error."""
    out = {}
    for item in items:
        key, sep, value = item.partition("=")
        if not sep or not key.strip():
            raise Ens3Error(f"{item!r}: expected KEY=VALUE")
        out[key.strip()] = value.strip()
    return out


def apply_changes(
    params: dict[str, Any], changes: dict[str, str], stages: int
) -> tuple[dict[str, Any], list[Change]]:
    """New parameters and the list of (key, old, new); raises Ens3Error naming a bad key/value."""
    if len(changes) > L.MAX_CHANGES:
        raise Ens3Error(f"{len(changes)} changes at once; at most {L.MAX_CHANGES}")
    new = json.loads(json.dumps(params))  # a deep copy: the old dict is never touched
    applied: list[Change] = []
    for key, raw in changes.items():
        if len(raw) > L.MAX_TEXT:
            raise Ens3Error(f"{key}: value of {len(raw)} characters is too long")
        value = _value(key, raw)
        section, _, field = key.partition(".")
        if section in SECTIONS and field:
            old = _set_field(new, section, field, value, key)
        elif key == "generations" and not field:
            old = new["generations"]
            new["generations"] = _int_in(key, value, 1, L.MAX_GENERATIONS)
        elif key == "stage" and not field:
            old = new.get("stage")
            new["stage"] = _int_in(key, value, 0, stages - 1)
        else:
            raise Ens3Error(f"{key}: unknown parameter (try variation.*, selection.*, task.*, "
                            "generations, stage)")
        applied.append((key, old, _get(new, key)))
    return new, applied


def _set_field(params: dict[str, Any], section: str, field: str, value: Any, key: str) -> Any:
    model = SECTIONS[section]
    if field not in model.model_fields or (section == "task" and field in FIXED_TASK_FIELDS):
        raise Ens3Error(f"{key}: unknown or fixed parameter")
    old = params[section][field]
    try:
        checked = model.model_validate({**params[section], field: value})
    except ValidationError as exc:
        raise Ens3Error(f"{key}={value!r}: {describe(exc)}") from None
    dumped = checked.model_dump(mode="json")
    # What is stored is the JSON dump: check that it reads back as the value validated, so
    # nothing (a NaN turning into null, say) changes on the way into the DB.
    if model.model_validate(json.loads(json.dumps(dumped, allow_nan=False))) != checked:
        raise Ens3Error(f"{key}={value!r}: does not survive storage as JSON")
    params[section] = dumped
    return old


def _get(params: dict[str, Any], key: str) -> Any:
    section, _, field = key.partition(".")
    return params[section][field] if field else params.get(section)


def _value(key: str, raw: str) -> Any:
    try:
        return json.loads(raw, parse_constant=_not_finite)
    except json.JSONDecodeError:
        return raw
    except _NotFinite:
        raise Ens3Error(f"{key}={raw}: not a finite number") from None
    except RecursionError:
        raise Ens3Error(f"{key}: value nested too deeply") from None


class _NotFinite(ValueError):
    pass


def _not_finite(name: str) -> Any:
    raise _NotFinite(name)


def _int_in(key: str, value: Any, lo: int, hi: int) -> int:
    if not isinstance(value, int) or isinstance(value, bool) or not lo <= value <= hi:
        raise Ens3Error(f"{key}={value!r}: expected an integer in {lo}..{hi}")
    return value
