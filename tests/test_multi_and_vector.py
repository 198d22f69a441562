import copy
import functools

import gymnasium as gym
import numpy as np
import pytest

import dexbench
from dexbench import TEST_OBJECTS, TRAIN_OBJECTS, DexRotateMultiEnv, PointCloudObservation
from dexbench.vector import BatchedPointCloudObservation, assign_objects, make_sb3_vec_env, make_vec

pytestmark = pytest.mark.needs_meshes
FEW = ["cube", "mug", "dice"]


@pytest.mark.parametrize("task", list(dexbench.TASKS))
def test_multi_ids_registered(task):
    for label, split in [("Train", "train"), ("Test", "test"), ("All", "all")]:
        spec = gym.spec(dexbench.env_id(label, task))
        fixed = {"task": task, "objects": split}
        version = dexbench.TASKS[task].version
        assert spec.kwargs == {**fixed, "_registered": {"id": spec.id, **fixed, "version": version}}
        assert spec.max_episode_steps == 100


def test_round_robin_visits_every_test_object():
    env = gym.make(dexbench.env_id("Test"), collision="convex_hull", object_sampling="round_robin")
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
    assert assign_objects(["cube", dexbench.env_id("mug")], 4) == ["cube", "cube", "mug", "mug"]
    assert len(assign_objects("train")) == 85
    assert assign_objects("train", 170)[:2] == [TRAIN_OBJECTS[0]] * 2
    with pytest.raises(ValueError, match="multiple"):
        assign_objects(["cube", "mug"], 3)


@pytest.mark.parametrize("vectorization", ["sync", "async", "batched"])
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


def test_make_vec_batched_equals_sync():
    def run(vectorization):
        envs = make_vec(
            ["cube", "mug"], 2, vectorization=vectorization, seed=1, collision="convex_hull", max_episode_steps=4
        )
        out = [envs.reset(seed=1)[0]["observation"]]
        for t in range(6):
            out.append(envs.step(np.random.default_rng(t).uniform(-1, 1, (2, 20)))[0]["observation"])
        envs.close()
        return np.stack(out)

    assert run("batched").tobytes() == run("sync").tobytes()
    with pytest.raises(ValueError, match="nthread"):
        make_vec(["cube"], vectorization="sync", nthread=2)
    with pytest.raises(TypeError, match="VectorEnv"):
        make_vec(["cube"], vectorization="batched", collision="convex_hull", wrappers=[PointCloudObservation])


def test_make_vec_batched_point_cloud_wrapper():
    envs = make_vec(
        ["cube", "dice"],
        vectorization="batched",
        collision="convex_hull",
        nthread=2,
        wrappers=[functools.partial(BatchedPointCloudObservation, num_points=32)],
    )
    obs, _ = envs.reset(seed=0)
    assert obs["point_cloud"].shape == (2, 32, 6) and obs["goal_point_cloud"].dtype == np.float32
    envs.close()


def test_make_vec_with_point_cloud_wrapper():
    envs = make_vec(
        ["cube", "dice"],
        vectorization="sync",
        collision="convex_hull",
        wrappers=[functools.partial(PointCloudObservation, num_points=32)],
    )
    obs, _ = envs.reset(seed=0)
    assert obs["point_cloud"].shape == (2, 32, 6) and obs["goal_point_cloud"].dtype == np.float32
    envs.close()


@pytest.mark.parametrize("vectorization", ["dummy", "batched"])
def test_make_sb3_vec_env(vectorization):
    vec = make_sb3_vec_env(["cube", "mug"], 2, vectorization=vectorization, seed=0, collision="convex_hull")
    assert vec.num_envs == 2 and vec.get_attr("object_name") == ["cube", "mug"]
    obs = vec.reset()
    assert obs["observation"].shape == (2, 61)
    obs, rewards, dones, infos = vec.step(np.zeros((2, 20)))
    assert [i["object"] for i in infos] == ["cube", "mug"]
    vec.close()


def test_sb3_batched_matches_dummy_vec_env_across_episode_ends():
    def run(vectorization):
        vec = make_sb3_vec_env(
            ["cube", "mug"], 2, vectorization=vectorization, seed=4, collision="convex_hull", max_episode_steps=3
        )
        trace = [vec.reset()["observation"]]
        for t in range(7):
            obs, rewards, dones, infos = vec.step(np.random.default_rng(t).uniform(-1, 1, (2, 20)))
            trace += [obs["observation"], rewards.astype(np.float64), dones.astype(np.float64)]
            for info in infos:
                if "terminal_observation" in info:
                    trace.append(info["terminal_observation"]["observation"])
                    assert info["TimeLimit.truncated"] and "episode" in info and "is_success" in info
        vec.close()
        return [np.asarray(x).tobytes() for x in trace]

    assert run("batched") == run("dummy")


def test_her_round_trip_on_batched_sb3_env():
    """DDPG + HerReplayBuffer on the batched adapter: relabelled rewards come from the env's compute_reward."""
    from stable_baselines3 import DDPG, HerReplayBuffer

    vec = make_sb3_vec_env(
        ["cube", "mug"],
        2,
        vectorization="batched",
        seed=0,
        collision="convex_hull",
        reward_type="dense",
        max_episode_steps=10,
        nthread=2,
    )
    model = DDPG(
        "MultiInputPolicy",
        vec,
        replay_buffer_class=HerReplayBuffer,
        learning_starts=60,
        batch_size=32,
        policy_kwargs={"net_arch": [32, 32]},
        seed=0,
        device="cpu",
    )
    model.learn(300)
    buffer = model.replay_buffer
    assert buffer.n_envs == 2 and buffer.ep_length[: buffer.pos].max() == 10
    batch = buffer.sample(64, env=None)
    achieved, desired = batch.next_observations["achieved_goal"].numpy(), batch.observations["desired_goal"].numpy()
    reward = vec.env_method("compute_reward", achieved, desired, None, indices=[0])[0]
    single = gym.make(dexbench.env_id("cube"), collision="convex_hull", reward_type="dense").unwrapped
    assert reward.tobytes() == single.compute_reward(achieved, desired, None).tobytes()
    assert batch.rewards.numpy().ravel().tobytes() == reward.astype(np.float32).tobytes()
    assert (reward <= 0).all() and reward.min() < -0.05  # dense reward: minus the angle
    vec.close()


def test_a_cold_cache_is_prepared_when_the_env_is_made(tmp_path):
    """Making a multi-object env on a cold cache prepares its objects there, saying so with the command to run
    ahead of time; reset never builds geometry. A warm cache says nothing."""
    import os
    import subprocess
    import sys

    code = (
        "import gymnasium as gym, dexbench\n"
        "env = gym.make('DexRotate-Test-v2', collision='convex_hull')\n"
        "from dexbench_assets.cache import cached_asset\n"
        "from dexbench_assets.params import PipelineParams\n"
        "print(all(cached_asset(dexbench.get_object(n).mesh_request(), PipelineParams(collision='convex_hull'))"
        " is not None for n in dexbench.TEST_OBJECTS))\n"
    )
    env = dict(os.environ, DEXBENCH_HOME=str(tmp_path / "home"))
    cold = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, env=env, timeout=600)
    assert cold.returncode == 0, cold.stderr
    assert cold.stdout.strip().endswith("True")  # every object prepared by make, before any reset
    assert (
        "29 of 29 objects have no prepared convex_hull geometry yet; preparing them now; ahead of time, on every "
        "core: dexbench assets prepare --split test --collision convex_hull --jobs N"
    ) in cold.stderr
    warm = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, env=env, timeout=600)
    assert warm.returncode == 0 and "no prepared" not in warm.stderr
