"""Observation wrappers for DexRotate envs."""

from dexbench.wrappers.point_cloud import PointCloudObservation

__all__ = ["PointCloudObservation"]
