"""Training hyperparameters and budget presets, as data (env settings live in ``dexbench.RotateConfig``).

``paper`` reproduces the original code's DDPG+HER settings; ``short`` and ``smoke`` shrink the budget (and the
networks / buffer) to what a CPU can do. Deviations from the original are listed in ``baselines/README.md``.
"""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass, field
from typing import Any

VARIANTS = ("oracle", "multitask", "geometry")


@dataclass(frozen=True)
class TrainConfig:
    """DDPG + HER hyperparameters and the run's budget.

    Attributes:
        total_env_steps: env steps over all sub-envs.
        envs_per_object: sub-envs per object (the paper assigns each object its own envs).
        hidden: MLP layer widths of actor and critic.
        actor_lr, critic_lr, gamma, batch_size, buffer_size, action_l2, random_eps, norm_clip: as in
            :class:`baselines.sb3_ext.DexDDPG`.
        polyak: target update ``target = polyak * target + (1 - polyak) * online`` once per cycle.
        action_noise: std of the Gaussian exploration noise (actions in [-1, 1]).
        steps_per_cycle: env steps per sub-env between training cycles.
        updates_per_cycle: gradient steps per cycle.
        n_sampled_goal, goal_selection_strategy: HER relabelling.
        learning_starts: env steps of uniform random actions before learning.
        collision: collision geometry of the training envs.
        checkpoint_every: save a checkpoint every this many env steps (0: only at the end).
    """

    total_env_steps: int
    envs_per_object: int = 1
    hidden: tuple[int, ...] = (768, 768, 768, 768)
    actor_lr: float = 1.281e-3
    critic_lr: float = 8.84e-4
    polyak: float = 0.95
    gamma: float = 0.98
    batch_size: int = 256
    buffer_size: int = 1_000_000
    action_noise: float = 0.2
    random_eps: float = 0.3
    action_l2: float = 1.0
    norm_clip: float = 5.0
    steps_per_cycle: int = 100
    updates_per_cycle: int = 40
    n_sampled_goal: int = 4
    goal_selection_strategy: str = "future"
    learning_starts: int = 1000
    collision: str = "coacd"
    checkpoint_every: int = 0
    num_points: int = 128

    def replace(self, **changes: Any) -> TrainConfig:
        """A copy with ``changes``."""
        return dataclasses.replace(self, **changes)

    def to_dict(self) -> dict[str, Any]:
        """JSON-friendly dict."""
        out = dataclasses.asdict(self)
        out["hidden"] = list(self.hidden)
        return out


@dataclass(frozen=True)
class Budget:
    """A named budget: the config per variant and, for multi-task variants, which objects train."""

    name: str
    configs: dict[str, TrainConfig] = field(default_factory=dict)
    multitask_objects: str | tuple[str, ...] = "train"
    description: str = ""


_SMOKE = TrainConfig(
    total_env_steps=2000, hidden=(64, 64), batch_size=64, buffer_size=10_000, steps_per_cycle=50,
    updates_per_cycle=4, learning_starts=100, collision="convex_hull", num_points=32,
)  # fmt: skip
_SHORT = TrainConfig(
    total_env_steps=200_000, hidden=(256, 256, 256), buffer_size=200_000, learning_starts=2000,
    checkpoint_every=50_000,
)  # fmt: skip
_PAPER = TrainConfig(total_env_steps=50_000_000, envs_per_object=2, checkpoint_every=1_000_000)

BUDGETS: dict[str, Budget] = {
    "smoke": Budget(
        "smoke",
        {"oracle": _SMOKE, "multitask": _SMOKE.replace(total_env_steps=3000),
         "geometry": _SMOKE.replace(total_env_steps=3000)},
        multitask_objects=("cube", "mug", "dice"),
        description="CI: a few thousand steps per variant on small nets, convex-hull collision, 3 objects for "
        "the multi-task variants; proves the pipeline (train, save, load, evaluate), not learning.",
    ),  # fmt: skip
    "short": Budget(
        "short",
        {"oracle": _SHORT, "multitask": _SHORT.replace(total_env_steps=1_000_000, buffer_size=1_000_000),
         "geometry": _SHORT.replace(total_env_steps=1_000_000, buffer_size=1_000_000)},
        description="hours on a CPU: 200k steps for an oracle (~30 min at the measured ~110 env steps/s per core "
        "with these 3 x 256 networks), 1M for multi-task (~2.5 h).",
    ),  # fmt: skip
    "paper": Budget(
        "paper",
        {"oracle": _PAPER, "multitask": _PAPER.replace(total_env_steps=200_000_000),
         "geometry": _PAPER.replace(total_env_steps=200_000_000)},
        description="the paper's scale (50M steps per oracle, ~200M for multi-task): a many-core machine or a "
        "cluster; measured ~36 env steps/s per CPU core with these 4 x 768 networks, so ~390 core-hours per "
        "oracle and ~1,500 for a multi-task run (a GPU for the updates cuts this).",
    ),  # fmt: skip
}
