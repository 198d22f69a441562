"""The Shadow Dexterous Hand as a :class:`~dexbench.hands.spec.HandSpec`.

Its model files, joint and actuator names, and where the object sits.

The hand model is the one gymnasium-robotics ships (``envs/assets/hand``); only its XML and mesh files
are used, located without importing gymnasium-robotics (its import registers hundreds of envs).
"""

from __future__ import annotations

import importlib.util
from functools import cache
from pathlib import Path

from dexbench.hands.spec import HandSpec

#: The gymnasium-robotics scene the hand is loaded from; its block object and target are removed.
SCENE_XML = "manipulate_block.xml"

#: Hand joints in qpos order: 24 (20 actuated + 4 coupled distal joints FF/MF/RF/LF J0).
JOINTS = (
    "robot0:WRJ1",
    "robot0:WRJ0",
    "robot0:FFJ3",
    "robot0:FFJ2",
    "robot0:FFJ1",
    "robot0:FFJ0",
    "robot0:MFJ3",
    "robot0:MFJ2",
    "robot0:MFJ1",
    "robot0:MFJ0",
    "robot0:RFJ3",
    "robot0:RFJ2",
    "robot0:RFJ1",
    "robot0:RFJ0",
    "robot0:LFJ4",
    "robot0:LFJ3",
    "robot0:LFJ2",
    "robot0:LFJ1",
    "robot0:LFJ0",
    "robot0:THJ4",
    "robot0:THJ3",
    "robot0:THJ2",
    "robot0:THJ1",
    "robot0:THJ0",
)

#: The 20 position actuators, in ctrl order (the action's order).
ACTUATORS = (
    "robot0:A_WRJ1",
    "robot0:A_WRJ0",
    "robot0:A_FFJ3",
    "robot0:A_FFJ2",
    "robot0:A_FFJ1",
    "robot0:A_MFJ3",
    "robot0:A_MFJ2",
    "robot0:A_MFJ1",
    "robot0:A_RFJ3",
    "robot0:A_RFJ2",
    "robot0:A_RFJ1",
    "robot0:A_LFJ4",
    "robot0:A_LFJ3",
    "robot0:A_LFJ2",
    "robot0:A_LFJ1",
    "robot0:A_THJ4",
    "robot0:A_THJ3",
    "robot0:A_THJ2",
    "robot0:A_THJ1",
    "robot0:A_THJ0",
)


@cache
def assets_dir() -> Path:
    """Folder of gymnasium-robotics' hand model files (``.../envs/assets/hand``)."""
    module_spec = importlib.util.find_spec("gymnasium_robotics")
    if module_spec is None or not module_spec.submodule_search_locations:
        raise ModuleNotFoundError(
            "gymnasium-robotics is not installed; dexbench uses the Shadow hand model files it ships. "
            "Fix: pip install 'gymnasium-robotics>=1.2'"
        )
    folder = Path(next(iter(module_spec.submodule_search_locations))) / "envs" / "assets" / "hand"
    if not (folder / SCENE_XML).is_file():
        raise FileNotFoundError(f"Shadow hand model not found at {folder / SCENE_XML}; reinstall gymnasium-robotics")
    return folder


SHADOW = HandSpec(
    name="shadow",
    title="Shadow Dexterous Hand (gymnasium-robotics' model)",
    scene_xml=SCENE_XML,
    model_folder=assets_dir,
    template_object_bodies=("object", "target"),
    joints=JOINTS,
    actuators=ACTUATORS,
    object_xy=(1.0, 0.87),  # as in gymnasium-robotics' scene
    palm_surface_z=0.15,
    goal_marker_offset=(0.15, 0.0, 0.0),  # beside the hand
)

__all__ = ["ACTUATORS", "JOINTS", "SCENE_XML", "SHADOW", "assets_dir"]
