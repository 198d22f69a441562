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
        mount: ``(body, pos)``: the hand's root body is placed at ``pos`` (world) in our scene (``None``: where
            the template puts it).
        visual_class: the default class of the model's visual-only geoms; when its meshes are missing (an
            offline copy without them) those geoms are left out, said once: the physics is the same.
        optional_meshes: returns the visual mesh files the model folder lacks (empty: complete).
        rest_at_zero_action: every reset starts the hand at the zero action's pose (its actuators' range centres)
            instead of the model's ``qpos0``, so the settle holds the hand still under the object.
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
    mount: tuple[str, tuple[float, float, float]] | None = None
    visual_class: str | None = None
    optional_meshes: Callable[[], tuple[str, ...]] = tuple
    rest_at_zero_action: bool = False

    @property
    def action_dim(self) -> int:
        """Length of an action: one absolute target per actuator."""
        return len(self.actuators)

    @property
    def palm_point(self) -> tuple[float, float, float]:
        """The point of the palm's surface under the object's nominal position (world)."""
        return (self.object_xy[0], self.object_xy[1], self.palm_surface_z)


__all__ = ["HandSpec"]
