import hashlib
import json

import pytest
from conftest import SHARED_MESHES

import dexbench
from dexbench.objects import (
    ALL_OBJECTS,
    NAME_PATTERN,
    OBJECTS,
    SPLITS,
    TEST_OBJECTS,
    TRAIN_OBJECTS,
    get_object,
    objects_of,
)
from dexbench_assets import load_manifest

# sha256 of the comma-joined names in the paper's (original code's) order.
TRAIN_SHA256 = "bcfdfe9f365807471fcec658d947e3c6218a641d2a4df70cf0b274c457c03fc1"
TEST_SHA256 = "c4394b4e3b2a6cb7de5e84b934d22f00b614e2ee13f6493bb6f164def545ca7b"


def _digest(names):
    return hashlib.sha256(",".join(names).encode()).hexdigest()


def test_split_counts_and_disjointness():
    assert len(TRAIN_OBJECTS) == 85
    assert len(TEST_OBJECTS) == 29
    assert len(set(TRAIN_OBJECTS)) == 85 and len(set(TEST_OBJECTS)) == 29
    assert not set(TRAIN_OBJECTS) & set(TEST_OBJECTS)
    assert set(TRAIN_OBJECTS) | set(TEST_OBJECTS) == set(ALL_OBJECTS) == set(OBJECTS)
    assert len(ALL_OBJECTS) == 114 and list(ALL_OBJECTS) == sorted(ALL_OBJECTS)
    assert SPLITS["train"] is TRAIN_OBJECTS and SPLITS["test"] is TEST_OBJECTS


def test_split_exact_names():
    assert _digest(TRAIN_OBJECTS) == TRAIN_SHA256
    assert _digest(TEST_OBJECTS) == TEST_SHA256
    for name in ("bleach_cleanser", "stanford_bunny", "rubiks_cube", "mustard_bottle"):
        assert get_object(name).split == "test"
    for name in ("cube", "knife", "e_toy_airplane", "banana", "headphones"):
        assert get_object(name).split == "train"


@pytest.mark.skipif(not (SHARED_MESHES.parent / "manifest.json").is_file(), reason="shared manifest absent")
def test_split_matches_shared_manifest():
    shared = json.loads((SHARED_MESHES.parent / "manifest.json").read_text())
    assert list(TRAIN_OBJECTS) == shared["train_order"]
    assert list(TEST_OBJECTS) == shared["test_order"]
    ours = {o["name"]: o for o in load_manifest()["objects"]}
    for entry in shared["objects"]:
        spec = get_object(entry["name"])
        assert spec.split == entry["split"]
        assert spec.dataset == entry["dataset"] and spec.mesh == entry["mesh"]
        assert list(spec.mesh_scale) == entry["mesh_scale"] and list(spec.geom_euler) == entry["geom_euler"]
        assert spec.git_sha1 == entry["upstream_git_blob_sha1"] == ours[entry["name"]]["upstream_git_blob_sha1"]
        assert spec.density == 567.0


def test_object_facts():
    assert get_object("flute").mesh_scale == (1.0, 1.0, 3.5)
    assert get_object("bleach_cleanser").geom_euler == (0.0, -1.57, 0.0)
    assert sum(1 for o in OBJECTS.values() if o.mesh_scale != (1.0, 1.0, 1.0)) == 6
    assert sum(1 for o in OBJECTS.values() if o.geom_euler != (0.0, 0.0, 0.0)) == 12
    assert {o.dataset for o in OBJECTS.values()} == {"ycb", "contactdb"}
    req = get_object("cube").mesh_request()
    assert req.relpath == "contactdb_objects/cube.stl" and not req.apply_fit_rule


def test_unknown_object_lists_close_names():
    with pytest.raises(dexbench.UnknownObjectError, match="bleach_cleanser"):
        get_object("bleach_cleaner")
    with pytest.raises(KeyError, match="did you mean"):
        objects_of(["cube", "mugg"])
    assert objects_of("train") == TRAIN_OBJECTS
    assert objects_of(["cube"]) == ("cube",)


@pytest.mark.parametrize("task", list(dexbench.TASKS))
def test_every_id_registered(task):
    import gymnasium as gym

    from dexbench.registration import MULTI_ENVS, VECTOR_ENTRY_POINT

    spec_of_task = dexbench.get_task(task)
    for name in ALL_OBJECTS:
        spec = gym.spec(dexbench.env_id(name, task))
        assert spec.id == f"{spec_of_task.id_prefix}-{name}-v{spec_of_task.version}"
        assert spec.max_episode_steps == 100
        fixed = {"task": task, "object_name": name}
        assert spec.kwargs == {**fixed, "_registered": {"id": spec.id, **fixed, "version": spec_of_task.version}}
        assert spec.vector_entry_point == VECTOR_ENTRY_POINT == "dexbench.vector.env:DexHandVectorEnv"
        json.dumps(spec.kwargs)
    for label, split in MULTI_ENVS.items():
        spec = gym.spec(dexbench.env_id(label, task))
        fixed = {"task": task, "objects": split}
        assert spec.kwargs == {**fixed, "_registered": {"id": spec.id, **fixed, "version": spec_of_task.version}}
        assert spec.vector_entry_point == VECTOR_ENTRY_POINT
    prefix = spec_of_task.id_prefix + "-"
    assert sum(1 for i in gym.registry if i.startswith(prefix)) >= len(ALL_OBJECTS) + len(MULTI_ENVS)
    assert dexbench.ENV_VERSION == 2 == dexbench.get_task("rotate").version
    assert not [i for i in gym.registry if i.startswith("DexRotateEasy")]  # a config preset now, not ids


def test_task_families_and_ids():
    from dexbench.tasks import parse_env_id

    assert list(dexbench.TASKS) == ["rotate", "reorient"]
    assert dexbench.env_id("cube", "reorient") == "DexReorient-cube-v2" == dexbench.env_id("cube", "reorient", 2)
    task, label, version = parse_env_id("DexReorient-Train-v2")
    assert (task.name, label, version) == ("reorient", "Train", 2)
    for bad in ("DexFly-cube-v2", "cube", "DexRotate-cube", 7):
        with pytest.raises(ValueError, match="not a dexbench env id"):
            parse_env_id(bad)
    with pytest.raises(ValueError, match="valid tasks: \\['rotate', 'reorient'\\]"):
        dexbench.get_task("spin")


def test_objects_mapping_is_read_only_and_complete():
    assert len(OBJECTS) == 114 and sorted(OBJECTS) == list(ALL_OBJECTS)
    assert "cube" in OBJECTS and "not_an_object" not in OBJECTS
    with pytest.raises(TypeError):
        OBJECTS["cube"] = get_object("mug")  # type: ignore[index]


@pytest.mark.parametrize("name", ["cube\n", "Cube", "_cube", "cube-1", "", "cu be", "a" * 65])
def test_name_pattern_rejects_bad_names(name):
    from dexbench_assets import InvalidNameError, check_name

    assert NAME_PATTERN.fullmatch(name) is None
    with pytest.raises(InvalidNameError):
        check_name(name)


@pytest.mark.parametrize("name", ["cube", "x_1", "9lives", "a" * 64])
def test_one_name_rule_for_objects_assets_and_cards(name):
    from dexbench_assets import check_name

    assert NAME_PATTERN.fullmatch(name)
    check_name(name)


def test_gymnasium_conventions():
    """``gymnasium.register_envs(dexbench)`` is accepted; the ids have no namespace."""
    import gymnasium as gym

    gym.register_envs(dexbench)
    assert not [i for i in gym.registry if i.startswith("dexbench/")]  # no namespace: one id per env


def test_help_starts_with_an_example():
    assert dexbench.__doc__.split("\n\n")[1].strip() == "Example::"
    assert "gym.register_envs(dexbench)" in dexbench.__doc__ and 'gym.make("DexRotate-mug-v2")' in dexbench.__doc__


@pytest.mark.needs_meshes
def test_sb3_check_env_on_unwrapped():
    """SB3's checker passes on ``gymnasium.make(id).unwrapped`` (the documented form: its GoalEnv check calls
    ``compute_reward`` on the outer ``TimeLimit``, which gymnasium 1.x wrappers do not forward)."""
    import gymnasium as gym

    env_checker = pytest.importorskip("stable_baselines3.common.env_checker")
    env = gym.make("dexbench:DexRotate-cube-v2", collision="convex_hull")  # gymnasium's module:id form
    assert env.spec.id == "DexRotate-cube-v2"
    env_checker.check_env(env.unwrapped, warn=False)
    env.close()
