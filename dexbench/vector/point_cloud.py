"""``BatchedPointCloudObservation``: :class:`~dexbench.PointCloudObservation` for a whole vector env at once.

Sub-env ``i`` gets the same points as ``PointCloudObservation`` on a single env reset with the same seed: its
own draw stream (the single wrapper's ``draw_rng(seed_i)``), one draw of ``num_points`` point-set indices per
observation it returns (in ``SameStep`` mode: the final observation's draw first, then the new episode's), the same
point set per object and the same rotation arithmetic. The per-sub-env part is the index draw and a 3x3 rotation
matrix; gathering the points and posing both clouds is one batched matmul over all sub-envs.
"""

from __future__ import annotations

from collections.abc import Mapping
from typing import Any

import numpy as np
from gymnasium import spaces
from gymnasium.vector import AutoresetMode, VectorEnv, VectorWrapper
from gymnasium.vector.utils import batch_space

from dexbench.geometry import PointSet, normalize_clouds, point_set
from dexbench.vector.options import reset_mask_of, seeds_of
from dexbench.wrappers.point_cloud import (
    IDENTITY_QUAT,
    PointCloudSettings,
    Sampling,
    cloud_spaces,
    draw_rng,
    rotation_t,
    settings_from,
)


class BatchedPointCloudObservation(VectorWrapper):
    """Add ``point_cloud`` (and ``goal_point_cloud``) to a :class:`DexHandVectorEnv`'s observations.

    Args:
        env: a ``DexHandVectorEnv`` (possibly wrapped).
        settings, goal_cloud, num_points, normals, sampling, normalize: as
            :class:`~dexbench.PointCloudObservation` (a :class:`PointCloudSettings` or its dict, and overrides).
        shared_object_draws: sub-envs of one object seed their draws with the seed of the first of them, so
            sub-envs stepped in lockstep draw the same points, as the original's envs did (each seeded its own
            ``RandomState(args.seed)``, ``wrappers.py:13``); off, each sub-env has its own stream.

    Clouds are float32 ``(N, num_points, settings.channels)``. ``reset(seed=...)`` re-seeds the draws of the
    sub-envs it resets with a seed; with ``options["reset_mask"]`` the other sub-envs keep their clouds.
    """

    def __init__(
        self,
        env: VectorEnv,
        settings: PointCloudSettings | Mapping[str, Any] | None = None,
        *,
        goal_cloud: bool = True,
        num_points: int | None = None,
        normals: bool | None = None,
        sampling: Sampling | None = None,
        normalize: bool | None = None,
        shared_object_draws: bool = False,
    ) -> None:
        super().__init__(env)
        self.shared_object_draws = bool(shared_object_draws)
        if not hasattr(env.unwrapped, "sub_env_objects"):
            raise TypeError("BatchedPointCloudObservation wraps a DexHandVectorEnv")
        overrides = dict(num_points=num_points, normals=normals, sampling=sampling, normalize=normalize)
        self.settings = settings_from(settings, overrides)
        self.goal_cloud = bool(goal_cloud)
        extra = cloud_spaces(self.settings, self.goal_cloud)
        self.single_observation_space = spaces.Dict({**env.single_observation_space.spaces, **extra})
        self.observation_space = batch_space(self.single_observation_space, self.num_envs)
        self._rngs = [np.random.default_rng() for _ in range(self.num_envs)]
        self._point_sets: dict[str, PointSet] = {}
        self._last: dict[str, np.ndarray] = {}
        self._goal_quats = np.full((self.num_envs, 4), np.nan)  # the goals _goal_rot_t holds (NaN: none yet)
        self._goal_rot_t = np.empty((self.num_envs, 3, 3))

    @property
    def num_points(self) -> int:
        """Points per cloud (``settings.num_points``)."""
        return self.settings.num_points

    def point_set(self, object_name: str) -> PointSet:
        """The presampled point set of ``object_name`` (the single wrapper's point set for the same settings)."""
        pset = self._point_sets.get(object_name)
        if pset is None:
            pset = self._point_sets[object_name] = point_set(object_name, self.settings, self.env.unwrapped.collision)
        return pset

    def reset(self, *, seed: Any = None, options: dict[str, Any] | None = None) -> tuple[dict, dict]:
        """Reset the vector env; sub-envs reset with a seed re-seed their point draws."""
        mask = reset_mask_of(dict(options or {}), self.num_envs)
        seeds = seeds_of(seed, self.num_envs)
        obs, infos = self.env.reset(seed=seed, options=options)
        if self.shared_object_draws:
            names = self.env.unwrapped.sub_env_objects
            first = {name: i for i, name in reversed(list(enumerate(names)))}  # each object's first sub-env
            seeds = [seeds[first[name]] for name in names]
        for i, s in enumerate(seeds):
            if mask[i] and s is not None:
                self._rngs[i] = draw_rng(s)
        return self._with_clouds(obs, np.flatnonzero(mask)), infos

    def step(self, actions: Any) -> tuple[dict, np.ndarray, np.ndarray, np.ndarray, dict]:
        """Step the vector env and add fresh clouds (to ``final_obs`` too in ``SameStep`` mode)."""
        final_names = None
        obs, rewards, terminated, truncated, infos = self.env.step(actions)
        if "final_obs" in infos and self.env.metadata.get("autoreset_mode") == AutoresetMode.SAME_STEP:
            final_names = infos["final_info"]["object"]
            infos = dict(infos)
            infos["final_obs"] = self._final_clouds(infos["final_obs"], infos["_final_obs"], final_names)
        return self._with_clouds(obs, np.arange(self.num_envs)), rewards, terminated, truncated, infos

    def _final_clouds(self, final_obs: np.ndarray, mask: np.ndarray, names: np.ndarray) -> np.ndarray:
        """Clouds of the ended sub-envs' last observations (drawn before the new episode's)."""
        out = final_obs.copy()
        for i in np.flatnonzero(mask).tolist():
            one = {key: value[None] for key, value in final_obs[i].items()}
            clouds = self._draw(one, [i], [names[i]])
            out[i] = {**final_obs[i], **{key: value[0] for key, value in clouds.items()}}
        return out

    def _with_clouds(self, obs: dict[str, np.ndarray], ids: np.ndarray) -> dict[str, np.ndarray]:
        """``obs`` with clouds: freshly drawn for ``ids``, the previous ones for the other sub-envs."""
        names = self.env.unwrapped.sub_env_objects
        rows = obs if ids.size == self.num_envs else {k: v[ids] for k, v in obs.items()}
        fresh = self._draw(rows, ids.tolist(), [names[i] for i in ids])
        out = dict(obs)
        for key, value in fresh.items():
            if key not in self._last:
                self._last[key] = np.zeros((self.num_envs, *value.shape[1:]), np.float32)
            self._last[key][ids] = value
            out[key] = self._last[key].copy()
        return out

    def _draw(self, obs: dict[str, np.ndarray], ids: list[int], names: list[str]) -> dict[str, np.ndarray]:
        """Draw each listed sub-env's points from its point set and pose them (batched over the sub-envs)."""
        k, n, with_normals = len(ids), self.num_points, self.settings.normals
        points = np.empty((k, n, 3))
        normals = np.empty((k, n, 3)) if with_normals else None
        for row, (i, name) in enumerate(zip(ids, names, strict=True)):
            pset = self.point_set(name)
            idx = self._rngs[i].integers(0, len(pset.points), n)
            points[row] = pset.points.take(idx, axis=0)  # ndarray.take: a fraction of fancy indexing's cost
            if normals is not None:
                normals[row] = pset.normals.take(idx, axis=0)
        if self.settings.per_cloud:
            points = normalize_clouds(points)
        out = {"point_cloud": self._pose(points, normals, _rotations_t(obs["achieved_goal"]))}
        if self.goal_cloud:
            goals = obs["desired_goal"]
            if self.settings.goal_pose == "fixed":  # the body frame: the single wrapper's IDENTITY_QUAT
                goals = np.broadcast_to(IDENTITY_QUAT, goals.shape)
            out["goal_point_cloud"] = self._pose(points, normals, self._goal_rotations_t(goals, ids))
        return out

    def _goal_rotations_t(self, quats: np.ndarray, ids: list[int]) -> np.ndarray:
        """:func:`_rotations_t` of the listed sub-envs' goals, recomputed only where a goal changed."""
        changed = ~(self._goal_quats[ids] == quats).all(axis=1)
        if changed.any():
            rows = np.asarray(ids)[changed]
            self._goal_rot_t[rows] = _rotations_t(quats[changed])
            self._goal_quats[rows] = quats[changed]
        return self._goal_rot_t[ids]

    def _pose(self, points: np.ndarray, normals: np.ndarray | None, rot_t: np.ndarray) -> np.ndarray:
        """Rotate (k, n, 3) points (and normals) by (k, 3, 3) transposed rotations, as the single wrapper."""
        posed = np.matmul(points, rot_t)
        if normals is None:
            return posed.astype(np.float32)
        return np.concatenate((posed, np.matmul(normals, rot_t)), axis=2).astype(np.float32)


def _rotations_t(quats: np.ndarray) -> np.ndarray:
    """Transposed rotation matrices (k, 3, 3) of (k, 4) quaternions, row by row (the single wrapper's function)."""
    rot_t = np.empty((len(quats), 3, 3))
    for row, quat in enumerate(quats):
        rot_t[row] = rotation_t(quat)
    return rot_t
