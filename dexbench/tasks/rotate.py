"""``DexRotate``: the Shadow hand rotates an object about z to a goal yaw (the paper's task).

Version history (an id's dynamics, observation and reward are a contract):

- ``v0``: the paper's task, modelled on the original code's ``<object>-rotate-v1`` (differences: the
  environment page's *Differences from the original*), on mujoco 4: 0.002 s timestep,
  20 substeps (25 Hz), 100 steps; 20-d absolute joint-position action; 61-d state, 4-d quaternion goal;
  sparse {0, 1} reward within 0.1 rad (``reward_type="dense"``: minus the angle); object spawned above the
  palm with N(0, 0.005 m) position noise and uniform yaw, goal yaw uniform and independent.
- ``v1``: changed dynamics: the object's mass, centre of mass and inertia come from the full visual mesh by
  MuJoCo's legacy rule at density 567, in both collision modes; ``collision="convex_hull"`` is MuJoCo's
  uncapped convex hull of the full mesh. Also: non-finite actions raise ``ValueError`` (no silent clipping of
  NaN); the config validates every field; ``reset(options=...)`` refuses unknown keys and, on a single-object
  env, another object; every id has a ``vector_entry_point`` (``gymnasium.make_vec``). Unchanged from v0: the
  reset's stages and RNG draw order, observation layout (:data:`dexbench.layout.OBS_LAYOUT`), action mapping
  and reward. The spawn position is computed at reset (not compiled into the model): this moves no state.
- ``v2``: changed dynamics: the object's mass and inertia are the original engine's. Up to MuJoCo 3.0.0
  (the original's generation; mujoco 2.3.7 compiling geometry-dex's own XMLs is the reference), a mesh geom
  weighed density 567 times the volume of its *equivalent-inertia box*, not of the mesh; v2 applies that rule
  to v1's legacy mesh inertia (mass and inertia scaled by one factor per object, centre of mass unchanged),
  in both collision modes (:mod:`dexbench_assets.original_mass`). Masses change from 0.45x (wristwatch) to
  1.61x (hammer) of v1's; 56 of 114 by more than 10%. The reset also rejects an attempt whose object, after
  the settle steps, rests deeper in the hand than 0.8 x ``max_penetration`` (the next attempt draws afresh), so
  the documented limit holds after ``reset``. Everything else is v1's (reset stages, the RNG draw order of each
  attempt, observation, action mapping, reward).

Every version stays makeable with its own dynamics (:mod:`dexbench.dynamics`: ``V0``, ``V1``, ``V2``), with
gymnasium's out-of-date warning: ``DexRotate-<object>-v0`` and ``-v1`` and their multi-object ids. What the
current code does for every version (not dynamics): non-finite actions raise, the config and ``reset``'s options
are validated. A past version has no ``vector_entry_point``: ``gymnasium.make_vec`` steps its single envs
(``SyncVectorEnv``), with the same dynamics.

RNG draw order on the env's ``np_random`` (part of the version's contract): per reset attempt, 1. position
noise ``rng.normal(0, position_noise, size=3)``, 2. initial yaw ``rng.uniform(*init_yaw_range)``; once, after
the accepted attempt, 3. goal yaw ``rng.uniform(*goal_yaw_range)`` and, with ``goal_mode="relative_either_way"``
only, 4. its direction ``rng.random() < 0.5``.

``goal_mode`` (:data:`GOAL_MODES`) says what the goal draw means; its default, ``absolute``, is every version's
behaviour so far: ``absolute`` (the goal yaw is the draw), ``relative`` (the accepted attempt's initial yaw plus
the draw) and ``relative_either_way`` (the initial yaw plus or minus the draw, each with probability 1/2).
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any, ClassVar

import numpy as np

from dexbench.dynamics import V0, V1, V2
from dexbench.rotations import yaw_quat
from dexbench.tasks.base import AttemptSample, SpawnFrame, TaskConfig, TaskSpec

#: What a goal draw means (``RotateConfig.goal_mode``): the goal yaw itself, or an offset from the initial yaw.
GOAL_MODES: tuple[str, ...] = ("absolute", "relative", "relative_either_way")


@dataclass(frozen=True)
class RotateConfig(TaskConfig):
    """Task parameters of ``DexRotate`` (the shared ones are :class:`~dexbench.tasks.base.TaskConfig`'s).

    Defaults: ``n_substeps``, ``success_threshold``, ``position_noise``, both yaw ranges and ``settle_steps``
    are the original code's (gym 0.17.3 ``ManipulateEnv`` as geometry-dex's ``<object>-rotate-v1`` used it).
    ``spawn_clearance``, ``max_penetration`` and ``max_reset_attempts`` are dexbench's (the original spawned
    the mesh origin at z = 0.2 and retried resets without bound); ``drop_height`` tests the centre of mass
    at 0.1 m where the original tested its ``object:center`` site (the mesh origin) at 0.04 m.

    Attributes:
        init_yaw_range: range (rad) of the object's initial yaw, sampled uniformly (2 finite values).
        goal_yaw_range: range (rad) of the goal yaw, sampled uniformly and independently (2 finite values).
        goal_mode: what the goal draw means (``GOAL_MODES``): ``absolute`` (the goal yaw itself: every version's
            default), ``relative`` (the initial yaw plus the draw) or ``relative_either_way`` (plus or minus it).
    """

    init_yaw_range: tuple[float, float] = (-math.pi, math.pi)
    goal_yaw_range: tuple[float, float] = (-math.pi, math.pi)
    goal_mode: str = "absolute"

    RANGE_FIELDS: ClassVar[tuple[str, ...]] = ("init_yaw_range", "goal_yaw_range")

    def __post_init__(self) -> None:
        super().__post_init__()
        if not isinstance(self.goal_mode, str) or self.goal_mode not in GOAL_MODES:
            raise ValueError(f"RotateConfig.goal_mode must be one of {list(GOAL_MODES)}, got {self.goal_mode!r}")

    def to_dict(self) -> dict[str, Any]:
        """Every field; ``goal_mode`` only when it is not ``absolute``, so records of earlier configs are unchanged."""
        out = super().to_dict()
        if out["goal_mode"] == "absolute":
            del out["goal_mode"]
        return out


def default_config() -> RotateConfig:
    """The benchmark protocol's config of ``DexRotate``."""
    return RotateConfig()


def sample_pose(rng: np.random.Generator, config: RotateConfig, frame: SpawnFrame) -> AttemptSample:
    """Draws 1 and 2 of an attempt: position noise (3 normals), then the initial yaw (1 uniform)."""
    position = np.asarray(frame.position) + rng.normal(0.0, config.position_noise, size=3)
    return AttemptSample(position, yaw_quat(rng.uniform(*config.init_yaw_range)))


def start_yaw(quat: np.ndarray) -> float:
    """The yaw (rad) of a drawn initial orientation (a rotation about z, w x y z)."""
    return 2.0 * math.atan2(float(quat[3]), float(quat[0]))


def sample_goal(rng: np.random.Generator, config: RotateConfig, start: np.ndarray) -> np.ndarray:
    """Draw 3 (and 4): the goal orientation, a yaw drawn once after the accepted attempt (``goal_mode``)."""
    yaw = rng.uniform(*config.goal_yaw_range)
    if config.goal_mode == "absolute":
        return yaw_quat(yaw)
    if config.goal_mode == "relative_either_way" and rng.random() < 0.5:
        yaw = -yaw
    return yaw_quat(start_yaw(start) + yaw)


#: An easier variant for learning checks on a CPU budget: the object starts at yaw 0 and the goal is a yaw in
#: [0.3, 0.5] rad, always a short turn the same way, so the all-zeros policy almost never succeeds but a
#: learner can. Not part of the protocol.
EASY: dict[str, Any] = {"init_yaw_range": [0.0, 0.0], "goal_yaw_range": [0.3, 0.5]}

#: The Lite track's goals (its version 2): the object starts at yaw 0 and the goal is 0.4-0.8 rad from it, either
#: way (``goal_mode="relative_either_way"``). A random policy reaches the goal at some step of 7% of the held-out
#: episodes (``EASY``: 28%); ``benchmarks/studies/lite_v2_pilot.py`` compares the candidates.
EITHER_WAY: dict[str, Any] = {
    "init_yaw_range": [0.0, 0.0],
    "goal_yaw_range": [0.4, 0.8],
    "goal_mode": "relative_either_way",
}

TASK = TaskSpec(
    name="rotate",
    id_prefix="DexRotate",
    version=2,
    config_class=RotateConfig,
    presets={"easy": EASY, "either_way": EITHER_WAY},
    sample_pose=sample_pose,
    sample_goal=sample_goal,
    doc=__doc__ or "",
    past_versions=(1,),
    dynamics={0: V0, 1: V1, 2: V2},
)
