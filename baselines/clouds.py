"""Point-cloud settings of a training run and the clouds of sampled batches, regenerated on the device.

The settings are one ``dexbench.wrappers.point_cloud.PointCloudSettings`` instance: the env's cloud wrapper,
the cloud poser of the replay batches, the PointNet's ``in_channels`` (2 x ``settings.channels``) and the
policy card all take them from it.

The buffer stores no clouds (6 KiB a transition at 128 x 6 x 2 float32): a batch's clouds are fresh draws from
the object's point set (the wrapper's), posed by the sampled ``achieved_goal`` and the (relabelled)
``desired_goal``; the paper re-samples the points every step, so a fresh draw is as valid as a stored one, and
the goal cloud stays consistent with a relabelled goal.
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import Any

import numpy as np
import torch as th

from baselines.configs import CLOUD_KINDS
from dexbench.wrappers.point_cloud import PointCloudSettings


def make_settings(num_points: int, kind: str = "surface", goal_pose: str = "goal") -> PointCloudSettings:
    """The training clouds of ``kind`` (:data:`CLOUD_KINDS`) with ``num_points`` points and normals."""
    if kind == "surface":
        return PointCloudSettings(num_points=num_points, goal_pose=goal_pose)
    if kind == "original":
        return PointCloudSettings(
            num_points=num_points,
            sampling="vertices",
            vertex_normals="original",
            normalization="cloud",
            goal_pose=goal_pose,
        )
    raise ValueError(f"clouds must be one of {CLOUD_KINDS}, got {kind!r}")


def run_settings(config: Any) -> PointCloudSettings:
    """The cloud settings of a run's ``TrainConfig`` (its ``num_points``, ``clouds`` and ``goal_pose``)."""
    return make_settings(config.num_points, config.clouds, getattr(config, "goal_pose", "goal"))


class CloudPoser:
    """Clouds of batch rows: per-object point sets on ``device``, posed by quaternions (w, x, y, z)."""

    def __init__(self, objects: Sequence[str], settings: PointCloudSettings, collision: str, device: th.device) -> None:
        from dexbench.geometry import point_set

        point_sets = [point_set(name, settings, collision) for name in objects]
        size = max(len(p.points) for p in point_sets)
        width = settings.channels
        table = np.zeros((len(point_sets), size, width), np.float32)
        for i, pset in enumerate(point_sets):
            values = np.concatenate([pset.points, pset.normals], axis=1) if width == 6 else pset.points
            table[i, : len(values)] = values
        self.table = th.as_tensor(table, device=device)
        self.lengths = th.as_tensor([len(p.points) for p in point_sets], device=device)
        self.num_points, self.width, self.device = int(settings.num_points), width, device
        self.per_cloud = settings.per_cloud
        self.goal_pose = settings.goal_pose
        self.generator = th.Generator(device=device)
        self.generator.manual_seed(0)

    def draw(self, obj: np.ndarray, generator: th.Generator | None = None) -> th.Tensor:
        """Body-frame points (+ normals) of the rows' objects: (B, N, C), ``num_points`` uniform point set draws.

        ``generator``: another stream than the poser's own (a probe that must not move the training draws).
        """
        rows = th.as_tensor(obj, device=self.device)
        u = th.rand((len(obj), self.num_points), generator=generator or self.generator, device=self.device)
        idx = (u * self.lengths[rows, None]).long()
        body = self.table[rows[:, None], idx]
        if self.per_cloud:  # each cloud by its own centroid and largest radius (normals untouched)
            xyz = body[..., :3] - body[..., :3].mean(dim=1, keepdim=True)
            radius = xyz.norm(dim=-1).amax(dim=1).clamp_min(1e-12)[:, None, None]
            body = th.cat([xyz / radius, body[..., 3:]], dim=-1)
        return body

    def pose_goal(self, body: th.Tensor, quats: np.ndarray | th.Tensor) -> th.Tensor:
        """The goal clouds of ``body``: posed by the goals ``quats``, or unrotated with ``goal_pose="fixed"``."""
        return body if self.goal_pose == "fixed" else self.pose(body, quats)

    def pose(self, body: th.Tensor, quats: np.ndarray | th.Tensor) -> th.Tensor:
        """``body`` clouds rotated by ``quats`` (B, 4): the wrapper's ``rotate_batch`` on the device.

        ``quats`` on the host (numpy, float64 arithmetic as the wrapper's) or a tensor on the device (float32 there,
        for device collection).
        """
        from dexbench.rotations import quats_to_mats

        if isinstance(quats, th.Tensor):
            rot = quats_to_mats_torch(quats.to(th.float32))
        else:
            rot = th.as_tensor(quats_to_mats(quats), dtype=th.float32, device=self.device)
        parts = [body[..., :3] @ rot.transpose(1, 2)]
        if self.width == 6:
            parts.append(body[..., 3:] @ rot.transpose(1, 2))
        return th.cat(parts, dim=-1)


def quats_to_mats_torch(quats: th.Tensor) -> th.Tensor:
    """Rotation matrices (B, 3, 3) of quaternions (B, 4) (w, x, y, z; normalised here), on their device."""
    q = quats / quats.norm(dim=-1, keepdim=True)
    w, x, y, z = q.unbind(-1)
    rows = [
        th.stack([1 - 2 * (y * y + z * z), 2 * (x * y - w * z), 2 * (x * z + w * y)], -1),
        th.stack([2 * (x * y + w * z), 1 - 2 * (x * x + z * z), 2 * (y * z - w * x)], -1),
        th.stack([2 * (x * z - w * y), 2 * (y * z + w * x), 1 - 2 * (x * x + y * y)], -1),
    ]
    return th.stack(rows, dim=-2)
