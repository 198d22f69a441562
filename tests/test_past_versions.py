"""Every released id keeps working: past versions make and step with their own dynamics, pinned by numbers.

The pins were measured with the code of each version's release (the same object, seed and actions gave the same
mass and the same 10-step trajectory bit for bit on mujoco 4.1.0): a later change cannot alter an old version
silently.
"""

from __future__ import annotations

import hashlib
import warnings

import gymnasium as gym
import numpy as np
import pytest

import dexbench
from dexbench import ALL_OBJECTS, TASKS
from dexbench.dynamics import V0, V1, V2, Dynamics
from dexbench.registration import MULTI_ENVS

pytestmark = pytest.mark.needs_meshes

#: (version, mass of the mug's body in kg, sha256 prefix of its 10-step observations), convex_hull collision.
MUG_PINS = [
    (0, 0.17437543550647527, "211de46568d97d52"),
    (1, 0.23192031978362862, "d092b27d225fc6a5"),
    (2, 0.137485632805953, "829af56dc91a1cc4"),
]


def _trajectory_digest(env: gym.Env) -> str:
    env.reset(seed=0)
    digest = hashlib.sha256()
    for t in range(10):
        obs, *_ = env.step(np.sin(np.arange(20) * 0.7 + t * 0.3) * 0.8)
        digest.update(obs["observation"].astype(np.float64).tobytes())
    return digest.hexdigest()[:16]


def _make(env_id: str, **kwargs) -> gym.Env:
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", DeprecationWarning)  # gymnasium's out-of-date warning (checked below)
        return gym.make(env_id, **kwargs)


@pytest.mark.parametrize(("version", "mass", "digest"), MUG_PINS, ids=[f"v{v}" for v, _, _ in MUG_PINS])
def test_each_version_keeps_its_mass_and_trajectory(version, mass, digest):
    env = _make(f"DexRotate-mug-v{version}", collision="convex_hull")
    u = env.unwrapped
    assert u.version == version and u.dynamics == TASKS["rotate"].dynamics[version]
    assert float(u.model.body_mass[u.model.body("object").id]) == mass
    assert _trajectory_digest(env) == digest


def test_every_version_of_every_id_is_registered():
    for spec in TASKS.values():
        for version in spec.dynamics:
            labels = [*ALL_OBJECTS, *MULTI_ENVS]
            assert all(spec.env_id(label, version) in gym.registry for label in labels), (spec.name, version)
    assert list(TASKS["rotate"].dynamics) == [0, 1, 2] and list(TASKS["reorient"].dynamics) == [1, 2]
    assert TASKS["rotate"].dynamics == {0: V0, 1: V1, 2: V2}


def test_a_past_version_warns_and_a_bare_id_gives_the_newest():
    with pytest.warns(DeprecationWarning, match="DexRotate-cube-v0 is out of date"):
        gym.make("DexRotate-cube-v0", collision="convex_hull")
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        env = gym.make("DexRotate-cube", collision="convex_hull")
    assert env.spec.id == "DexRotate-cube-v2" and env.unwrapped.version == 2


def test_past_multi_object_ids_make_and_step():
    for env_id in ("DexRotate-Test-v0", "DexRotate-Train-v1", "DexReorient-Test-v1"):
        env = _make(env_id, collision="convex_hull")
        _, info = env.reset(seed=3)
        obs, *_ = env.step(np.zeros(20))
        assert np.isfinite(obs["observation"]).all() and env.unwrapped.version == int(env_id[-1])
        assert info["object"] in env.unwrapped.objects


def test_make_vec_of_a_past_version_steps_its_single_envs():
    vec = _make_vec("DexRotate-mug-v0")
    assert isinstance(vec, gym.vector.SyncVectorEnv)
    obs, _ = vec.reset(seed=[0, 1])
    single = _make("DexRotate-mug-v0", collision="convex_hull")
    expected, _ = single.reset(seed=1)
    np.testing.assert_array_equal(obs["observation"][1], expected["observation"])


def _make_vec(env_id: str) -> gym.vector.VectorEnv:
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", DeprecationWarning)
        return gym.make_vec(env_id, num_envs=2, collision="convex_hull")


@pytest.mark.parametrize(
    ("env_id", "kwargs", "needle"),
    [
        ("DexRotate-cube-v2", {"object_name": "mug"}, "make 'DexRotate-mug-v2' instead"),
        ("DexRotate-cube-v0", {"version": 2}, "DexRotate-cube-v0 is the env of version=0, not version=2"),
        ("DexRotate-Train-v2", {"objects": "test"}, "DexRotate-Train-v2 is the env of objects='train'"),
        ("DexRotate-cube-v2", {"task": "reorient"}, "is the env of task='rotate'"),
    ],
)
def test_kwargs_that_contradict_the_id_are_refused(env_id, kwargs, needle):
    with pytest.raises(ValueError, match=needle):
        _make(env_id, collision="convex_hull", **kwargs)


def test_an_unknown_version_names_the_known_ones():
    with pytest.raises(ValueError, match="task 'rotate' has no version 7; its versions are v0, v1, v2"):
        dexbench.DexRotateEnv("cube", collision="convex_hull", version=7)
    with pytest.raises(ValueError, match="mass_rule must be one of"):
        Dynamics(mass_rule="volume")  # type: ignore[arg-type]


def test_past_versions_pickle_with_their_version():
    import pickle

    env = _make("DexRotate-mug-v1", collision="convex_hull").unwrapped
    env.reset(seed=0)
    copy = pickle.loads(pickle.dumps(env))
    assert (
        copy.version == 1
        and copy.model.body_mass[copy.model.body("object").id] == env.model.body_mass[env.model.body("object").id]
    )


@pytest.mark.coacd
def test_v0_on_coacd_keeps_its_mass_and_trajectory():
    """v0's CoACD pieces capped at 64 vertices, its mass summed over them: the numbers of v0's release."""
    env = _make("DexRotate-mug-v0")
    assert float(env.unwrapped.model.body_mass[env.unwrapped.model.body("object").id]) == 0.06472706778066038
    assert _trajectory_digest(env) == "2544c62fae72785e"


@pytest.mark.coacd
def test_the_design_cards_id_makes_and_steps():
    """``gymnasium.make("DexRotate-bleach_cleanser-v0")``, default collision (CoACD, v0's 64-vertex pieces)."""
    env = _make("DexRotate-bleach_cleanser-v0")
    geometry = env.unwrapped.object_model.geometry
    assert geometry.mass_rule == "collision-pieces" and geometry.collision == "coacd"
    assert all(len(np.unique(_stl_vertices(p), axis=0)) <= 64 for p in geometry.collision_meshes)
    env.reset(seed=0)
    obs, *_ = env.step(np.zeros(20))
    assert np.isfinite(obs["observation"]).all()


def _stl_vertices(path) -> np.ndarray:
    import trimesh

    return np.asarray(trimesh.load(str(path), file_type="stl", force="mesh").vertices)
