"""A HER replay buffer that stores which object a transition saw instead of its point clouds.

128 x 6 float32 clouds (current + goal) cost 6 KiB a transition: 6 GiB for a 1M buffer. The clouds are a
function of (object, pose, random draw): the paper re-samples the points every step, so any fresh draw from
the object's surface is as valid as the stored one. This buffer keeps one int16 object index per transition
(2 bytes) and, at sample time, draws new points from the same per-object pools
:class:`~dexbench.PointCloudObservation` uses and poses them with the sampled ``achieved_goal`` and the
(possibly HER-relabelled) ``desired_goal`` — which also keeps the goal cloud consistent with relabelled goals,
something storing clouds would get wrong.
"""

from __future__ import annotations

from typing import Any

import numpy as np
from gymnasium import spaces
from stable_baselines3.her import HerReplayBuffer

from dexbench.objects import ALL_OBJECTS
from dexbench.wrappers.point_cloud import PointPool, build_pool, rotate_batch

CLOUD_KEYS = ("point_cloud", "goal_point_cloud")
OBJECT_INDEX = {name: i for i, name in enumerate(ALL_OBJECTS)}


class CompactCloudHerReplayBuffer(HerReplayBuffer):
    """``HerReplayBuffer`` regenerating ``point_cloud`` / ``goal_point_cloud`` at sample time.

    Args:
        *args: as ``HerReplayBuffer`` (the observation space includes the cloud keys).
        sampling: the wrapper's ``sampling``.
        normalize: the wrapper's ``normalize``.
        collision: collision mode of the envs (locates the prepared assets).
        **kwargs: as ``HerReplayBuffer``.
    """

    def __init__(
        self,
        buffer_size: int,
        observation_space: spaces.Dict,
        action_space: spaces.Space,
        *args: Any,
        sampling: str = "surface",
        normalize: bool = True,
        collision: str = "coacd",
        **kwargs: Any,
    ) -> None:
        cloud = observation_space["point_cloud"]
        self.num_points, self.cloud_width = cloud.shape
        self.has_goal_cloud = "goal_point_cloud" in observation_space.spaces
        self.sampling, self.normalize, self.collision = sampling, normalize, collision
        compact = spaces.Dict({k: v for k, v in observation_space.spaces.items() if k not in CLOUD_KEYS})
        super().__init__(buffer_size, compact, action_space, *args, **kwargs)
        self.full_observation_space = observation_space
        self.object_index = np.full((self.buffer_size, self.n_envs), -1, dtype=np.int16)
        self._pools: dict[int, PointPool] = {}
        self._sampling_rows: tuple[np.ndarray, np.ndarray] | None = None

    def __getstate__(self) -> dict[str, Any]:
        state = super().__getstate__()
        state["_pools"] = {}  # rebuilt from the asset cache on demand
        return state

    def pool(self, index: int) -> PointPool:
        """The point pool of ``ALL_OBJECTS[index]`` (built on first use)."""
        if index not in self._pools:
            from dexbench.models import object_model

            self._pools[index] = build_pool(object_model(ALL_OBJECTS[index], self.collision), self.sampling,
                                            self.normalize)  # fmt: skip
        return self._pools[index]

    def add(self, obs, next_obs, action, reward, done, infos) -> None:  # noqa: D102
        self.object_index[self.pos] = [OBJECT_INDEX[info["object"]] for info in infos]
        super().add(obs, next_obs, action, reward, done, infos)

    def _get_real_samples(self, batch_indices, env_indices, env=None):
        self._sampling_rows = (batch_indices, env_indices)
        return super()._get_real_samples(batch_indices, env_indices, env)

    def _get_virtual_samples(self, batch_indices, env_indices, env=None):
        self._sampling_rows = (batch_indices, env_indices)
        return super()._get_virtual_samples(batch_indices, env_indices, env)

    def _normalize_obs(self, obs, env=None):
        """Called by the parent on every sampled (and relabelled) observation dict: add fresh clouds."""
        obs = dict(obs)
        if self._sampling_rows is not None:
            objects = self.object_index[self._sampling_rows]
            current = np.empty((len(objects), self.num_points, self.cloud_width), dtype=np.float32)
            goal = np.empty_like(current) if self.has_goal_cloud else None
            for index in np.unique(objects):
                rows = np.flatnonzero(objects == index)
                pool = self.pool(int(index))
                idx = np.random.randint(0, len(pool.points), size=(len(rows), self.num_points))
                normals = pool.normals[idx] if self.cloud_width == 6 else None
                current[rows] = rotate_batch(pool.points[idx], normals, obs["achieved_goal"][rows])
                if goal is not None:
                    goal[rows] = rotate_batch(pool.points[idx], normals, obs["desired_goal"][rows])
            obs["point_cloud"] = current
            if goal is not None:
                obs["goal_point_cloud"] = goal
        return super()._normalize_obs(obs, env)
