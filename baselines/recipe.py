"""The one recipe resolver: budget x variant x named deviations gives one training config, env and encoder.

A :class:`Recipe` is what a training run asks for: a budget (:data:`~baselines.configs.BUDGETS`), a variant, its
number of training objects, ``clean`` (the original's quirks off, :data:`~baselines.configs.ORIGINAL_QUIRKS`),
``easy`` (the task's easy preset, on a budget without env settings of its own), field overrides (the flags of
``dexbench train``, a sweep's ``total_env_steps``) and the hand. ``dexbench train``, ``dexbench train encoder``,
a sweep, its dry run and the rates all resolve through it, so the same request gives the same
:class:`TrainConfig`, :class:`~dexbench.env_settings.EnvSettings` and ``EncoderConfig`` wherever it is made; an
invalid combination is refused here, once, with a one-line ``ValueError``.

Order: the budget's config (sized to the run's objects), then ``clean``'s changes, then the overrides (a flag
beats ``--clean``: ``--collision`` on ``paper --clean``).
"""

from __future__ import annotations

import dataclasses
from collections.abc import Mapping
from dataclasses import dataclass, field
from typing import Any

from baselines.configs import BUDGETS, Budget, TrainConfig, variant_spec
from dexbench.env_settings import EnvSettings

_FIELDS = frozenset(f.name for f in dataclasses.fields(TrainConfig))


@dataclass(frozen=True)
class Recipe:
    """One training request (see the module doc); :meth:`config`, :meth:`env` and :meth:`encoder` resolve it."""

    budget: str
    variant: str
    n_objects: int | None = None
    clean: bool = False
    easy: bool = False
    task: str = "rotate"
    overrides: Mapping[str, Any] = field(default_factory=dict)
    hand: str = "shadow"

    def __post_init__(self) -> None:
        if self.budget not in BUDGETS:
            raise ValueError(f"budget must be one of {sorted(BUDGETS)}, got {self.budget!r}")
        variant_spec(self.variant)  # a ValueError naming the variants
        unknown = sorted(set(self.overrides) - _FIELDS)
        if unknown:
            raise ValueError(f"unknown TrainConfig field(s) {unknown}")
        object.__setattr__(self, "overrides", {k: v for k, v in self.overrides.items() if v is not None})
        spec = self.spec
        if spec.track is not None and self.task != "rotate":
            raise ValueError(
                f"--budget {self.budget} trains the {spec.track} track's task, rotate; drop --task {self.task}"
            )
        if self.easy and spec.env is not None:
            plain = ", ".join(n for n, b in BUDGETS.items() if b.env is None)
            raise ValueError(
                f"--easy: budget {self.budget} has its own env settings ({spec.env.describe()}); --easy takes the "
                f"task's easy preset on a budget without them ({plain})"
            )
        if self.easy:
            easy_env(self.task)  # the task has an easy preset
        self.config().check(1 if variant_spec(self.variant).one_object or self.n_objects is None else self.n_objects)

    @property
    def spec(self) -> Budget:
        """The budget."""
        return BUDGETS[self.budget]

    def config(self) -> TrainConfig:
        """The resolved training config."""
        from baselines.train import budget_config

        n = None if variant_spec(self.variant).one_object else self.n_objects
        config = budget_config(self.budget, self.variant, n)
        if self.clean:
            config = self.spec.clean(config)
        config = config.replace(**self.overrides)
        envs = self.overrides.get("num_envs")
        if (
            isinstance(envs, int)
            and envs > 0
            and "rollouts_per_cycle" not in self.overrides
            and config.rollouts_per_cycle % envs
        ):
            config = config.replace(rollouts_per_cycle=envs)  # one pass of the asked envs per cycle
        return config

    def env(self) -> EnvSettings:
        """The training envs' settings: the budget's (or the easy preset) on the config's collision and hand."""
        from baselines.train import training_env

        env = training_env(self.config(), self.task, easy_env(self.task) if self.easy else self.spec.env)
        return env.replace(hand=self.hand)

    def encoder(self, **changes: Any) -> Any:
        """The encoder pre-training's ``EncoderConfig``: the budget's, at the run's clouds and points.

        ``changes``: further fields (a job's ``seed``, ``dexbench train encoder``'s flags; ``None`` ones are
        ignored), applied last.
        """
        from baselines.pointnet import EncoderConfig

        config = self.config()
        values = {**self.spec.encoder, "num_points": config.num_points, "clouds": config.clouds}
        return EncoderConfig(**{**values, **{k: v for k, v in changes.items() if v is not None}})


def easy_env(task: str = "rotate") -> EnvSettings:
    """The env settings of the task's ``easy`` preset (``TaskSpec.presets``); a one-line error when it has none."""
    from dexbench.tasks import get_task

    spec = get_task(task)
    if "easy" not in spec.presets:
        raise ValueError(f"--easy: task {spec.name!r} has no easy preset (presets: {sorted(spec.presets)})")
    return EnvSettings(task=task, config=spec.presets["easy"])


__all__ = ["Recipe", "easy_env"]
