"""``DexReorient``: goal sampling, initial pose and success checked against gym 0.17.3's ``ManipulateEnv``
(``target_rotation="xyz"``), written out below from its source, plus the family's env, vector env and clouds."""

from __future__ import annotations

import gymnasium as gym
import numpy as np
import pytest
from gymnasium.utils import seeding

import dexbench
from dexbench.tasks import reorient
from dexbench.tasks.base import SpawnFrame
from dexbench.vector.checker import check_vector_env

FEW = ["cube", "mug", "flute"]


# -------------------------------------------------- gym 0.17.3 gym/envs/robotics/hand/manipulate.py, verbatim logic
def _gym_quat_from_angle_and_axis(angle, axis):
    axis = axis / np.linalg.norm(axis)
    quat = np.concatenate([[np.cos(angle / 2.0)], np.sin(angle / 2.0) * axis])
    return quat / np.linalg.norm(quat)


def _gym_sample_goal_rotation(np_random):
    """``_sample_goal``, ``target_rotation == 'xyz'`` branch, then ``target_quat /= norm``."""
    angle = np_random.uniform(-np.pi, np.pi)
    axis = np_random.uniform(-1.0, 1.0, size=3)
    target_quat = _gym_quat_from_angle_and_axis(angle, axis)
    return target_quat / np.linalg.norm(target_quat)


def _gym_quat_mul(q0, q1):
    w0, x0, y0, z0 = q0
    w1, x1, y1, z1 = q1
    return np.array(
        [
            w0 * w1 - x0 * x1 - y0 * y1 - z0 * z1,
            w0 * x1 + x0 * w1 + y0 * z1 - z0 * y1,
            w0 * y1 + y0 * w1 + z0 * x1 - x0 * z1,
            w0 * z1 + z0 * w1 + x0 * y1 - y0 * x1,
        ]
    )


IDENTITY = np.array([1.0, 0.0, 0.0, 0.0])


def _gym_reset_rotation_and_noise(np_random, initial_quat=IDENTITY):
    """``_reset_sim``: the ``'xyz'`` initial rotation, then ``initial_pos += normal(size=3, scale=0.005)``."""
    angle = np_random.uniform(-np.pi, np.pi)
    axis = np_random.uniform(-1.0, 1.0, size=3)
    quat = _gym_quat_mul(initial_quat, _gym_quat_from_angle_and_axis(angle, axis))
    noise = np_random.normal(size=3, scale=0.005)
    return quat / np.linalg.norm(quat), noise


def _gym_rotation_success(quat_a, quat_b, rotation_threshold=0.1):
    """``_goal_distance`` (rotation part, conjugate difference) and ``_is_success``."""
    conj_b = quat_b * np.array([1.0, -1.0, -1.0, -1.0])
    angle = 2 * np.arccos(np.clip(_gym_quat_mul(quat_a, conj_b)[0], -1.0, 1.0))
    return angle, angle < rotation_threshold


# --------------------------------------------------------------------------------------------------- tests
@pytest.mark.parametrize("seed", range(20))
def test_samplers_draw_as_the_reference(seed):
    ours, ref = seeding.np_random(seed)[0], seeding.np_random(seed)[0]
    cfg = reorient.ReorientConfig()
    frame = SpawnFrame((1.0, 0.87, 0.2), np.zeros((8, 3)))
    sample = reorient.sample_pose(ours, cfg, frame)
    quat, noise = _gym_reset_rotation_and_noise(ref)
    np.testing.assert_allclose(sample.quat, quat, rtol=0, atol=1e-15)
    lifted = frame.lifted_for(sample.quat, cfg.spawn_clearance)
    np.testing.assert_allclose(sample.position - lifted, noise, rtol=0, atol=1e-15)
    goal = reorient.sample_goal(ours, cfg, np.array([1.0, 0.0, 0.0, 0.0]))  # the start is not used
    np.testing.assert_allclose(goal, _gym_sample_goal_rotation(ref), rtol=0, atol=1e-15)
    assert ours.random() == ref.random()  # the same number of draws, in the same order


def test_success_matches_reference_on_one_hemisphere():
    rng = np.random.default_rng(0)
    goals = np.array([_gym_sample_goal_rotation(rng) for _ in range(400)])
    # achieved orientations near and far from each goal, on the goal's hemisphere (where the reference's angle
    # has no sign flaw: q and -q are one orientation, which dexbench treats as such)
    offsets = np.array([_gym_quat_from_angle_and_axis(a, rng.uniform(-1, 1, 3)) for a in rng.uniform(0, 0.2, 400)])
    achieved = np.array([_gym_quat_mul(o, g) for o, g in zip(offsets, goals, strict=True)])
    achieved *= np.sign((achieved * goals).sum(axis=1, keepdims=True))
    env = gym.make(dexbench.env_id("cube", "reorient"), collision="convex_hull").unwrapped
    ours = env.compute_reward(achieved, goals)
    ref = np.array([_gym_rotation_success(a, g)[1] for a, g in zip(achieved, goals, strict=True)])
    ref_angle = np.array([_gym_rotation_success(a, g)[0] for a, g in zip(achieved, goals, strict=True)])
    close = np.abs(ref_angle - env.config.success_threshold) < 1e-9
    assert 50 < ref.sum() < 350
    np.testing.assert_array_equal(ours[~close], ref[~close].astype(float))
    assert env.config.success_threshold == 0.1  # rotation_threshold of the reference


def test_env_reset_draws_in_the_documented_order():
    env = gym.make(dexbench.env_id("cube", "reorient"), collision="convex_hull").unwrapped
    for seed in range(5):
        env.reset(seed=seed)
        matches = []
        for attempts in range(1, 6):
            ref = seeding.np_random(seed)[0]
            for _ in range(attempts):
                _gym_reset_rotation_and_noise(ref)
            goal = _gym_sample_goal_rotation(ref)
            if np.allclose(goal, env.goal, rtol=0, atol=1e-15):
                matches.append(attempts)
                assert ref.random() == env.np_random.random()
        assert matches, f"seed {seed}: the goal is not the reference's draw after 1-5 attempts"


def test_goals_cover_so3_and_objects_start_turned():
    env = gym.make(dexbench.env_id("cube", "reorient"), collision="convex_hull")
    goals, starts = [], []
    for seed in range(12):
        obs, info = env.reset(seed=seed)
        goals.append(obs["desired_goal"])
        starts.append(obs["achieved_goal"])
        assert np.isclose(np.linalg.norm(obs["desired_goal"]), 1.0) and not info["dropped"]
    goals = np.array(goals)
    # a yaw-only goal has x = y = 0; these tilt
    assert (np.abs(goals[:, 1:3]).max(axis=1) > 0.05).mean() > 0.8
    assert len({tuple(np.round(s, 6)) for s in starts}) == 12


def test_spawn_clears_the_palm_for_any_orientation():
    env = gym.make(dexbench.env_id("flute", "reorient"), collision="convex_hull").unwrapped
    frame = env.object_sim.spawn
    rng = np.random.default_rng(3)
    for _ in range(50):
        quat = reorient.quat_from_angle_and_axis(rng.uniform(-np.pi, np.pi), rng.uniform(-1, 1, 3))
        pos = frame.lifted_for(quat, 0.005)
        lowest = (frame.corners @ dexbench.rotations.quats_to_mats(quat).T)[:, 2].min() + pos[2]
        assert lowest == pytest.approx(dexbench.hands.shadow.SHADOW.palm_surface_z + 0.005, abs=1e-12)


def test_every_reorient_id_makes_with_the_reorient_config():
    for label in ("cube", "Test"):
        env = gym.make(dexbench.env_id(label, "reorient"), collision="convex_hull")
        assert env.unwrapped.task.name == "reorient"
        assert isinstance(env.unwrapped.config, dexbench.ReorientConfig)
    with pytest.raises(TypeError, match="unknown ReorientConfig field"):
        gym.make(dexbench.env_id("cube", "reorient"), config={"goal_yaw_range": [0, 1]})
    with pytest.raises(TypeError, match="takes a ReorientConfig"):
        dexbench.DexHandEnv("cube", task="reorient", config=dexbench.RotateConfig())
    easy = dexbench.get_task("reorient").presets["easy"]
    env = gym.make(dexbench.env_id("cube", "reorient"), collision="convex_hull", config=easy)
    obs, info = env.reset(seed=0)
    assert 0.2 < info["rotation_error"] < 0.6  # a short turn from the unrotated start


def test_vector_env_matches_single_envs_bit_for_bit():
    vec = gym.make_vec(
        dexbench.env_id("cube", "reorient"),
        num_envs=3,
        vectorization_mode="vector_entry_point",
        collision="convex_hull",
        nthread=2,
    )
    assert vec.task.name == "reorient" and vec.backend.name == "cpu" and vec.backend.bit_exact
    check_vector_env(vec)
    vec = dexbench.DexHandVectorEnv(3, object_name=FEW, task="reorient", collision="convex_hull", nthread=2)
    singles = [gym.make(dexbench.env_id(name, "reorient"), collision="convex_hull") for name in FEW]
    obs, _ = vec.reset(seed=7)
    for i, env in enumerate(singles):
        single, _ = env.reset(seed=7 + i)
        for key in single:
            assert np.array_equal(obs[key][i], single[key])
    rng = np.random.default_rng(0)
    for _ in range(20):
        actions = rng.uniform(-1, 1, (3, 20))
        obs, rewards, _, _, infos = vec.step(actions)
        for i, env in enumerate(singles):
            single, reward, _, _, info = env.step(actions[i])
            assert np.array_equal(obs["observation"][i], single["observation"]) and rewards[i] == reward
            assert infos["rotation_error"][i] == info["rotation_error"]


def test_point_clouds_follow_a_tilted_goal():
    env = dexbench.PointCloudObservation(gym.make(dexbench.env_id("cube", "reorient"), collision="convex_hull"))
    obs, _ = env.reset(seed=1)
    goal = obs["desired_goal"]
    # the goal cloud is the current cloud's points posed by the goal instead of the object's orientation
    rot_goal = dexbench.rotations.quat_to_mat(goal)
    rot_now = dexbench.rotations.quat_to_mat(obs["achieved_goal"])
    back = obs["goal_point_cloud"][:, :3] @ rot_goal  # body frame
    np.testing.assert_allclose(back @ rot_now.T, obs["point_cloud"][:, :3], atol=1e-5)
    assert np.ptp(obs["goal_point_cloud"][:, 2]) > 0
