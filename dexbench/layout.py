"""The state observation's layout: named slices of ``obs["observation"]`` (the one owner of these indices).

Use the names, never index literals::

    from dexbench.layout import OBS_LAYOUT
    quat = obs["observation"][OBS_LAYOUT.object_quat.slice]

``OBS_LAYOUT`` is a named tuple of :class:`ObsSlice` in observation order (the env concatenates the blocks
in this order; the docs table and the README are generated from it): iterate it for a table.
"""

from __future__ import annotations

from collections.abc import Iterable
from dataclasses import dataclass
from functools import cache
from typing import Any, NamedTuple

from dexbench.hands.shadow import SHADOW

#: Size of ``obs["achieved_goal"]`` and ``obs["desired_goal"]``: a unit quaternion (w, x, y, z).
GOAL_DIM = 4


@dataclass(frozen=True)
class ObsSlice:
    """One named block of the state observation.

    Attributes:
        name: identifier (``hand_qpos``, ``object_quat``, ...).
        start: first index in ``obs["observation"]``.
        stop: one past the last index.
        description: what the values are, with their frame.
        unit: unit of every element.
        labels: one label per element (joint names for the hand blocks, components otherwise).
    """

    name: str
    start: int
    stop: int
    description: str
    unit: str
    labels: tuple[str, ...]

    @property
    def slice(self) -> slice:
        """``slice(start, stop)``."""
        return slice(self.start, self.stop)

    @property
    def size(self) -> int:
        """Number of elements."""
        return self.stop - self.start


def _build(*blocks: tuple[str, str, str, tuple[str, ...]]) -> tuple[ObsSlice, ...]:
    out, start = [], 0
    for name, description, unit, labels in blocks:
        out.append(ObsSlice(name, start, start + len(labels), description, unit, labels))
        start += len(labels)
    return tuple(out)


class ObservationLayout(NamedTuple):
    """The blocks of the state observation in order (a named tuple: iterate it, or pick a block by name)."""

    hand_qpos: ObsSlice
    hand_qvel: ObsSlice
    object_pos: ObsSlice
    object_quat: ObsSlice
    object_linvel: ObsSlice
    object_angvel: ObsSlice


_XYZ = ("x", "y", "z")


def observation_layout(joints: tuple[str, ...]) -> ObservationLayout:
    """The state observation's blocks of a hand with ``joints`` (qpos order), then the object's."""
    return ObservationLayout(
        *_build(
            ("hand_qpos", "hand joint position", "rad", joints),
            ("hand_qvel", "hand joint velocity", "rad/s", joints),
            ("object_pos", "object position (centre of mass, world frame)", "m", _XYZ),
            ("object_quat", "object quaternion (`w x y z`, world frame)", "-", ("w", "x", "y", "z")),
            ("object_linvel", "object linear velocity (world frame)", "m/s", _XYZ),
            ("object_angvel", "object angular velocity (object frame)", "rad/s", _XYZ),
        )
    )


#: The 61-d state observation of the default hand (the Shadow hand), block by block, in order.
OBS_LAYOUT = observation_layout(SHADOW.joints)

#: Size of ``obs["observation"]``.
OBS_DIM: int = OBS_LAYOUT[-1].stop


@dataclass(frozen=True)
class StateColumns:
    """Where a layout's state blocks sit in ``obs["observation"]`` (the backends fill them from qpos / qvel)."""

    hand_qpos: slice
    hand_qvel: slice
    object_qpos: slice
    object_qvel: slice
    object_quat: slice
    dim: int


def state_columns(layout: ObservationLayout = OBS_LAYOUT) -> StateColumns:
    """The :class:`StateColumns` of ``layout``.

    The object's position and quaternion, and its two velocities, are adjacent blocks, filled from its free
    joint's qpos and qvel.
    """
    return StateColumns(
        layout.hand_qpos.slice,
        layout.hand_qvel.slice,
        slice(layout.object_pos.start, layout.object_quat.stop),
        slice(layout.object_linvel.start, layout.object_angvel.stop),
        layout.object_quat.slice,
        layout[-1].stop,
    )


@cache
def _columns_of(joints: tuple[str, ...]) -> StateColumns:
    return state_columns(observation_layout(joints))


def hand_columns(sims: Iterable[Any]) -> StateColumns:
    """The :class:`StateColumns` of the hand of ``sims`` (``ObjectSim`` values, all of one hand).

    Without any: the default hand's.
    """
    first = next(iter(sims), None)
    return _columns_of(first.object_model.hand.joints if first is not None else SHADOW.joints)


def obs_slice(name: str) -> slice:
    """The slice of block ``name`` (see :data:`OBS_LAYOUT`); an unknown name raises ``KeyError`` listing them."""
    if name not in ObservationLayout._fields:
        raise KeyError(f"unknown observation block {name!r}; blocks: {list(ObservationLayout._fields)}")
    return getattr(OBS_LAYOUT, name).slice
