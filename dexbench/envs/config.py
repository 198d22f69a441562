"""Environment configuration: a small frozen dataclass, apart from any training hyperparameters."""

from __future__ import annotations

import dataclasses
import math
from collections.abc import Mapping
from dataclasses import dataclass
from typing import Any, Literal

CollisionMode = Literal["coacd", "convex_hull"]
RewardType = Literal["sparse", "dense"]


@dataclass(frozen=True)
class RotateConfig:
    """Task parameters of ``DexRotate`` (defaults: the paper's / original code's ``-rotate-v1``).

    Attributes:
        n_substeps: physics steps (0.002 s each) per action: 20 gives 25 Hz control.
        success_threshold: rotation angle (rad) under which the object counts as at the goal.
        position_noise: std (m) of the Gaussian noise added per axis to the object's spawn position.
        init_yaw_range: range (rad) of the object's initial yaw, sampled uniformly.
        goal_yaw_range: range (rad) of the goal yaw, sampled uniformly and independently.
        settle_steps: zero-action control steps run at reset to let the object settle on the hand.
        max_reset_attempts: resets tried (each with fresh samples) before an error is raised.
        spawn_clearance: gap (m) left between the palm surface and the object's lowest point at spawn.
        max_penetration: deepest hand-object penetration (m) accepted at spawn; deeper lifts the object.
        drop_height: an object whose centre of mass is below this world z (m) has dropped off the hand.
    """

    n_substeps: int = 20
    success_threshold: float = 0.1
    position_noise: float = 0.005
    init_yaw_range: tuple[float, float] = (-math.pi, math.pi)
    goal_yaw_range: tuple[float, float] = (-math.pi, math.pi)
    settle_steps: int = 10
    max_reset_attempts: int = 20
    spawn_clearance: float = 0.005
    max_penetration: float = 0.001
    drop_height: float = 0.1

    def __post_init__(self) -> None:
        if self.n_substeps < 1 or self.settle_steps < 0 or self.max_reset_attempts < 1:
            raise ValueError(f"invalid RotateConfig counts: {self}")
        for field in ("init_yaw_range", "goal_yaw_range"):
            lo, hi = getattr(self, field)
            if not lo <= hi:
                raise ValueError(f"RotateConfig.{field} must be (low, high) with low <= high, got {(lo, hi)}")
            object.__setattr__(self, field, (float(lo), float(hi)))

    @classmethod
    def from_value(cls, value: RotateConfig | Mapping[str, Any] | None) -> RotateConfig:
        """A config from ``None`` (defaults), a config, or a plain dict of overrides (JSON-friendly)."""
        if value is None:
            return cls()
        if isinstance(value, cls):
            return value
        names = {f.name for f in dataclasses.fields(cls)}
        unknown = sorted(set(value) - names)
        if unknown:
            raise TypeError(f"unknown RotateConfig field(s) {unknown}; valid fields: {sorted(names)}")
        return cls(**{k: tuple(v) if isinstance(v, list) else v for k, v in value.items()})

    def to_dict(self) -> dict[str, Any]:
        """Plain JSON-friendly dict of every field."""
        return {k: list(v) if isinstance(v, tuple) else v for k, v in dataclasses.asdict(self).items()}
