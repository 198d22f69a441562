import json
import math

import gymnasium as gym
import numpy as np
import pytest
import torch as th
from scipy.spatial.transform import Rotation
from stable_baselines3.common.vec_env import DummyVecEnv

from baselines.configs import BUDGETS
from baselines.extractors import GeometryAwareExtractor
from baselines.pointnet import PointNetEncoder, PretrainHeads, geodesic_error, rotation_loss
from baselines.sb3_ext import RunningNormalizer
from baselines.train import make_model
from dexbench import PointCloudObservation
from dexbench.cli import main
from dexbench.eval.results import load_result

pytestmark = pytest.mark.needs_meshes
SMOKE = BUDGETS["smoke"].configs["oracle"]


def _vec(n_points=None):
    def make():
        env = gym.make("DexRotate-cube-v0", collision="convex_hull", max_episode_steps=20)
        return PointCloudObservation(env, num_points=n_points) if n_points else env

    return DummyVecEnv([make])


@pytest.fixture
def model():
    th.manual_seed(0)
    m = make_model("oracle", _vec(), SMOKE.replace(learning_starts=20), seed=0)
    m.learn(60)  # fills the buffer with 3 whole episodes and runs a few cycles
    return m


# ------------------------------------------------------------------------------------------- extensions
def test_action_l2_penalty(model):
    obs = model.replay_buffer.sample(16).observations
    pi = model.actor(obs)
    model.action_l2 = 0.0
    base = model.actor_loss(obs)
    model.action_l2 = 1.0
    assert (model.actor_loss(obs) - base).item() == pytest.approx(pi.pow(2).mean().item(), rel=1e-5)


def test_target_q_is_clipped_to_the_return_range(model):
    data = model.replay_buffer.sample(8)
    lo, hi = model.target_q_bounds()
    assert (lo, hi) == (0.0, pytest.approx(1 / (1 - model.gamma)))
    high = model.target_q(th.full((8, 1), 1e3), th.zeros(8, 1), data.next_observations)
    low = model.target_q(th.full((8, 1), -1e3), th.zeros(8, 1), data.next_observations)
    assert th.allclose(high, th.full_like(high, hi)) and th.all(low == 0)
    model.clip_target_q = False
    assert model.target_q(th.full((8, 1), 1e3), th.zeros(8, 1), data.next_observations).min() > hi


def test_random_eps_replaces_actions(model):
    model.action_noise = None
    model.random_eps = 0.0
    a, buffer_a = model._sample_action(learning_starts=0)
    expected, _ = model.predict(model._last_obs, deterministic=True)
    np.testing.assert_allclose(buffer_a, expected, atol=1e-6)
    model.random_eps = 1.0
    draws = np.stack([model._sample_action(learning_starts=0)[1] for _ in range(20)])
    assert not np.allclose(draws[0], expected, atol=1e-3)
    assert draws.std(axis=0).mean() > 0.3  # uniform in [-1, 1]: std ~0.58


def test_separate_learning_rates_and_per_cycle_polyak(model):
    model.actor_lr, model.critic_lr = 1e-4, 3e-4
    target_before = [p.detach().clone() for p in model.actor_target.parameters()]
    model.train(gradient_steps=3, batch_size=16)
    assert model.actor.optimizer.param_groups[0]["lr"] == 1e-4
    assert model.critic.optimizer.param_groups[0]["lr"] == 3e-4
    for before, target, online in zip(
        target_before, model.actor_target.parameters(), model.actor.parameters(), strict=True
    ):
        expected = (1 - model.tau) * before + model.tau * online.detach()
        assert th.allclose(target, expected, atol=1e-6)  # exactly one polyak update for the 3-step cycle


def test_normalizer_statistics_include_relabelled_goals(model):
    count = model.normalizer.count
    model.train(gradient_steps=2, batch_size=16)
    assert model.normalizer.count == count + 32  # every sampled (HER-relabelled) batch updates the stats
    norm = RunningNormalizer(["x"], clip=5.0, eps=0.01)
    data = np.random.default_rng(0).normal(3.0, 2.0, size=(1000, 4))
    norm.update({"x": data})
    mean, std = norm.stats("x")
    np.testing.assert_allclose(mean, data.mean(0))
    np.testing.assert_allclose(std, data.std(0))
    out_np = norm.normalize({"x": data[:5] * 100, "other": 1})
    out_th = norm.normalize({"x": th.as_tensor(data[:5] * 100)})
    assert out_np["other"] == 1 and np.abs(out_np["x"]).max() <= 5.0
    np.testing.assert_allclose(out_np["x"], out_th["x"].numpy(), atol=1e-5)


# -------------------------------------------------------------------------------------------- PointNet
def test_rotation_loss_matches_closed_form():
    # For a rotation by theta relative to R, ||R_hat - R||_F = 2 sqrt(2) sin(theta / 2): the loss is theta.
    thetas = np.linspace(0.0, np.pi, 9)
    base = Rotation.random(9, random_state=0).as_matrix()
    axis = Rotation.random(9, random_state=1).as_rotvec()
    axis /= np.linalg.norm(axis, axis=1, keepdims=True)
    r_hat = (Rotation.from_rotvec(axis * thetas[:, None]) * Rotation.from_matrix(base)).as_matrix()
    loss = rotation_loss(th.as_tensor(r_hat), th.as_tensor(base)).numpy()
    np.testing.assert_allclose(loss, thetas, atol=1e-6)
    np.testing.assert_allclose(geodesic_error(r_hat, base), thetas, atol=1e-6)
    assert rotation_loss(th.zeros(1, 3, 3), th.eye(3)[None]).item() == pytest.approx(2 * math.asin(math.sqrt(3 / 8)))


def test_encoder_shapes():
    enc, heads = PointNetEncoder(), PretrainHeads(85)
    feat = enc(th.randn(4, 128, 6), th.randn(4, 128, 6))
    assert feat.shape == (4, 512)
    logp, rot = heads(feat)
    assert logp.shape == (4, 85) and rot.shape == (4, 3, 3)
    assert th.allclose(logp.exp().sum(-1), th.ones(4))


@pytest.mark.parametrize("freeze", [True, False])
def test_frozen_encoder_receives_no_gradient(freeze):
    env = PointCloudObservation(gym.make("DexRotate-cube-v0", collision="convex_hull"), num_points=16)
    ext = GeometryAwareExtractor(env.observation_space, freeze=freeze)
    ext.train()
    bn_before = ext.encoder.net[1].running_mean.clone()
    obs, _ = env.reset(seed=0)
    batch = {k: th.as_tensor(np.stack([v, v]), dtype=th.float32) for k, v in obs.items()}
    batch["observation"].requires_grad_(True)  # the policy's other inputs carry gradients
    out = ext(batch)
    assert out.shape == (2, 61 + 4 + 4 + 512)
    out.sum().backward()
    grads = [p.grad for p in ext.encoder.parameters()]
    if freeze:
        assert all(g is None for g in grads) and not ext.encoder.training
        assert th.equal(ext.encoder.net[1].running_mean, bn_before)
    else:
        assert all(g is not None for g in grads) and ext.encoder.training


# ----------------------------------------------------------------------------------- compact cloud buffer
def test_compact_cloud_buffer_regenerates_consistent_clouds():
    from baselines.buffers import CompactCloudHerReplayBuffer

    vec = _vec(n_points=24)
    buf = CompactCloudHerReplayBuffer(200, vec.observation_space, vec.action_space, env=vec, n_sampled_goal=4,
                                      collision="convex_hull")  # fmt: skip
    assert "point_cloud" not in buf.observations and buf.object_index.dtype == np.int16
    obs = vec.reset()
    for _ in range(40):
        action = np.random.uniform(-1, 1, (1, 20)).astype(np.float32)
        nxt, reward, done, infos = vec.step(action)
        buf.add(obs, nxt, action, reward, done, infos)
        obs = nxt
    batch = buf.sample(32)
    cur, goal = batch.observations["point_cloud"].numpy(), batch.observations["goal_point_cloud"].numpy()
    assert cur.shape == (32, 24, 6)
    pool = buf.pool(buf.object_index[0, 0])
    for i in range(32):
        ra = Rotation.from_quat(batch.observations["achieved_goal"][i].numpy()[[1, 2, 3, 0]]).as_matrix()
        rd = Rotation.from_quat(batch.observations["desired_goal"][i].numpy()[[1, 2, 3, 0]]).as_matrix()
        body = cur[i, :, :3] @ ra  # back to the body frame: must be points of the object's pool
        dist = np.linalg.norm(body[:, None, :] - pool.points[None, :, :], axis=-1).min(axis=1)
        assert dist.max() < 1e-5
        np.testing.assert_allclose(goal[i, :, :3], cur[i, :, :3] @ ra @ rd.T, atol=1e-5)  # relabelled goal


# ----------------------------------------------------------------------------------- smoke runs, e2e
def _eval(tmp_path, run, extra=()):
    out = tmp_path / f"{run.name}.json"
    args = ["--objects", "cube", "--episodes", "1", "--seeds", "0", "--max-steps", "20", "--collision", "convex_hull"]
    assert main(["eval", "--policy", str(run / "model.zip"), *args, "--out", str(out), "--quiet", *extra]) == 0
    return load_result(out)


def test_smoke_oracle_multitask_geometry_end_to_end(tmp_path):
    oracle = tmp_path / "oracle"
    assert main(["train", "oracle", "--object", "cube", "--budget", "smoke", "--run-dir", str(oracle)]) == 0
    assert (oracle / "progress.csv").is_file() and json.loads((oracle / "run.json").read_text())["variant"] == "oracle"
    doc = _eval(tmp_path, oracle)
    assert doc["results"][0]["seeds"][0]["episodes"] == 1
    assert doc["method"]["hyperparameters"]["config"]["hidden"] == [64, 64]  # from the run's run.json
    assert doc["compute"]["training_env_steps"] == 2000 and doc["method"]["training_objects"] == ["cube"]

    multi = tmp_path / "multitask"
    assert main(["train", "multitask", "--budget", "smoke", "--objects", "cube", "dice", "--run-dir", str(multi)]) == 0
    _eval(tmp_path, multi)

    encoder = tmp_path / "encoder"
    assert main(["train", "encoder", "--objects", "cube", "dice", "--epochs", "1", "--samples-per-object", "8",
                 "--collision", "convex_hull", "--out", str(encoder)]) == 0  # fmt: skip
    assert json.loads((encoder / "metrics.json").read_text())["train_objects"]["accuracy"] >= 0
    geo = tmp_path / "geometry"
    assert main(["train", "geometry", "--budget", "smoke", "--objects", "cube", "dice", "--encoder",
                 str(encoder / "encoder.pt"), "--run-dir", str(geo)]) == 0  # fmt: skip
    side = json.loads((geo / "dexbench_policy.json").read_text())
    _eval(tmp_path, geo, ["--observation", "point_cloud", "--num-points", str(side["num_points"])])


def test_resume_continues_from_checkpoint(tmp_path, capsys):
    run = tmp_path / "run"
    assert main(["train", "oracle", "--object", "cube", "--run-dir", str(run), "--total-env-steps", "200"]) == 0
    assert main(["train", "oracle", "--object", "cube", "--run-dir", str(run), "--total-env-steps", "400",
                 "--resume"]) == 0  # fmt: skip
    assert "resumed from" in capsys.readouterr().out
    assert json.loads((run / "dexbench_policy.json").read_text())["training_env_steps"] == 400
