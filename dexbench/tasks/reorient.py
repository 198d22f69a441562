"""``DexReorient``: the Shadow hand turns an object to a goal orientation anywhere in SO(3).

The reference is gym 0.17.3's ``ManipulateEnv`` with ``target_rotation="xyz"`` (the ``HandManipulate*Rotate
XYZ`` family): the initial orientation and the goal are each an axis-angle rotation with the angle uniform in
[-pi, pi) and the axis uniform in the cube [-1, 1]^3, normalised (``quat_from_angle_and_axis``); success is a
rotation angle under ``rotation_threshold`` = 0.1 rad, position ignored (``target_position="ignore"``). The
initial draws come in the reference's order (rotation, then position noise); the goal rotation is drawn on
its own (identity times the draw), as the reference does for ``"xyz"``. Like ``DexRotate``, the angle treats
``q`` and ``-q`` as one orientation (the reference's ``2 arccos(w)`` without the absolute value scores a goal
reached the long way round as a 2 pi error; the environment page measures it for the rotate task).

Everything else is ``DexRotate``'s: the hand, actions, observation, reward types, episode length, settle
steps, the penetration lift, the drop test and the retry bound. Because a turned object's lowest point moves,
each attempt spawns the object so that its bounding box, turned by the drawn orientation, clears the palm by
``spawn_clearance``.

Version history:

- ``v1``: first version, with ``DexRotate-v1``'s dynamics (mass by MuJoCo's legacy rule at density 567).
- ``v2``: ``DexRotate-v2``'s dynamics: the object's mass and inertia are the original engine's (density 567
  times the equivalent-inertia box's volume, inertia scaled alike, centre of mass unchanged) and its reset
  check (an attempt resting deeper than 0.8 x ``max_penetration`` after settling is rejected). Everything else
  is v1's. v1 ids stay makeable with v1's dynamics (:data:`dexbench.dynamics.V1`; as ``DexRotate``'s past
  versions: gymnasium's out-of-date warning, no ``vector_entry_point``).

RNG draw order on the env's ``np_random`` (part of the version's contract): per reset attempt, 1. the initial
angle ``rng.uniform(*init_angle_range)``, 2. its axis ``rng.uniform(-1, 1, size=3)``, 3. position noise
``rng.normal(0, position_noise, size=3)``; once, after the accepted attempt, 4. the goal angle
``rng.uniform(*goal_angle_range)``, 5. its axis ``rng.uniform(-1, 1, size=3)``.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import ClassVar

import numpy as np

from dexbench.dynamics import V1, V2
from dexbench.tasks.base import AttemptSample, SpawnFrame, TaskConfig, TaskSpec


@dataclass(frozen=True)
class ReorientConfig(TaskConfig):
    """Task parameters of ``DexReorient`` (the shared ones are :class:`~dexbench.tasks.base.TaskConfig`'s).

    Attributes:
        init_angle_range: range (rad) of the initial rotation's angle about a random axis (2 finite values).
        goal_angle_range: range (rad) of the goal rotation's angle about a random axis (2 finite values).
    """

    init_angle_range: tuple[float, float] = (-math.pi, math.pi)
    goal_angle_range: tuple[float, float] = (-math.pi, math.pi)

    RANGE_FIELDS: ClassVar[tuple[str, ...]] = ("init_angle_range", "goal_angle_range")


def default_config() -> ReorientConfig:
    """The benchmark protocol's config of ``DexReorient``."""
    return ReorientConfig()


def quat_from_angle_and_axis(angle: float, axis: np.ndarray) -> np.ndarray:
    """The unit quaternion (gym 0.17.3's ``quat_from_angle_and_axis``) of ``angle`` about ``axis``."""
    axis = np.asarray(axis, dtype=np.float64) / np.linalg.norm(axis)
    quat = np.concatenate([[np.cos(angle / 2.0)], np.sin(angle / 2.0) * axis])
    return quat / np.linalg.norm(quat)


def _random_rotation(rng: np.random.Generator, angle_range: tuple[float, float]) -> np.ndarray:
    angle = rng.uniform(*angle_range)
    return quat_from_angle_and_axis(angle, rng.uniform(-1.0, 1.0, size=3))


def sample_pose(rng: np.random.Generator, config: ReorientConfig, frame: SpawnFrame) -> AttemptSample:
    """Draws 1-3 of an attempt: the initial rotation (angle, axis), then position noise (3 normals)."""
    quat = _random_rotation(rng, config.init_angle_range)
    position = frame.lifted_for(quat, config.spawn_clearance) + rng.normal(0.0, config.position_noise, size=3)
    return AttemptSample(position, quat)


def sample_goal(rng: np.random.Generator, config: ReorientConfig, start: np.ndarray) -> np.ndarray:
    """Draws 4 and 5: the goal orientation, an angle about a random axis (``start`` is not used)."""
    return _random_rotation(rng, config.goal_angle_range)


#: A short turn for learning checks on a CPU budget: the object starts unrotated and the goal is a turn of
#: 0.3-0.5 rad about a random axis. Not part of the protocol.
EASY = {"init_angle_range": [0.0, 0.0], "goal_angle_range": [0.3, 0.5]}

TASK = TaskSpec(
    name="reorient",
    id_prefix="DexReorient",
    version=2,
    config_class=ReorientConfig,
    presets={"easy": EASY},
    sample_pose=sample_pose,
    sample_goal=sample_goal,
    doc=__doc__ or "",
    dynamics={1: V1, 2: V2},
)
