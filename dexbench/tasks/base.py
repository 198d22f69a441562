"""What every task family shares: the config base, the pose sample, spaces, success, reward, info keys.

A task family (``DexRotate``, ``DexReorient``) is a :class:`TaskSpec`: its id prefix and version, its config
class and presets, its initial-pose and goal samplers (with their RNG draw order), success and reward, and its
doc text. The single env, the vector env, the batched resets, registration and the evaluation harness take a
task and read everything task-specific from it; this module defines what they share.
"""

from __future__ import annotations

import dataclasses
import math
import numbers
from collections.abc import Callable, Mapping
from dataclasses import dataclass, field
from types import MappingProxyType
from typing import Any, ClassVar, Literal, TypeVar

import numpy as np
from gymnasium import spaces

from dexbench.dynamics import CURRENT, Dynamics
from dexbench.hands.shadow import SHADOW
from dexbench.layout import GOAL_DIM, OBS_DIM
from dexbench.rotations import quats_to_mats

RewardType = Literal["sparse", "dense"]
#: Reward types of every task: ``sparse`` (1 within the success threshold, else 0) or ``dense`` (minus the angle).
REWARD_TYPES: tuple[RewardType, ...] = ("sparse", "dense")
#: Keys ``reset(options=...)`` accepts on a single env (multi-object envs: the same key picks among theirs).
RESET_OPTIONS = ("object",)
#: Keys of every step and reset info dict, in this order (the vector env adds gymnasium's ``_key`` masks).
INFO_KEYS = ("is_success", "rotation_error", "dropped", "object")
#: The default hand's palm surface (the ``drop_height`` bound).
_PALM_Z = SHADOW.palm_surface_z
#: Actuators of the default hand, the Shadow hand (one action entry each).
ACTION_DIM = SHADOW.action_dim

_C = TypeVar("_C", bound="TaskConfig")


def observation_space(obs_dim: int = OBS_DIM) -> spaces.Dict:
    """The observation space of every task (one env; the vector env batches it); ``obs_dim``: the hand's."""
    inf = np.inf
    return spaces.Dict(
        {
            "observation": spaces.Box(-inf, inf, (obs_dim,), np.float64),
            "achieved_goal": spaces.Box(-inf, inf, (GOAL_DIM,), np.float64),
            "desired_goal": spaces.Box(-inf, inf, (GOAL_DIM,), np.float64),
        }
    )


def action_space(action_dim: int = ACTION_DIM) -> spaces.Box:
    """The action space of every task: absolute joint-position targets in [-1, 1] per actuator of the hand."""
    return spaces.Box(-1.0, 1.0, (action_dim,), np.float32)


# ------------------------------------------------------------------------------------------ config
def _real(owner: str, name: str, value: Any) -> float:
    if isinstance(value, bool) or not isinstance(value, numbers.Real):
        raise TypeError(f"{owner}.{name} must be a real number, got {value!r}")
    value = float(value)
    if not math.isfinite(value):
        raise ValueError(f"{owner}.{name} must be finite, got {value!r}")
    return value


def _check_real(owner: str, name: str, value: Any, rule: tuple[float, float, bool, str]) -> float:
    low, high, high_inclusive, what = rule
    value = _real(owner, name, value)
    low_ok = value > low if name == "success_threshold" else value >= low
    if not (low_ok and (value <= high if high_inclusive else value < high)):
        raise ValueError(f"{owner}.{name} must be in range ({what}), got {value!r}")
    return value


def _check_int(owner: str, name: str, value: Any, rule: tuple[int, int]) -> int:
    low, high = rule
    if isinstance(value, bool) or not isinstance(value, numbers.Integral):
        raise TypeError(f"{owner}.{name} must be an integer in [{low}, {high}], got {value!r}")
    if not low <= int(value) <= high:
        raise ValueError(f"{owner}.{name} must be an integer in [{low}, {high}], got {value!r}")
    return int(value)


#: Largest magnitude (rad) of an angle range's ends: far beyond any useful range, and its width stays finite.
MAX_RANGE_RAD = 1e6


def _check_range(owner: str, name: str, value: Any) -> tuple[float, float]:
    if isinstance(value, (str, bytes, Mapping)) or not hasattr(value, "__len__") or len(value) != 2:
        raise ValueError(f"{owner}.{name} must be exactly 2 finite numbers (low, high) in rad, got {value!r:.100}")
    low, high = (_real(owner, name, v) for v in value)
    if not low <= high:
        raise ValueError(f"{owner}.{name} must be (low, high) with low <= high, got {(low, high)}")
    if max(abs(low), abs(high)) > MAX_RANGE_RAD:
        raise ValueError(
            f"{owner}.{name} must lie within [-{MAX_RANGE_RAD:g}, {MAX_RANGE_RAD:g}] rad, got {(low, high)}"
        )
    return (low, high)


@dataclass(frozen=True)
class TaskConfig:
    """Parameters every task shares (a frozen dataclass; each task adds its sampler ranges).

    Every field is validated on construction: a bad value raises ``ValueError`` (``TypeError`` for a wrong
    type) with a one-line message naming the field and its valid range.

    Attributes:
        n_substeps: physics steps (0.002 s each) per action: 20 gives 25 Hz control (integer in [1, 1000]).
        success_threshold: rotation angle (rad) under which the object counts as at the goal (in (0, pi)).
        position_noise: std (m) of the Gaussian noise added per axis to the spawn position (in [0, 0.05]).
        settle_steps: zero-action control steps run at reset to let the object settle (integer in [0, 1000]).
        max_reset_attempts: resets tried (each with fresh samples) before an error (integer in [1, 1000]).
        spawn_clearance: gap (m) between the palm surface and the object's lowest point at spawn (in [0, 0.05]).
        max_penetration: deepest hand-object penetration (m) accepted at spawn; deeper lifts (in [0, 0.01]).
        drop_height: an object whose centre of mass is below this world z (m) has dropped off the hand
            (in [0, palm surface z = 0.15)).
    """

    n_substeps: int = 20
    success_threshold: float = 0.1
    position_noise: float = 0.005
    settle_steps: int = 10
    max_reset_attempts: int = 20
    spawn_clearance: float = 0.005
    max_penetration: float = 0.001
    drop_height: float = 0.1

    #: Valid ranges of the real-valued fields: (low, high, high_inclusive, what the range means).
    REAL_RANGES: ClassVar[dict[str, tuple[float, float, bool, str]]] = {
        "success_threshold": (0.0, math.pi, False, "rad, > 0 and < pi"),
        "position_noise": (0.0, 0.05, True, "m, >= 0 and <= 0.05"),
        "spawn_clearance": (0.0, 0.05, True, "m, >= 0 and <= 0.05"),
        "max_penetration": (0.0, 0.01, True, "m, >= 0 and <= 0.01"),
        "drop_height": (0.0, _PALM_Z, False, f"world z in m, >= 0 and < the palm surface {_PALM_Z}"),
    }
    #: Valid integer ranges: (low, high).
    INT_RANGES: ClassVar[dict[str, tuple[int, int]]] = {
        "n_substeps": (1, 1000),
        "settle_steps": (0, 1000),
        "max_reset_attempts": (1, 1000),
    }
    #: Fields that are (low, high) ranges in rad (each task names its own).
    RANGE_FIELDS: ClassVar[tuple[str, ...]] = ()

    def __post_init__(self) -> None:
        owner = type(self).__name__
        for name, rule in self.INT_RANGES.items():
            object.__setattr__(self, name, _check_int(owner, name, getattr(self, name), rule))
        for name, rule in self.REAL_RANGES.items():
            object.__setattr__(self, name, _check_real(owner, name, getattr(self, name), rule))
        for name in self.RANGE_FIELDS:
            object.__setattr__(self, name, _check_range(owner, name, getattr(self, name)))

    @classmethod
    def from_value(cls: type[_C], value: TaskConfig | Mapping[str, Any] | None) -> _C:
        """A config from ``None`` (defaults), a config of this class, or a plain dict of overrides (JSON)."""
        if value is None:
            return cls()
        if isinstance(value, cls):
            return value
        if not isinstance(value, Mapping):
            raise TypeError(f"config must be a {cls.__name__}, a dict of overrides or None, got {type(value).__name__}")
        names = {f.name for f in dataclasses.fields(cls)}
        unknown = sorted(set(value) - names, key=str)
        if unknown:
            raise TypeError(f"unknown {cls.__name__} field(s) {unknown}; valid fields: {sorted(names)}")
        return cls(**dict(value))

    def to_dict(self) -> dict[str, Any]:
        """Plain JSON-friendly dict of every field."""
        return {k: list(v) if isinstance(v, tuple) else v for k, v in dataclasses.asdict(self).items()}


# ------------------------------------------------------------------------------------------ samples
@dataclass(frozen=True)
class SpawnFrame:
    """What a pose sampler knows of one object: its nominal spawn point and its bounding box.

    Attributes:
        position: nominal spawn point of the centre of mass (world), for the object's unrotated body frame:
            above the palm, ``spawn_clearance`` under the lowest point.
        corners: the 8 corners (8, 3) of the visual mesh's bounding box in the body frame (about the COM).
        palm_z: world z of the hand's palm surface the object spawns above.
    """

    position: tuple[float, float, float]
    corners: np.ndarray
    palm_z: float = SHADOW.palm_surface_z

    def lifted_for(self, quat: np.ndarray, clearance: float) -> np.ndarray:
        """The spawn point whose bounding box, turned by ``quat``, clears the palm by ``clearance``."""
        low = float((self.corners @ quats_to_mats(quat).T)[:, 2].min())
        return np.array([self.position[0], self.position[1], self.palm_z + clearance - low])


@dataclass(frozen=True)
class AttemptSample:
    """What one reset attempt drew: the object's spawn position (COM, world) and orientation (w, x, y, z)."""

    position: np.ndarray
    quat: np.ndarray


#: ``sample_pose(rng, config, frame) -> AttemptSample``: one reset attempt's draws.
PoseSampler = Callable[[np.random.Generator, Any, SpawnFrame], AttemptSample]
#: ``sample_goal(rng, config, start) -> quat``: the goal's draws, once after the accepted attempt; ``start`` is that
#: attempt's drawn orientation (``AttemptSample.quat``), for goals relative to the start.
GoalSampler = Callable[[np.random.Generator, Any, np.ndarray], np.ndarray]


# ------------------------------------------------------------------------------------------ outcome
def rotation_success(angle: np.ndarray | float, config: TaskConfig) -> np.ndarray | bool:
    """Success: the rotation angle to the goal is under ``config.success_threshold`` (scalar or batch)."""
    return angle < config.success_threshold


def rotation_reward(success: Any, angle: Any, reward_type: RewardType) -> Any:
    """``sparse``: 1.0 on success, else 0.0; ``dense``: minus the angle.

    float64 arrays for arrays (the vector env, HER's ``compute_reward``); a Python float for one step's scalars
    (the single env's hot path: no numpy round trip).
    """
    if isinstance(angle, float):
        return float(success) if reward_type == "sparse" else -angle
    if reward_type == "sparse":
        return np.asarray(success, dtype=np.float64)
    return -np.asarray(angle, dtype=np.float64)


def check_reward_type(reward_type: Any) -> None:
    """Raise ``ValueError`` naming the valid reward types unless ``reward_type`` is one."""
    if reward_type not in REWARD_TYPES:
        raise ValueError(f"reward_type must be one of {REWARD_TYPES}, got {reward_type!r}")


# ------------------------------------------------------------------------------------------ spec
@dataclass(frozen=True)
class TaskSpec:
    """One task family: everything the envs, registration and evaluation read from it.

    Attributes:
        name: short name (``rotate``); the ``task=`` of envs, ``--task`` of the CLI, results' task family.
        id_prefix: gymnasium id prefix (``DexRotate``): ids are ``<id_prefix>-<object or split>-v<version>``.
        version: env version of every id of the family (dynamics, observation and reward are its contract).
        config_class: the family's frozen config dataclass (a :class:`TaskConfig`).
        presets: named config overrides (plain JSON dicts), not part of the benchmark protocol.
        sample_pose: one reset attempt's initial pose (:data:`PoseSampler`; draw order in the task's doc).
        sample_goal: the goal orientation (:data:`GoalSampler`).
        doc: what the task is, with its version history and RNG draw order.
        max_episode_steps: control steps per episode (the time limit).
        success: success from the rotation angle (:func:`rotation_success`).
        reward: reward from success and angle (:func:`rotation_reward`).
        past_versions: earlier versions of the family whose result files stay readable (validated, shown on
            the leaderboard as superseded, never ranked beside the current version).
        dynamics: every makeable version's physics (:class:`dexbench.dynamics.Dynamics`), the current one
            included; a past version's ids stay registered and make envs with its own dynamics.
    """

    name: str
    id_prefix: str
    version: int
    config_class: type[TaskConfig]
    presets: Mapping[str, Mapping[str, Any]]
    sample_pose: PoseSampler
    sample_goal: GoalSampler
    doc: str
    max_episode_steps: int = 100
    success: Callable[[Any, TaskConfig], Any] = field(default=rotation_success, repr=False)
    reward: Callable[[Any, Any, RewardType], Any] = field(default=rotation_reward, repr=False)
    past_versions: tuple[int, ...] = ()
    dynamics: Mapping[int, Dynamics] = field(default_factory=lambda: MappingProxyType({}))

    def __post_init__(self) -> None:
        for name in ("version", "max_episode_steps"):
            value = getattr(self, name)
            if isinstance(value, bool) or not isinstance(value, numbers.Integral) or value < (name != "version"):
                raise ValueError(f"TaskSpec.{name} must be an integer (>= 1 for steps), got {value!r}")
        dynamics = dict(self.dynamics) or {self.version: CURRENT}
        if max(dynamics) != self.version or dynamics[self.version] != CURRENT:
            raise ValueError(
                f"TaskSpec.dynamics must map the current version v{self.version} to the current "
                "dynamics and no later version"
            )
        object.__setattr__(self, "dynamics", MappingProxyType(dict(sorted(dynamics.items()))))

    def dynamics_of(self, version: int | None = None) -> Dynamics:
        """The physics of ``version`` (default: the current); ``ValueError`` naming the makeable versions."""
        version = self.version if version is None else version
        if isinstance(version, bool) or version not in self.dynamics:
            known = ", ".join(f"v{v}" for v in self.dynamics)
            raise ValueError(f"task {self.name!r} has no version {version!r}; its versions are {known}")
        return self.dynamics[version]

    def env_id(self, label: str, version: int | None = None) -> str:
        """``<id_prefix>-<label>-v<version>`` (label: an object name or ``Train``/``Test``/``All``)."""
        return f"{self.id_prefix}-{label}-v{self.version if version is None else version}"

    def default_config(self) -> TaskConfig:
        """The family's default config (the benchmark protocol's)."""
        return self.config_class()

    def config(self, value: TaskConfig | Mapping[str, Any] | None) -> TaskConfig:
        """A config of this family from ``None``, a config or a dict of overrides (validated)."""
        if isinstance(value, TaskConfig) and not isinstance(value, self.config_class):
            raise TypeError(
                f"config is a {type(value).__name__}, but task {self.name!r} takes a {self.config_class.__name__}"
            )
        return self.config_class.from_value(value)
