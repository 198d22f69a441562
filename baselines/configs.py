"""Training hyperparameters and budget presets, as data (env settings live in ``dexbench.RotateConfig``).

Every variant trains with the original code's *cycle* scheme (``baselines.cycle``): collect
``rollouts_per_cycle`` whole episodes on ``num_envs`` parallel envs, store each in its object's own buffer, then
run ``updates_per_cycle`` updates, each summing the per-object losses over one batch of ``batch_per_object``
from every object's buffer, then one polyak update of the targets. The number of updates follows from the
``replay_ratio`` (the original's ``epoch_per_cycle``). ``paper`` equals the original's ``arguments_ddpg.py``
(field by field, see ``tests/test_baselines.py``); ``short`` and ``smoke`` keep the scheme and shrink the cycle,
the networks and the budget to what a CPU can do.
"""

from __future__ import annotations

import dataclasses
from collections.abc import Mapping
from dataclasses import dataclass, field
from types import MappingProxyType
from typing import Any

from dexbench.env_settings import EnvSettings
from dexbench.eval.protocol import LITE1_ENV, LITE2_ENV
from dexbench.geometry import GOAL_POSES


@dataclass(frozen=True)
class Variant:
    """A baseline variant as data: what its runs train on and which network they use.

    Attributes:
        name: its key (``dexbench train <name>``, a sweep method's ``variant``).
        one_object: it trains on one object (the oracle; a multi-task config is sized to its objects instead).
        geometry: the geometry-aware network (a point branch beside the state; clouds, unless its point feature
            is the constant control's), which loads a pre-trained encoder.
    """

    name: str
    one_object: bool = False
    geometry: bool = False


#: The variants by name: the single-object oracle, vanilla multi-task, geometry-aware multi-task.
VARIANT_SPECS: Mapping[str, Variant] = MappingProxyType(
    {v.name: v for v in (Variant("oracle", one_object=True), Variant("multitask"), Variant("geometry", geometry=True))}
)
VARIANTS: tuple[str, ...] = tuple(VARIANT_SPECS)


def variant_spec(name: str) -> Variant:
    """The :class:`Variant` of ``name``; ``ValueError`` naming the variants."""
    if name not in VARIANT_SPECS:
        raise ValueError(f"variant must be one of {VARIANTS}, got {name!r:.60}")
    return VARIANT_SPECS[name]


#: Cloud kinds of a training run (``TrainConfig.clouds``; ``baselines.clouds.make_settings``): ``surface`` (the
#: wrapper's defaults: area-weighted surface points with face normals, one normalisation per object) or
#: ``original`` (the original code's, ``wrappers.py:38-55``: MuJoCo's mesh vertices drawn uniformly, the original
#: engine's vertex normals, each cloud normalised on its own).
CLOUD_KINDS: tuple[str, ...] = ("surface", "original")
#: Where the geometry networks' point feature comes from (``TrainConfig.point_features``): ``encoder`` (the
#: PointNet on the clouds of every batch, as the original), ``cached`` (the frozen PointNet's feature of each
#: collected observation, computed once when acting and stored with the step: updates never run the PointNet;
#: needs the goal cloud at a fixed pose, ``goal_pose="fixed"``, so that HER's relabelled goals leave it valid) or
#: ``constant`` (the architecture control: a constant point feature, no clouds observed).
POINT_FEATURES: tuple[str, ...] = ("encoder", "cached", "constant")
DEVICES = ("auto", "cpu", "cuda")
#: Most parallel envs of a run (the paper's: 425), checked before any env is built.
MAX_NUM_ENVS = 4096


@dataclass(frozen=True)
class TrainConfig:
    """DDPG + HER hyperparameters, the cycle scheme and the run's budget.

    Attributes:
        total_env_steps: env steps over all envs (a multiple of one cycle's steps is trained; the last cycle
            is completed).
        rollouts_per_cycle: whole episodes collected per cycle, over all objects (a multiple of ``num_envs``).
        num_envs: parallel envs (a multiple of the object count: each object gets its own envs).
        replay_ratio: sampled transitions per collected transition (the original's ``epoch_per_cycle``).
        batch_per_object: transitions sampled from each object's buffer per update.
        buffer_per_object: transitions kept per object; ``buffer_total_cap`` caps the sum over objects.
        hidden: MLP hidden widths of actor and critic (``MLPBase(num_layers=4)`` = 3 hidden layers).
        actor_lr, critic_lr, gamma, action_l2, random_eps, norm_clip, obs_clip: as in the original.
        polyak: ``target = polyak * target + (1 - polyak) * online``, once per cycle.
        action_noise: std of the Gaussian exploration noise (actions in [-1, 1]).
        n_sampled_goal: HER ``future`` relabelling with probability ``1 - 1 / (1 + k)``.
        normalizer_samples_per_cycle: HER-sampled transitions of the new episodes that update the running
            statistics each cycle (the original: one episode length).
        normalizer_prior: start the normaliser as the original's: a count of 1 with zero sums, mean 0 and std 1
            until the first update (``baselines.sb3_ext.RunningNormalizer``); off, the first cycle acts on raw
            values and the statistics are the samples' own.
        critic_outputs: values the geometry critic outputs (the original: 20, one per action dimension, all
            trained; the actor maximises their mean); 1 is the clean variant.
        encoder_bn_train: the frozen PointNet's batch norm in train mode during updates (the original's quirk).
        num_points: points per cloud (geometry variant).
        clouds: the clouds' kind (:data:`CLOUD_KINDS`): ``surface`` (dexbench's: area-weighted
            surface points, one normalisation per object) or ``original`` (the original code's: mesh vertices
            with the original engine's normals, each cloud normalised on its own, independent draws for a
            transition's two states); recorded in the policy card, so evaluation draws the same clouds.
        collision: collision geometry of the training envs (recorded in the policy card, so evaluation uses it).
        point_features: where the geometry networks' point feature comes from (:data:`POINT_FEATURES`).
        feature_norm: standardise the frozen PointNet's feature before the networks' point branch (a running
            mean and std per dimension from the collected observations, clipped to ``norm_clip``; the
            statistics travel in the networks' state).
        goal_pose: the goal cloud's orientation (``PointCloudSettings.goal_pose``): ``goal`` or ``fixed`` (the
            body frame, as the original's target cloud, which gym posed only when rendering).
        original_replay: store each episode in ``T + 1`` buffer slots, as the original's buffer does
            (``ddpg_agent.py:136-138``, ``replay_buffer.py:45-52``; see :mod:`baselines.episodes`); off stores each
            episode once.
        device: where networks, normaliser and sampled batches live (``auto``: CUDA when available).
        checkpoint_every: save a resumable checkpoint every this many env steps (0: only at the end).
    """

    total_env_steps: int
    rollouts_per_cycle: int = 425
    num_envs: int = 425
    replay_ratio: float = 22.966
    batch_per_object: int = 256
    buffer_per_object: int = 1_000_000
    buffer_total_cap: int = 10_000_000
    hidden: tuple[int, ...] = (768, 768, 768)
    actor_lr: float = 1.281e-3
    critic_lr: float = 8.84e-4
    polyak: float = 0.95
    gamma: float = 0.98
    action_noise: float = 0.2
    random_eps: float = 0.3
    action_l2: float = 1.0
    norm_clip: float = 5.0
    obs_clip: float = 200.0
    n_sampled_goal: int = 4
    normalizer_samples_per_cycle: int = 100
    normalizer_prior: bool = False
    critic_outputs: int = 20
    encoder_bn_train: bool = True
    num_points: int = 128
    clouds: str = "surface"
    collision: str = "coacd"
    point_features: str = "encoder"
    feature_norm: bool = False
    goal_pose: str = "goal"
    original_replay: bool = False
    device: str = "auto"
    checkpoint_every: int = 0

    def replace(self, **changes: Any) -> TrainConfig:
        """A copy with ``changes``."""
        return dataclasses.replace(self, **changes)

    def to_dict(self) -> dict[str, Any]:
        """JSON-friendly dict."""
        out = dataclasses.asdict(self)
        out["hidden"] = list(self.hidden)
        return out

    @classmethod
    def from_dict(cls, data: dict[str, Any]) -> TrainConfig:
        """The inverse of :meth:`to_dict` (unknown keys are an error naming them)."""
        names = {f.name for f in dataclasses.fields(cls)}
        unknown = sorted(set(data) - names)
        if unknown:
            raise ValueError(f"unknown TrainConfig field(s) {unknown}")
        values = dict(data)
        if "hidden" in values:
            values["hidden"] = tuple(values["hidden"])
        return cls(**values)

    def updates_per_cycle(self, n_objects: int, episode_steps: int) -> int:
        """Updates per cycle: ``int(rollouts * T / batch * replay_ratio)`` batches, in whole rounds of objects.

        As the original (``arguments_ddpg.py:101-106, 127-129``, ``ddpg_agent.py:157``): the batch count is
        rounded down to a multiple of the object count, and each update takes one batch from every object.
        """
        batches = int(self.rollouts_per_cycle * episode_steps / self.batch_per_object * self.replay_ratio)
        return max(1, batches // n_objects)

    def buffer_capacity(self, n_objects: int) -> int:
        """Transitions per object's buffer: ``buffer_per_object``, capped so the total is ``buffer_total_cap``."""
        per_object = self.buffer_per_object
        if per_object * n_objects > self.buffer_total_cap:
            per_object = self.buffer_total_cap // n_objects
        return per_object

    def check(self, n_objects: int) -> None:
        """Raise ``ValueError`` naming the first field that does not fit ``n_objects`` training objects."""
        positive = (
            "total_env_steps",
            "rollouts_per_cycle",
            "num_envs",
            "batch_per_object",
            "buffer_per_object",
            "buffer_total_cap",
            "num_points",
            "normalizer_samples_per_cycle",
            "critic_outputs",
        )
        for name in positive:
            value = getattr(self, name)
            if not isinstance(value, int) or isinstance(value, bool) or value < 1:
                raise ValueError(f"{name} must be a positive integer, got {value!r}")
        if self.num_envs > MAX_NUM_ENVS:
            raise ValueError(f"num_envs ({self.num_envs:,}) must be at most {MAX_NUM_ENVS:,} parallel envs")
        if self.num_envs % n_objects:
            raise ValueError(f"num_envs ({self.num_envs}) must be a multiple of the object count ({n_objects})")
        if self.rollouts_per_cycle % self.num_envs:
            raise ValueError(
                f"rollouts_per_cycle ({self.rollouts_per_cycle}) must be a multiple of num_envs ({self.num_envs})"
            )
        if not self.replay_ratio > 0:
            raise ValueError(f"replay_ratio must be > 0, got {self.replay_ratio}")
        if self.clouds not in CLOUD_KINDS:
            raise ValueError(f"clouds must be one of {CLOUD_KINDS}, got {self.clouds!r}")
        if self.device not in DEVICES:
            raise ValueError(f"device must be one of {DEVICES}, got {self.device!r}")
        if self.point_features not in POINT_FEATURES:
            raise ValueError(f"point_features must be one of {POINT_FEATURES}, got {self.point_features!r}")
        if self.goal_pose not in GOAL_POSES:
            raise ValueError(f"goal_pose must be one of {GOAL_POSES}, got {self.goal_pose!r}")
        if self.point_features == "cached" and (self.goal_pose != "fixed" or self.encoder_bn_train):
            raise ValueError(
                "point_features='cached' stores one feature per observation: it needs goal_pose='fixed' "
                "(a relabelled goal would change a goal-posed cloud) and encoder_bn_train=False "
                "(train-mode batch norm makes the feature depend on the batch)"
            )

    @property
    def observes_clouds(self) -> bool:
        """Whether a geometry run with this config observes point clouds (all but the constant control)."""
        return self.point_features != "constant"


#: What ``--clean`` changes: the original's quirks off (one-output critic, eval-mode PointNet batch norm, each
#: episode stored once, surface clouds, no normaliser prior); on the ``paper`` budget it also trains on CoACD
#: (unless ``--collision`` is given).
CLEAN_CHANGES: dict[str, Any] = {
    "critic_outputs": 1,
    "encoder_bn_train": False,
    "original_replay": False,
    "clouds": "surface",
    "normalizer_prior": False,
}


#: The original code's quirks, by name, with geometry-dex's value of each and the variants it acts on (``--clean``
#: sets each to its :data:`CLEAN_CHANGES` value). A budget's config keeps some, all or none of them
#: (:meth:`Budget.quirks`).
ORIGINAL_QUIRKS: dict[str, tuple[Any, tuple[str, ...]]] = {
    "critic_outputs": (20, ("geometry",)),
    "encoder_bn_train": (True, ("geometry",)),
    "clouds": ("original", ("geometry",)),
    "original_replay": (True, ("oracle", "multitask", "geometry")),
    "normalizer_prior": (True, ("oracle", "multitask", "geometry")),
}


@dataclass(frozen=True)
class Budget:
    """A named budget: the config per variant and, for multi-task variants, which objects train.

    ``env``: the env settings its runs train on (``None``: the task's defaults), on the config's collision
    (:func:`baselines.train.training_env`); a track's budget references the track's. ``clean_changes``: what
    ``--clean`` changes (the original's quirks off); ``encoder``: the ``EncoderConfig`` fields its pre-training
    changes; ``encoder_objects``: the split its encoder pre-trains on (``None``: the run's own training objects).
    """

    name: str
    configs: dict[str, TrainConfig] = field(default_factory=dict)
    multitask_objects: str | tuple[str, ...] = "train"
    description: str = ""
    env: EnvSettings | None = None
    track: str | None = None
    clean_changes: dict[str, Any] = field(default_factory=lambda: dict(CLEAN_CHANGES))
    encoder: dict[str, Any] = field(default_factory=dict)
    encoder_objects: str | None = "train"

    def clean(self, config: TrainConfig) -> TrainConfig:
        """``config`` without the original's quirks (``--clean``)."""
        return config.replace(**self.clean_changes)

    def quirks(self, variant: str, clean: bool = False) -> tuple[str, ...]:
        """The original's quirks (:data:`ORIGINAL_QUIRKS`) that ``variant``'s config keeps, with ``--clean`` or not."""
        config = self.configs[variant]
        config = self.clean(config) if clean else config
        return tuple(
            name
            for name, (value, variants) in ORIGINAL_QUIRKS.items()
            if variant in variants and getattr(config, name) == value
        )

    def recipe(self, variant: str, clean: bool = False) -> str:
        """``the original's`` (every quirk ``variant`` has), ``clean`` (none) or ``mixed: keeps ...``, by name."""
        kept = self.quirks(variant, clean)
        relevant = [name for name, (_, variants) in ORIGINAL_QUIRKS.items() if variant in variants]
        if len(kept) == len(relevant):
            return "the original's"
        return "clean" if not kept else "mixed: keeps " + ", ".join(kept)


#: The original code's defaults (``arguments_ddpg.py``); the oracle budget is the paper's 3,400M / 85 = 40M.
#: Its geometry: each object is one ``type="mesh"`` geom of the whole mesh (``manipulate_<object>.xml``), which
#: MuJoCo collides by its convex hull; its buffer stores each episode ``T + 1`` times.
_PAPER = TrainConfig(
    total_env_steps=40_000_000,
    checkpoint_every=1_000_000,
    collision="convex_hull",
    original_replay=True,
    clouds="original",
    normalizer_prior=True,
    goal_pose="fixed",
)

#: CPU-sized cycle: 2 whole episodes per cycle (200 env steps) and the paper's replay ratio, networks 3 x 256.
_SHORT = TrainConfig(
    total_env_steps=200_000,
    rollouts_per_cycle=2,
    num_envs=1,
    hidden=(256, 256, 256),
    buffer_per_object=200_000,
    checkpoint_every=50_000,
)
_SMOKE = TrainConfig(
    total_env_steps=2000,
    rollouts_per_cycle=2,
    num_envs=1,
    replay_ratio=2.0,
    batch_per_object=64,
    hidden=(64, 64),
    buffer_per_object=10_000,
    collision="convex_hull",
    num_points=32,
    device="cpu",
)

#: The Lite track's version-1 references: its 10 objects, one episode of each per cycle, the paper's replay ratio,
#: 3 x 256 networks; 100,000 env steps, its whole budget. The state-only runs never read ``num_points`` (64 here);
#: the geometry-aware reference's config sets 16 (``BUDGETS["lite"]``; the original: 128): its frozen PointNet ran
#: on every sampled transition, 2.3M of them at this replay ratio, and 16 points was what fit in the hour.
_LITE = TrainConfig(
    total_env_steps=100_000,
    rollouts_per_cycle=10,
    num_envs=10,
    hidden=(256, 256, 256),
    buffer_per_object=100_000,
    collision=LITE1_ENV.collision,  # the track's, referenced
    num_points=64,
    checkpoint_every=25_000,
)
#: The Lite geometry-aware reference's encoder pre-training (``dexbench train encoder --budget lite``).
#: Its references were pre-trained with surface clouds, uniform class draws and the scheduler stepped after
#: each epoch (the settings before the original's order became the default), kept so they reproduce.
LITE_ENCODER = {
    "samples_per_epoch": 4000,
    "epochs": 30,
    "num_points": 16,
    "clouds": "surface",
    "balanced_classes": False,
    "scheduler_before_epoch": False,
}


#: The Lite track's version-2 references (``TRACKS["lite"]``): its 10 objects, one episode of each per cycle, the
#: paper's replay ratio, 3 x 256 networks, 500,000 env steps (its budget). The geometry-aware networks see
#: 128-point clouds, their goal cloud at a fixed pose as the original's, through the frozen PointNet's feature
#: cached at collection (``point_features="cached"``): an update costs what the networks cost.
_LITE2 = _LITE.replace(total_env_steps=500_000, num_points=128, checkpoint_every=100_000)
_LITE2_POINTS = {"point_features": "cached", "goal_pose": "fixed", "encoder_bn_train": False}
#: Its encoder: pre-trained on the 85 training objects (never the held-out 29), 128 points, 20,000 samples per
#: epoch for 30 epochs (the original: 100,000 per epoch); the held-out rotation error is reported beside it.
LITE2_ENCODER = {"samples_per_epoch": 20_000, "epochs": 30, "num_points": 128, "clouds": "surface"}


BUDGETS: dict[str, Budget] = {
    "smoke": Budget(
        "smoke",
        {
            "oracle": _SMOKE,
            "multitask": _SMOKE.replace(total_env_steps=3000, rollouts_per_cycle=3, num_envs=3),
            "geometry": _SMOKE.replace(total_env_steps=3000, rollouts_per_cycle=3, num_envs=3),
        },
        multitask_objects=("cube", "mug", "dice"),
        description="CI: a few thousand steps per variant on small nets, convex-hull collision, 3 objects for "
        "the multi-task variants; proves the pipeline (train, save, load, evaluate), not learning.",
    ),
    "short": Budget(
        "short",
        {
            "oracle": _SHORT,
            "multitask": _SHORT.replace(
                total_env_steps=1_000_000, rollouts_per_cycle=85, num_envs=85, buffer_per_object=100_000
            ),
            "geometry": _SHORT.replace(
                total_env_steps=1_000_000, rollouts_per_cycle=85, num_envs=85, buffer_per_object=100_000
            ),
        },
        description="a CPU: the paper's scheme and replay ratio with 2 episodes per oracle cycle (one per "
        "object for multi-task) and 3 x 256 networks; 200k steps per oracle, 1M for multi-task.",
    ),
    "lite": Budget(
        "lite",
        {"oracle": _LITE, "multitask": _LITE, "geometry": _LITE.replace(num_points=16)},
        multitask_objects="lite",
        env=LITE1_ENV,
        track="lite",
        encoder=LITE_ENCODER,
        encoder_objects=None,
        description="the Lite track (v1, superseded): its 10 training objects, its goal range and convex-hull "
        "collision, 100k env steps per run (one episode per object per cycle, replay ratio 22.966, 3 x 256 networks, "
        "16-point clouds); about 4 min (multi-task) and 20 min (geometry-aware) of training on one CPU core.",
    ),
    "lite2": Budget(
        "lite2",
        {"oracle": _LITE2, "multitask": _LITE2, "geometry": _LITE2.replace(**_LITE2_POINTS)},
        multitask_objects="lite",
        env=LITE2_ENV,
        track="lite",
        clean_changes={**CLEAN_CHANGES, "feature_norm": True},
        encoder=LITE2_ENCODER,
        encoder_objects="train",
        description="the Lite track (v2): its 10 training objects, goals 0.4-0.8 rad either way from yaw 0, "
        "convex-hull collision, 500k env steps per run (one episode per object per cycle, replay ratio 22.966, "
        "3 x 256 networks); geometry-aware: 128-point clouds through the frozen encoder's cached feature "
        "(--clean: also standardised), its encoder pre-trained on the 85 training objects.",
    ),
    "paper": Budget(
        "paper",
        {
            "oracle": _PAPER,
            "multitask": _PAPER.replace(total_env_steps=200_000_000),
            "geometry": _PAPER.replace(total_env_steps=200_000_000),
        },
        clean_changes={**CLEAN_CHANGES, "collision": "coacd"},  # --clean: dexbench's own geometry too
        description="the original's settings (425 episodes per cycle on 425 envs, replay ratio 22.966, 3 x 768 "
        "networks, buffers 1M per object capped at 1e7, each episode stored 101 times, convex-hull collision): "
        "40M steps per oracle, 200M for multi-task; one GPU "
        "and 16 cores (see benchmarks/bench_gpu_paper_scale.sh for the projected wall time).",
    ),
}
