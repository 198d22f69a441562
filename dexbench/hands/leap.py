"""The LEAP hand (right), MuJoCo Menagerie's model, as a :class:`~dexbench.hands.spec.HandSpec`.

Source: ``leap_hand/`` of ``google-deepmind/mujoco_menagerie`` (MIT, Copyright 2023 Ananye Agarwal; cite Shaw,
Agarwal, Pathak, "LEAP Hand", RSS 2023), each file at a pinned commit and verified by its git blob SHA-1
(:mod:`dexbench_assets.hand_source`; ``DEXBENCH_HAND_SOURCE`` names a local copy). Its 8 visual meshes have no
pinned checksum and are never fetched: without them the hand builds with its collision geometry only (every
visual geom is ``contype=0 conaffinity=0 density=0``, every body sets its own inertia), so the physics and the
results are the same either way.

The model's own options are kept: ``implicitfast``, elliptic cones, ``impratio`` 100, timestep 0.002 s; with the
task's 20 substeps, control runs at 25 Hz as on the Shadow hand. The palm faces up as the model mounts it; it is
raised so its upper surface is at the Shadow hand's height (z 0.15), so ``drop_height`` means the same on both.
"""

from __future__ import annotations

from functools import cache
from pathlib import Path

from dexbench.hands.spec import HandSpec
from dexbench_assets.hand_source import HandFile, HandSource, hand_folder, missing_optional

_MODEL, _MESHES, _OLDER = (
    "4035abd3637b5a3cdf038bc1b128852d96a1d19f",
    "286cfe3563c963084df8dea781f39735d59c532e",
    "e6b97ca994f67583145d3b2124d76296f70c624b",
)
#: The model's files in Menagerie, each at its pinned commit (visual meshes: optional, no pinned checksum).
SOURCE = HandSource(
    repo="google-deepmind/mujoco_menagerie",
    folder="leap_hand",
    licence="MIT (Copyright 2023 Ananye Agarwal)",
    files=(
        HandFile("right_hand.xml", _MODEL, "e848e01f44a5f5cac6cbb728ec7874e5d0c13e01"),
        HandFile(
            "scene_right.xml", "55017c5f04dbfbf187124b92a05d41a984b83618", "e0f75c11754725d910da9b4e0d3d67f21b78496c"
        ),
        HandFile("assets/tip.obj", _MESHES, "7765ae2547cc7f64eb366c24abe9c7b600e78d88"),
        HandFile("assets/thumb_tip.obj", _MESHES, "671bc91b52d04c722baed82d66ad3847d49848e4"),
        HandFile("LICENSE", "f59b989dea80a523b0e0b0fbe550c664939c6376", "8017908f3c54f4560cf5ce9995d2ccc27bebfa7b"),
        *(HandFile(f"assets/{n}.obj", _MESHES, None) for n in ("palm_right", "base", "thumb_distal")),
        *(HandFile(f"assets/{n}.obj", _OLDER, None) for n in ("proximal", "medial", "distal", "thumb_base")),
        HandFile("assets/thumb_proximal.obj", _OLDER, None),
    ),
)

#: The 16 joints in qpos order: index, middle, ring (mcp, rot, pip, dip), thumb (cmc, axl, mcp, ipl).
JOINTS = tuple(f"{finger}_{joint}" for finger in ("if", "mf", "rf") for joint in ("mcp", "rot", "pip", "dip")) + (
    "th_cmc",
    "th_axl",
    "th_mcp",
    "th_ipl",
)
#: The 16 position actuators, in ctrl order (the action's order).
ACTUATORS = tuple(f"{joint}_act" for joint in JOINTS)
#: World z of the palm's upper surface: the Shadow hand's, with the palm body raised to it.
PALM_SURFACE_Z = 0.15
#: Height of the palm's upper surface above the palm body's origin (the model: body at z 0.1, surface 0.1346).
_PALM_TOP = 0.0346


@cache
def model_folder() -> Path:
    """The verified local folder of the model (:func:`dexbench_assets.hand_source.hand_folder`)."""
    return hand_folder(SOURCE)


def missing_visuals() -> tuple[str, ...]:
    """The visual meshes the model folder lacks."""
    return missing_optional(SOURCE, model_folder())


LEAP = HandSpec(
    name="leap",
    title="LEAP hand, right (MuJoCo Menagerie's model)",
    scene_xml="scene_right.xml",
    model_folder=model_folder,
    template_object_bodies=(),
    joints=JOINTS,
    actuators=ACTUATORS,
    object_xy=(-0.035, 0.03),  # over the palm, where the three fingers and the thumb curl
    palm_surface_z=PALM_SURFACE_Z,
    goal_marker_offset=(-0.17, 0.0, 0.0),  # behind the palm, away from the fingers
    mount=("palm", (0.0, 0.0, PALM_SURFACE_Z - _PALM_TOP)),
    visual_class="visual",
    optional_meshes=missing_visuals,
    rest_at_zero_action=True,  # its range centres curl the fingers: start there, not straight
)

__all__ = ["ACTUATORS", "JOINTS", "LEAP", "SOURCE", "model_folder"]
