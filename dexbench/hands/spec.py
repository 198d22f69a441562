"""The hand spec: everything the scene, the spaces, the spawn frame and the observation layout read of a hand."""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path


@dataclass(frozen=True)
class HandSpec:
    """One robot hand: its model source, joint and actuator names, where the object sits, its observation blocks.

    Attributes:
        name: the ``hand=`` of the envs.
        title: its name in docs.
        scene_xml: the template scene (MJCF) in its model folder; its template object bodies are removed.
        model_folder: returns the folder of its model files (checked when a scene is built, never at import).
        template_object_bodies: bodies of the template scene that are not the hand (removed before ours).
        joints: the hand's joints in ``qpos`` order (the observation's ``hand_qpos`` / ``hand_qvel`` blocks).
        actuators: its position actuators in ``ctrl`` order (the action's order: absolute targets in [-1, 1]).
        object_xy: the object's nominal (x, y) above the palm, world frame.
        palm_surface_z: world z of the palm's upper surface under ``object_xy`` (objects spawn above it).
        goal_marker_offset: offset of the translucent goal copy from the object's nominal position.
    """

    name: str
    title: str
    scene_xml: str
    model_folder: Callable[[], Path]
    template_object_bodies: tuple[str, ...]
    joints: tuple[str, ...]
    actuators: tuple[str, ...]
    object_xy: tuple[float, float]
    palm_surface_z: float
    goal_marker_offset: tuple[float, float, float]

    @property
    def action_dim(self) -> int:
        """Length of an action: one absolute target per actuator."""
        return len(self.actuators)

    @property
    def palm_point(self) -> tuple[float, float, float]:
        """The point of the palm's surface under the object's nominal position (world)."""
        return (self.object_xy[0], self.object_xy[1], self.palm_surface_z)


__all__ = ["HandSpec"]
