"""Hands as values: each hand is one HandSpec, passed to the scene, the spaces, the spawn frame and the layout."""

from __future__ import annotations

import ast
from pathlib import Path

import gymnasium as gym
import numpy as np
import pytest

from dexbench.hands import DEFAULT_HAND, HANDS, HandSpec, get_hand
from dexbench.hands.shadow import SHADOW
from dexbench.layout import OBS_LAYOUT, observation_layout

REPO = Path(__file__).resolve().parents[1]


def test_the_hands_are_listed_and_frozen():
    assert list(HANDS) == ["shadow", "leap"] and DEFAULT_HAND == "shadow" and get_hand("shadow") is SHADOW
    assert get_hand(SHADOW) is SHADOW and isinstance(SHADOW, HandSpec)
    with pytest.raises(ValueError, match=r"hand must be one of \['shadow', 'leap'\], got 'allegro'"):
        get_hand("allegro")
    with pytest.raises(AttributeError):
        SHADOW.palm_surface_z = 0.2  # type: ignore[misc]
    assert SHADOW.action_dim == 20 and len(SHADOW.joints) == 24 and OBS_LAYOUT == observation_layout(SHADOW.joints)


@pytest.mark.needs_meshes
def test_the_env_takes_its_hand_from_the_spec():
    env = gym.make("DexRotate-mug-v2", collision="convex_hull", hand="shadow")
    u = env.unwrapped
    assert u.hand is SHADOW and u.object_model.hand is SHADOW
    assert env.action_space.shape == (SHADOW.action_dim,) and env.observation_space["observation"].shape == (61,)
    m = u.model
    assert [m.joint(j).qposadr[0] for j in SHADOW.joints] == list(range(u.object_sim.slices.hand_qpos.start, 24))
    assert [m.actuator(a).id for a in SHADOW.actuators] == list(range(SHADOW.action_dim))
    assert u.object_sim.spawn.palm_z == SHADOW.palm_surface_z
    np.testing.assert_allclose(u.spawn_pos[:2], SHADOW.object_xy)
    with pytest.raises(ValueError, match="hand must be one of"):
        gym.make("DexRotate-mug-v2", collision="convex_hull", hand="allegro")


def test_geometry_does_not_import_the_hand():
    tree = ast.parse((REPO / "dexbench" / "geometry.py").read_text())
    imported = {a.name for n in ast.walk(tree) if isinstance(n, ast.Import) for a in n.names}
    imported |= {n.module or "" for n in ast.walk(tree) if isinstance(n, ast.ImportFrom)}
    assert not [m for m in imported if m.startswith("dexbench.hand")]


def test_an_evaluation_may_name_its_hand():
    from dexbench.env_settings import EnvSettings

    assert EnvSettings.from_kwargs({"collision": "coacd", "hand": "shadow"}) == EnvSettings()
    assert EnvSettings(hand="leap").to_json() == {"collision": "coacd", "hand": "leap"}
    with pytest.raises(ValueError, match="hand must be one of"):
        EnvSettings(hand="allegro")
