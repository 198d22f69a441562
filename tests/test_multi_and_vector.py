import copy
import functools

import gymnasium as gym
import numpy as np
import pytest

from dexbench import TEST_OBJECTS, TRAIN_OBJECTS, DexRotateMultiEnv, PointCloudObservation
from dexbench.vector import assign_objects, make_sb3_vec_env, make_vec

pytestmark = pytest.mark.needs_meshes
FEW = ["cube", "mug", "dice"]


def test_multi_ids_registered():
    for env_id, split in [("DexRotate-Train-v0", "train"), ("DexRotate-Test-v0", "test"), ("DexRotate-All-v0", "all")]:
        spec = gym.spec(env_id)
        assert spec.kwargs == {"objects": split} and spec.max_episode_steps == 100


def test_round_robin_visits_every_test_object():
    env = gym.make("DexRotate-Test-v0", collision="convex_hull", object_sampling="round_robin")
    seen = []
    for i in range(len(TEST_OBJECTS)):
        obs, info = env.reset(seed=0 if i == 0 else None)
        assert info["object"] == env.unwrapped.object_name
        assert env.observation_space.contains(obs)
        seen.append(info["object"])
    assert seen == list(TEST_OBJECTS)
    assert env.unwrapped.objects == TEST_OBJECTS


def test_uniform_sampling_is_seeded_and_covers_objects():
    def draws(seed):
        env = DexRotateMultiEnv(FEW, collision="convex_hull")
        out = [env.reset(seed=seed)[1]["object"]]
        out += [env.reset()[1]["object"] for _ in range(11)]
        return out

    assert draws(3) == draws(3)
    assert set(draws(3)) == set(FEW)
    env = DexRotateMultiEnv("train", collision="convex_hull")
    assert env.objects == TRAIN_OBJECTS


def test_option_picks_object_and_errors():
    env = DexRotateMultiEnv(FEW, collision="convex_hull")
    _, info = env.reset(seed=0, options={"object": "mug"})
    assert info["object"] == "mug" == env.object_name
    with pytest.raises(ValueError, match="not one of"):
        env.reset(options={"object": "knife"})
    with pytest.raises(KeyError, match="did you mean"):
        env.reset(options={"object": "mugg"})
    with pytest.raises(ValueError, match="object_sampling"):
        DexRotateMultiEnv(FEW, object_sampling="random")


def test_switching_reuses_compiled_models():
    env = DexRotateMultiEnv(FEW, collision="convex_hull", object_sampling="round_robin")
    models = {}
    for i in range(6):
        _, info = env.reset(seed=0 if i == 0 else None)
        models.setdefault(info["object"], set()).add(id(env.model))
    assert all(len(ids) == 1 for ids in models.values()) and len(models) == 3


def test_multi_env_deepcopy_continues_identically():
    env = DexRotateMultiEnv(FEW, collision="convex_hull", object_sampling="round_robin")
    env.reset(seed=1)
    env.reset()
    twin = copy.deepcopy(env)
    assert twin.object_name == env.object_name
    a = np.full(20, 0.3)
    assert env.step(a)[0]["observation"].tobytes() == twin.step(a)[0]["observation"].tobytes()
    assert env.reset()[1]["object"] == twin.reset()[1]["object"]


def test_assign_objects():
    assert assign_objects(["cube", "mug"]) == ["cube", "mug"]
    assert assign_objects(["cube", "DexRotate-mug-v0"], 4) == ["cube", "cube", "mug", "mug"]
    assert len(assign_objects("train")) == 85
    assert assign_objects("train", 170)[:2] == [TRAIN_OBJECTS[0]] * 2
    with pytest.raises(ValueError, match="multiple"):
        assign_objects(["cube", "mug"], 3)


@pytest.mark.parametrize("vectorization", ["sync", "async"])
def test_make_vec_assignment_and_determinism(vectorization):
    def run():
        envs = make_vec(["cube", "mug"], 4, vectorization=vectorization, seed=5, collision="convex_hull")
        assert envs.dexbench_objects == ("cube", "cube", "mug", "mug")
        obs, infos = envs.reset(seed=5)
        assert list(infos["object"]) == ["cube", "cube", "mug", "mug"]
        for _ in range(3):
            obs, *_ = envs.step(envs.action_space.sample())
        envs.close()
        return obs["observation"]

    first, second = run(), run()
    assert first.tobytes() == second.tobytes()
    assert not np.array_equal(first[0], first[1])  # sub-envs get different seeds


def test_make_vec_with_point_cloud_wrapper():
    envs = make_vec(["cube", "dice"], vectorization="sync", collision="convex_hull",
                    wrappers=[functools.partial(PointCloudObservation, num_points=32)])  # fmt: skip
    obs, _ = envs.reset(seed=0)
    assert obs["point_cloud"].shape == (2, 32, 6) and obs["goal_point_cloud"].dtype == np.float32
    envs.close()


def test_make_sb3_vec_env():
    vec = make_sb3_vec_env(["cube", "mug"], 2, vectorization="dummy", seed=0, collision="convex_hull")
    assert vec.num_envs == 2 and vec.get_attr("object_name") == ["cube", "mug"]
    obs = vec.reset()
    assert obs["observation"].shape == (2, 61)
    obs, rewards, dones, infos = vec.step(np.zeros((2, 20)))
    assert [i["object"] for i in infos] == ["cube", "mug"]
    vec.close()
