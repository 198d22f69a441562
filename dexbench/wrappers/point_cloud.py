"""``PointCloudObservation``: object surface points (and normals) in the current and the goal orientation.

The paper's geometry-aware policy sees "128 points sampled from the surface of the object and their surface
normal vectors ... re-sampled at each timestep", plus the same points in the goal orientation.

Settings (number of points, sampling, normalisation, normals) are one :class:`PointCloudSettings` value:
policies, buffers and encoders derive their shapes from it (``settings.channels`` per point). Pools come
from :func:`dexbench.geometry.point_set` (no MuJoCo scene is compiled for them).

Frames. Points are sampled from the object's visual mesh (after ``mesh_scale``) and put in the object's body
frame (``geom_euler`` applied, origin at the centre of mass). ``point_cloud`` is those points rotated by the
object's current orientation, ``goal_point_cloud`` the *same* points rotated by the goal orientation:
point ``i`` of both clouds is one surface point. Both are relative to the object's centre of mass with
world-aligned axes (add the observation's ``OBS_LAYOUT.object_pos`` block to get world coordinates of the
current cloud).

``normalize=True`` centres each object's points on the centroid of its point set and divides by the radius
of the smallest centred sphere holding them (per object constants: the map is invertible and keeps the
goal correspondence exact, and every cloud lies in the unit sphere). The original code normalised each
sampled cloud by its own centroid and maximum radius. Normals are rotated, never scaled: they stay unit.

``normalization="cloud"`` normalises each drawn cloud on its own instead, as the original did: the point set
stays in body-frame metres and a draw is centred on its own centroid and divided by its largest radius (the
goal cloud takes the same map, so point ``i`` of both clouds is still one surface point).

``sampling="vertices"`` draws MuJoCo's compiled vertices of the visual mesh (repeated STL corners merged:
mug 1,912 vertices, not 11,472 triangle corners) with MuJoCo's vertex normals, read from the asset cache
entry. The original code drew from MuJoCo 1.50's compiled ``mesh_vert``/``mesh_normal`` of the object;
these are MuJoCo 4's.
"""

from __future__ import annotations

import dataclasses
from collections.abc import Mapping
from typing import Any

import gymnasium as gym
import numpy as np
from gymnasium import spaces

# PointCloudSettings and Sampling live in dexbench.geometry (its point sets take them); re-exported here.
from dexbench.geometry import (
    POINT_SET_SEED,
    POINT_SET_SIZE,
    ObjectGeometry,
    PointCloudSettings,
    PointSet,
    Sampling,
    normalize_clouds,
    point_set,
)
from dexbench.geometry import build_point_set as _build_geometry_point_set
from dexbench.rotations import quat_to_mat, quats_to_mats

__all__ = [
    "POINT_SET_SEED",
    "POINT_SET_SIZE",
    "PointCloudObservation",
    "PointCloudSettings",
    "PointSet",
    "build_point_set",
    "rotate_batch",
]


def build_point_set(obj: Any, sampling: Sampling, normalize: bool, size: int | None = None) -> PointSet:
    """A point set for an ``ObjectGeometry`` (or anything with a ``geometry``, e.g. ``ObjectModel``).

    Prefer :func:`dexbench.geometry.point_set` (cached, no compiled scene needed).
    """
    geometry: ObjectGeometry = getattr(obj, "geometry", obj)
    if size is None:
        return _build_geometry_point_set(geometry, sampling, normalize)
    return _build_geometry_point_set(geometry, sampling, normalize, size)


def rotate_batch(points: np.ndarray, normals: np.ndarray | None, quats: np.ndarray) -> np.ndarray:
    """Batched form of the wrapper's cloud: (B, N, 3) points (+ normals) posed by (B, 4) quaternions."""
    rot = quats_to_mats(quats)
    out = [np.einsum("bij,bnj->bni", rot, points)]
    if normals is not None:
        out.append(np.einsum("bij,bnj->bni", rot, normals))
    return np.concatenate(out, axis=-1).astype(np.float32)


#: The body frame's orientation: the goal cloud's with ``PointCloudSettings(goal_pose="fixed")``.
IDENTITY_QUAT = np.array([1.0, 0.0, 0.0, 0.0])

#: Second word of the point-draw stream's seed (``SeedSequence([seed, DRAW_STREAM_TAG])``): the draws never
#: share the env's RNG stream. The batched wrapper seeds each sub-env's stream the same way.
DRAW_STREAM_TAG = 0x9C1D


def draw_rng(seed: int) -> np.random.Generator:
    """The point-draw RNG of an env reset with ``seed``."""
    return np.random.default_rng(np.random.SeedSequence([int(seed), DRAW_STREAM_TAG]))


def rotation_t(quat: np.ndarray) -> np.ndarray:
    """The transposed rotation matrix (3, 3) of a quaternion, normalised first: how both cloud wrappers pose points.

    ``np.linalg.norm``'s own arithmetic for a 1-d float vector (``sqrt(x.dot(x))``), without its checks.
    """
    return quat_to_mat(quat / np.sqrt(quat.dot(quat))).T


def cloud_spaces(settings: PointCloudSettings, goal_cloud: bool) -> dict[str, spaces.Box]:
    """The observation keys a point-cloud wrapper adds, with their (unbatched) spaces."""
    cloud = spaces.Box(-np.inf, np.inf, (settings.num_points, settings.channels), np.float32)
    return {"point_cloud": cloud} | ({"goal_point_cloud": cloud} if goal_cloud else {})


def settings_from(
    settings: PointCloudSettings | Mapping[str, Any] | None, overrides: dict[str, Any]
) -> PointCloudSettings:
    if settings is None:
        settings = PointCloudSettings()
    elif isinstance(settings, Mapping):
        settings = PointCloudSettings.from_dict(settings)
    elif not isinstance(settings, PointCloudSettings):
        raise TypeError(f"settings must be a PointCloudSettings or its dict, got {type(settings).__name__}")
    overrides = {k: v for k, v in overrides.items() if v is not None}
    return dataclasses.replace(settings, **overrides) if overrides else settings


class PointCloudObservation(gym.ObservationWrapper, gym.utils.RecordConstructorArgs):
    """Add ``point_cloud`` (and ``goal_point_cloud``) to a DexRotate env's ``Dict`` observation.

    Args:
        env: a DexRotate env (single- or multi-object), possibly wrapped.
        settings: a :class:`PointCloudSettings` (or its dict); default: the paper's 128 surface points with
            normals, normalised. Clouds are ``(settings.num_points, settings.channels)`` float32.
        goal_cloud: also add ``goal_point_cloud``, the same points in the goal orientation.
        num_points, normals, sampling, normalize: overrides of the matching ``settings`` fields (the
            wrapper's keyword arguments before settings existed).

    Draws are seeded by ``reset(seed=...)`` (own RNG stream; the env's RNG is untouched).
    """

    def __init__(
        self,
        env: gym.Env,
        settings: PointCloudSettings | Mapping[str, Any] | None = None,
        *,
        goal_cloud: bool = True,
        num_points: int | None = None,
        normals: bool | None = None,
        sampling: Sampling | None = None,
        normalize: bool | None = None,
    ) -> None:
        overrides = dict(num_points=num_points, normals=normals, sampling=sampling, normalize=normalize)
        self.settings = settings_from(settings, overrides)
        gym.utils.RecordConstructorArgs.__init__(self, settings=self.settings.to_dict(), goal_cloud=goal_cloud)
        gym.ObservationWrapper.__init__(self, env)
        if not isinstance(env.observation_space, spaces.Dict) or "achieved_goal" not in env.observation_space.spaces:
            raise TypeError("PointCloudObservation wraps a DexRotate env (Dict observation with achieved_goal)")
        for key in ("point_cloud", "goal_point_cloud"):
            if key in env.observation_space.spaces:
                raise ValueError(f"observation already has {key!r}: PointCloudObservation applied twice?")
        self.goal_cloud = bool(goal_cloud)
        extra = cloud_spaces(self.settings, self.goal_cloud)
        self.observation_space = spaces.Dict({**env.observation_space.spaces, **extra})
        self._rng = np.random.default_rng()
        self._point_sets: dict[str, PointSet] = {}  # per object, for a dict lookup per step

    @property
    def num_points(self) -> int:
        """Points per cloud (``settings.num_points``)."""
        return self.settings.num_points

    def point_set(self, object_name: str | None = None) -> PointSet:
        """The presampled point set of ``object_name`` (default: the current object)."""
        base = self.env.unwrapped
        name = object_name or base.object_name
        pset = self._point_sets.get(name)
        if pset is None:
            pset = self._point_sets[name] = point_set(name, self.settings, base.collision)
        return pset

    def reset(self, *, seed: int | None = None, options: dict[str, Any] | None = None):
        """Reset the env; a seed also re-seeds the point draws."""
        if seed is not None:
            self._rng = draw_rng(seed)
        return super().reset(seed=seed, options=options)

    def observation(self, observation: dict[str, np.ndarray]) -> dict[str, np.ndarray]:
        """Add freshly drawn clouds to ``observation`` (a new dict; the input is not changed)."""
        pset = self.point_set()
        idx = self._rng.integers(0, len(pset.points), self.settings.num_points)
        points, normals = pset.points[idx], pset.normals[idx]
        if self.settings.per_cloud:
            points = normalize_clouds(points)
        out = dict(observation)
        out["point_cloud"] = self._rotate(points, normals, observation["achieved_goal"])
        if self.goal_cloud:
            goal = observation["desired_goal"] if self.settings.goal_pose == "goal" else IDENTITY_QUAT
            out["goal_point_cloud"] = self._rotate(points, normals, goal)
        return out

    def _rotate(self, points: np.ndarray, normals: np.ndarray, quat: np.ndarray) -> np.ndarray:
        rot_t = rotation_t(quat)
        if not self.settings.normals:
            return (points @ rot_t).astype(np.float32)
        return np.concatenate((points @ rot_t, normals @ rot_t), axis=1).astype(np.float32)
