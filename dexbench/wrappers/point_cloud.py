"""``PointCloudObservation``: object surface points (and normals) in the current and the goal orientation.

The paper's geometry-aware policy sees "128 points sampled from the surface of the object and their surface
normal vectors ... re-sampled at each timestep", plus the same points in the goal orientation.

Frames. Points are sampled from the object's visual mesh (after ``mesh_scale``) and put in the object's body
frame (``geom_euler`` applied, origin at the centre of mass). ``point_cloud`` is those points rotated by the
object's current orientation, ``goal_point_cloud`` the *same* points rotated by the goal orientation:
point ``i`` of both clouds is one surface point. Both are relative to the object's centre of mass with
world-aligned axes (add ``observation[48:51]`` to get world coordinates of the current cloud).

``normalize=True`` centres each object's points on the centroid of its point pool and divides by the radius
of the smallest centred sphere holding them (per object constants: the map is invertible and keeps the
goal correspondence exact, and every cloud lies in the unit sphere). The original code normalised each
sampled cloud by its own centroid and maximum radius. Normals are rotated, never scaled: they stay unit.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any, Literal

import gymnasium as gym
import mujoco
import numpy as np
import trimesh
from gymnasium import spaces

from dexbench.models import ObjectModel

Sampling = Literal["surface", "vertices"]
SAMPLINGS: tuple[Sampling, ...] = ("surface", "vertices")
#: Surface points presampled once per object; each step draws ``num_points`` of them uniformly.
POOL_SIZE = 16384
#: Seed of the per-object pool (the pool is a property of the object, not of the episode).
POOL_SEED = 0


@dataclass(frozen=True)
class PointPool:
    """Presampled points and unit normals of one object, body frame, already normalised if asked.

    Attributes:
        points: (P, 3) points.
        normals: (P, 3) unit normals.
        center: body-frame centre subtracted when normalising (zeros otherwise).
        scale: divisor applied after centring (1 otherwise).
    """

    points: np.ndarray
    normals: np.ndarray
    center: np.ndarray
    scale: float


def build_pool(obj: ObjectModel, sampling: Sampling, normalize: bool, size: int = POOL_SIZE) -> PointPool:
    """Presample an object's surface (area-weighted, face normals) or take its vertices (vertex normals)."""
    mesh = trimesh.load(obj.geometry.visual_mesh, force="mesh", process=False)
    if sampling == "surface":
        points, faces = trimesh.sample.sample_surface(mesh, size, seed=POOL_SEED)
        normals = mesh.face_normals[faces]
    else:
        points, normals = mesh.vertices, mesh.vertex_normals
    rot = obj.geometry.geom_rotation()
    points = obj.geometry.mesh_to_body(np.asarray(points, dtype=np.float64))
    normals = np.asarray(normals, dtype=np.float64) @ rot.T
    normals /= np.linalg.norm(normals, axis=1, keepdims=True)
    center, scale = np.zeros(3), 1.0
    if normalize:
        center = points.mean(axis=0)
        scale = float(np.linalg.norm(points - center, axis=1).max())
        points = (points - center) / scale
    return PointPool(np.ascontiguousarray(points), np.ascontiguousarray(normals), center, scale)


def _quat_to_mat(quat: np.ndarray) -> np.ndarray:
    mat = np.empty(9)
    mujoco.mju_quat2Mat(mat, np.asarray(quat, dtype=np.float64))
    return mat.reshape(3, 3)


def quats_to_mats(quats: np.ndarray) -> np.ndarray:
    """Rotation matrices (B, 3, 3) of quaternions (B, 4) (w, x, y, z; normalised here)."""
    q = np.asarray(quats, dtype=np.float64)
    w, x, y, z = (q / np.linalg.norm(q, axis=-1, keepdims=True)).T
    return np.stack(
        [
            np.stack([1 - 2 * (y * y + z * z), 2 * (x * y - w * z), 2 * (x * z + w * y)], -1),
            np.stack([2 * (x * y + w * z), 1 - 2 * (x * x + z * z), 2 * (y * z - w * x)], -1),
            np.stack([2 * (x * z - w * y), 2 * (y * z + w * x), 1 - 2 * (x * x + y * y)], -1),
        ],
        axis=-2,
    )


def rotate_batch(points: np.ndarray, normals: np.ndarray | None, quats: np.ndarray) -> np.ndarray:
    """Batched form of the wrapper's cloud: (B, N, 3) points (+ normals) posed by (B, 4) quaternions."""
    rot = quats_to_mats(quats)
    out = [np.einsum("bij,bnj->bni", rot, points)]
    if normals is not None:
        out.append(np.einsum("bij,bnj->bni", rot, normals))
    return np.concatenate(out, axis=-1).astype(np.float32)


class PointCloudObservation(gym.ObservationWrapper, gym.utils.RecordConstructorArgs):
    """Add ``point_cloud`` (and ``goal_point_cloud``) to a DexRotate env's ``Dict`` observation.

    Args:
        env: a DexRotate env (single- or multi-object), possibly wrapped.
        num_points: points per cloud (the paper: 128).
        normals: append unit surface normals: clouds are (N, 6) instead of (N, 3).
        goal_cloud: also add ``goal_point_cloud``, the same points in the goal orientation.
        sampling: ``"surface"`` (area-weighted, from a per-object pool) or ``"vertices"`` (random mesh
            vertices with vertex normals, as the original code did).
        normalize: centre and scale every object's points into the unit sphere (see the module doc).

    Draws are seeded by ``reset(seed=...)`` (own RNG stream; the env's RNG is untouched).
    """

    def __init__(
        self,
        env: gym.Env,
        num_points: int = 128,
        normals: bool = True,
        goal_cloud: bool = True,
        sampling: Sampling = "surface",
        normalize: bool = True,
    ) -> None:
        gym.utils.RecordConstructorArgs.__init__(
            self, num_points=num_points, normals=normals, goal_cloud=goal_cloud, sampling=sampling,
            normalize=normalize,
        )  # fmt: skip
        gym.ObservationWrapper.__init__(self, env)
        if not isinstance(env.observation_space, spaces.Dict) or "achieved_goal" not in env.observation_space.spaces:
            raise TypeError("PointCloudObservation wraps a DexRotate env (Dict observation with achieved_goal)")
        if int(num_points) < 1:
            raise ValueError(f"num_points must be >= 1, got {num_points}")
        if sampling not in SAMPLINGS:
            raise ValueError(f"sampling must be one of {SAMPLINGS}, got {sampling!r}")
        for key in ("point_cloud", "goal_point_cloud"):
            if key in env.observation_space.spaces:
                raise ValueError(f"observation already has {key!r}: PointCloudObservation applied twice?")
        self.num_points, self.normals, self.goal_cloud = int(num_points), bool(normals), bool(goal_cloud)
        self.sampling, self.normalize = sampling, bool(normalize)
        width = 6 if self.normals else 3
        cloud = spaces.Box(-np.inf, np.inf, (self.num_points, width), np.float32)
        extra = {"point_cloud": cloud} | ({"goal_point_cloud": cloud} if self.goal_cloud else {})
        self.observation_space = spaces.Dict({**env.observation_space.spaces, **extra})
        self._pools: dict[str, PointPool] = {}
        self._rng = np.random.default_rng()

    def pool(self, object_name: str | None = None) -> PointPool:
        """The presampled pool of ``object_name`` (default: the current object)."""
        base = self.env.unwrapped
        name = object_name or base.object_name
        pool = self._pools.get(name)
        if pool is None:
            obj = base.object_model if name == base.object_name else None
            if obj is None:
                from dexbench.models import object_model

                obj = object_model(name, base.collision, base.config.spawn_clearance)
            pool = self._pools[name] = build_pool(obj, self.sampling, self.normalize)
        return pool

    def reset(self, *, seed: int | None = None, options: dict[str, Any] | None = None):
        """Reset the env; a seed also re-seeds the point draws."""
        if seed is not None:
            self._rng = np.random.default_rng(np.random.SeedSequence([int(seed), 0x9C1D]))
        return super().reset(seed=seed, options=options)

    def observation(self, observation: dict[str, np.ndarray]) -> dict[str, np.ndarray]:
        """Add freshly drawn clouds to ``observation`` (a new dict; the input is not changed)."""
        pool = self.pool()
        idx = self._rng.integers(0, len(pool.points), self.num_points)
        points, normals = pool.points[idx], pool.normals[idx]
        out = dict(observation)
        out["point_cloud"] = self._rotate(points, normals, observation["achieved_goal"])
        if self.goal_cloud:
            out["goal_point_cloud"] = self._rotate(points, normals, observation["desired_goal"])
        return out

    def _rotate(self, points: np.ndarray, normals: np.ndarray, quat: np.ndarray) -> np.ndarray:
        rot = _quat_to_mat(quat / np.linalg.norm(quat))
        if not self.normals:
            return (points @ rot.T).astype(np.float32)
        return np.concatenate((points @ rot.T, normals @ rot.T), axis=1).astype(np.float32)
