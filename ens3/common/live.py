"""The parameters of a run that ``ens3 set`` may change while it goes on.

One frozen value, read again at every generation: the loop hands it to the strategy's ``ask``
and the steering code validates changes against it. It lives on the ground floor so that the
loop, the strategies and steering all see it and none of them imports another.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

from ens3.common.experiment import Experiment
from ens3.common.params import SelectionParams, VariationParams
from ens3.common.task import TaskConfig


@dataclass(frozen=True)
class LiveParams:
    """What ``ens3 set`` may change while a run goes on; read again at every generation."""

    variation: VariationParams
    selection: SelectionParams
    task: TaskConfig
    generations: int
    stage: int | None = None  # a requested stage for the next generation

    @classmethod
    def from_dict(cls, d: dict[str, Any]) -> LiveParams:
        return cls(
            variation=VariationParams.model_validate(d["variation"]),
            selection=SelectionParams.model_validate(d["selection"]),
            task=TaskConfig.model_validate(d["task"]),
            generations=int(d["generations"]),
            stage=d.get("stage"),
        )

    def to_dict(self) -> dict[str, Any]:
        return {
            "variation": self.variation.model_dump(mode="json"),
            "selection": self.selection.model_dump(mode="json"),
            "task": self.task.model_dump(mode="json"),
            "generations": self.generations,
            "stage": self.stage,
        }

    @classmethod
    def initial(cls, exp: Experiment, generations: int | None = None) -> LiveParams:
        return cls(exp.variation, exp.selection, exp.task, generations or exp.generations)
