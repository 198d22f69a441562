import argparse
import json
import math

import gymnasium as gym
import numpy as np
import pytest

th = pytest.importorskip("torch")  # the fast tier without the train extra skips this module
pytest.importorskip("stable_baselines3")

from scipy.spatial.transform import Rotation  # noqa: E402

from baselines.cli import register  # noqa: E402
from baselines.clouds import CloudPoser, make_settings  # noqa: E402
from baselines.configs import BUDGETS, TrainConfig  # noqa: E402
from baselines.cycle import CycleTrainer  # noqa: E402
from baselines.episodes import EpisodeReplay, future_probability  # noqa: E402
from baselines.geometry_nets import GeometryPolicy  # noqa: E402
from baselines.pointnet import EncoderConfig, PointNetEncoder, PretrainHeads, geodesic_error, rotation_loss  # noqa: E402
from baselines.sb3_ext import RunningNormalizer  # noqa: E402
from baselines.train import make_model, make_vec_env, reward_function, training_env  # noqa: E402
from dexbench.cli import main  # noqa: E402
from dexbench.eval.validation import load_result  # noqa: E402
from dexbench.layout import obs_slice  # noqa: E402
from dexbench.registration import env_id  # noqa: E402
from dexbench.wrappers import PointCloudObservation  # noqa: E402
from dexbench.wrappers.point_cloud import PointCloudSettings  # noqa: E402

pytestmark = pytest.mark.needs_meshes
SMOKE = BUDGETS["smoke"].configs["oracle"]


@pytest.fixture(autouse=True, scope="module")
def _one_thread():
    """As ``dexbench train`` on a CPU: one torch thread (several fight over the cores of a shared machine)."""
    threads = th.get_num_threads()
    th.set_num_threads(1)
    yield
    th.set_num_threads(threads)


# ------------------------------------------------------------------------ the `paper` preset vs the original
# Each row: TrainConfig field, the original's value, where it is (geometry-dex at the pinned commit).
PAPER_TABLE = [
    ("rollouts_per_cycle", 425, "arguments_ddpg.py:48-49 (--num_rollouts)"),
    ("num_envs", 425, "arguments_ddpg.py:65-66 (--num_parallel_envs)"),
    ("replay_ratio", 22.966, "arguments_ddpg.py:63 (--epoch_per_cycle)"),
    ("batch_per_object", 256, "arguments_ddpg.py:31-32 (--batch_size; one batch per object, ddpg_agent.py:264-266)"),
    ("buffer_per_object", 1_000_000, "arguments_ddpg.py:25-26 (--buffer_size, per object: ddpg_agent.py:84-87)"),
    ("buffer_total_cap", 10_000_000, "arguments_ddpg.py:108-112 (cap at 1e7 in total)"),
    ("hidden", (768, 768, 768), "arguments_ddpg.py:79-80 (num_layers 4, width 768) + models/actor.py:97-104"),
    ("actor_lr", 0.001281, "arguments_ddpg.py:36-37"),
    ("critic_lr", 0.000884, "arguments_ddpg.py:38-39"),
    ("polyak", 0.95, "arguments_ddpg.py:40-41; once per cycle, ddpg_agent.py:164-168"),
    ("gamma", 0.98, "arguments_ddpg.py:33-34"),
    ("action_noise", 0.2, "arguments_ddpg.py:21-22; ddpg_agent.py:183-186"),
    ("random_eps", 0.3, "arguments_ddpg.py:23-24; ddpg_agent.py:188-192"),
    ("action_l2", 1.0, "arguments_ddpg.py:35; ddpg_agent.py:289-291"),
    ("norm_clip", 5.0, "arguments_ddpg.py:44-45 (--clip_range)"),
    ("obs_clip", 200.0, "arguments_ddpg.py:29-30 (--clip_obs); rl_modules/utils.py:92-95"),
    ("n_sampled_goal", 4, "arguments_ddpg.py:27-28 (--replay_k, 'future' :17-18); her.py:9"),
    ("normalizer_samples_per_cycle", 100, "ddpg_agent.py:200, 208 (num_transitions = T = 100)"),
    ("critic_outputs", 20, "models/critic.py:27-28 (value_net = MLPBase(3 * 512, action_dim))"),
    ("encoder_bn_train", True, "ddpg_agent.py:256-259 (.train() on every net); only grads are off, :348-350"),
    ("num_points", 128, "arguments_ddpg.py:83-84"),
    ("collision", "convex_hull", "dex_envs/assets/hand/manipulate_mug.xml:18, 27 (one type='mesh' geom: its hull)"),
    ("original_replay", True, "ddpg_agent.py:136-138 + replay_buffer.py:45-52 (each episode in T + 1 slots)"),
    (
        "normalizer_prior",
        True,
        "rl_modules/normalizer.py:22-25 (total_count starts at 1, mean 0 and std 1 until "
        "the first recompute_stats), :65-77",
    ),
    (
        "clouds",
        "original",
        "wrappers.py:41-55 (mesh_vert / mesh_normal drawn uniformly), :27-33 (each cloud "
        "normalised on its own), :13 (every env's RandomState(args.seed))",
    ),
    (
        "goal_pose",
        "fixed",
        "wrappers.py:54-57 (the target geom's xmat), which only gym's render posed: "
        "gym 0.17.3 robot_env.py:93-94 and hand/manipulate.py:247-256 (_render_callback); reset restores it",
    ),
]
ENCODER_TABLE = [
    ("batch_size", 128, "arguments_pointnet.py:15-16"),
    ("num_points", 128, "arguments_pointnet.py:17-18"),
    ("epochs", 30, "arguments_pointnet.py:21-22"),
    ("jitter", 0.00384, "arguments_pointnet.py:31-32 (--std_data_aug)"),
    ("alpha", 0.459, "arguments_pointnet.py:33-34"),
    ("lr", 0.0004086, "arguments_pointnet.py:37"),
    ("samples_per_epoch", 100_000, "train_pointnet.py:48 (num_data), 125-126 (__len__)"),
    ("lr_step_epochs", 5, "train_pointnet.py:167 (StepLR(step_size=5, gamma=0.5))"),
    ("lr_gamma", 0.5, "train_pointnet.py:167"),
    ("scheduler_before_epoch", True, "train_pointnet.py:171-172 (scheduler.step() first in every epoch)"),
    ("balanced_classes", True, "train_pointnet.py:90 (target = index % num_classes), :141 (shuffle=True)"),
    (
        "clouds",
        "original",
        "train_pointnet.py:62-73 (mesh_vert / mesh_normal drawn uniformly), :75-80, :109-110 "
        "(each cloud normalised on its own)",
    ),
]


@pytest.mark.parametrize(("name", "value", "where"), PAPER_TABLE, ids=[row[0] for row in PAPER_TABLE])
def test_paper_preset_equals_the_original(name, value, where):
    for variant in ("oracle", "multitask", "geometry"):
        assert getattr(BUDGETS["paper"].configs[variant], name) == value, where


def test_paper_cycle_arithmetic_and_budgets():
    paper = BUDGETS["paper"].configs
    # arguments_ddpg.py:101-106: int(425 * 100 / 256 * 22.966) = 3812 batches; oracle: 3812 updates of 256.
    assert paper["oracle"].updates_per_cycle(1, 100) == 3812
    # arguments_ddpg.py:127-129 + ddpg_agent.py:157: 3812 // 85 = 44 updates, each 85 x 256 samples.
    assert paper["multitask"].updates_per_cycle(85, 100) == 44
    assert paper["multitask"].buffer_capacity(85) == 10_000_000 // 85
    assert paper["oracle"].buffer_capacity(1) == 1_000_000
    assert paper["oracle"].total_env_steps == 40_000_000  # the paper: 3,400M oracle steps / 85 objects
    assert paper["multitask"].total_env_steps == paper["geometry"].total_env_steps == 200_000_000


@pytest.mark.parametrize(("name", "value", "where"), ENCODER_TABLE, ids=[row[0] for row in ENCODER_TABLE])
def test_encoder_preset_equals_the_original(name, value, where):
    assert getattr(EncoderConfig(), name) == value, where


def test_short_and_smoke_keep_the_scheme():
    short = BUDGETS["short"].configs["oracle"]
    assert short.replay_ratio == BUDGETS["paper"].configs["oracle"].replay_ratio
    assert short.rollouts_per_cycle * 100 <= 1000 and short.updates_per_cycle(1, 100) == 17
    for budget in ("short", "smoke"):
        for variant, config in BUDGETS[budget].configs.items():
            n = 1 if variant == "oracle" else len(BUDGETS[budget].multitask_objects) if budget == "smoke" else 85
            config.check(n)


# ------------------------------------------------------------------------------------ episode buffers, HER
def _synthetic_replay(n_objects=2, episodes=3, horizon=10, capacity=100):
    replay = EpisodeReplay(n_objects, horizon, {"obs": 2, "goal": 4, "action": 1}, capacity, seed=0)
    eps = n_objects * episodes
    data = {
        "obs": np.zeros((eps, horizon + 1, 2), np.float32),
        "ag": np.zeros((eps, horizon + 1, 4), np.float32),
        "g": np.full((eps, horizon, 4), -1.0, np.float32),
        "actions": np.zeros((eps, horizon, 1), np.float32),
    }
    objects = np.repeat(np.arange(n_objects), episodes)
    for e in range(eps):
        data["ag"][e, :, 0] = np.arange(horizon + 1)  # achieved goal encodes the step ...
        data["ag"][e, :, 1] = e  # ... and the episode
        data["obs"][e, :, 0] = np.arange(horizon + 1)
        data["obs"][e, :, 1] = objects[e]
    replay.store(objects, data)
    return replay


def test_her_future_relabelling_is_per_object_and_vectorised():
    replay = _synthetic_replay()
    batch = replay.sample(4000, future_probability(4), lambda ag, g: (ag[:, 0] == g[:, 0]).astype(np.float32))
    assert batch["obs"].shape == (8000, 2)
    np.testing.assert_array_equal(batch["obj"], np.repeat([0, 1], 4000))  # one batch from each object's buffer
    np.testing.assert_array_equal(batch["obs"][:, 1], batch["obj"])  # rows really come from that object
    t = batch["obs"][:, 0]
    relabelled = batch["g"][:, 0] >= 0
    assert abs(relabelled.mean() - 0.8) < 0.03  # future_p = 1 - 1 / (1 + k)
    future = batch["g"][relabelled]
    assert np.all(future[:, 0] >= t[relabelled] + 1) and np.all(future[:, 0] <= 10)  # a later step, <= T
    assert np.all(future[:, 1] == batch["ag"][relabelled, 1])  # of the same episode
    np.testing.assert_array_equal(batch["r"][:, 0], batch["ag_next"][:, 0] == batch["g"][:, 0])  # recomputed
    np.testing.assert_array_equal(batch["obs_next"][:, 0], t + 1)


def test_buffer_capacity_and_replacement():
    replay = _synthetic_replay(n_objects=1, episodes=3, horizon=10, capacity=20)  # 2 episodes of room
    assert replay.episodes == 2 and replay.sizes.tolist() == [2] and replay.transitions == 20
    with pytest.raises(ValueError, match="below one episode"):
        EpisodeReplay(1, 100, {"obs": 1, "goal": 4, "action": 1}, 50)


def test_buffer_save_and_load_round_trip(tmp_path):
    replay = _synthetic_replay()
    replay.save(tmp_path / "replay.npz")
    other = EpisodeReplay(2, 10, {"obs": 2, "goal": 4, "action": 1}, 100, seed=5)
    other.load(tmp_path / "replay.npz")
    reward = lambda ag, g: np.zeros(len(ag))  # noqa: E731
    a, b = replay.sample(16, 0.8, reward), other.sample(16, 0.8, reward)
    for key in a:
        np.testing.assert_array_equal(a[key], b[key])


# --------------------------------------------------------------------------------- the cycle trainer
HORIZON = 20  # short episodes keep the trainer tests CI-sized


def _trainer(variant="oracle", objects=("cube",), **changes):
    config = SMOKE.replace(
        num_envs=len(objects),
        rollouts_per_cycle=len(objects),
        batch_per_object=16,
        replay_ratio=5.0,
        hidden=(32, 32),
        **changes,
    )
    th.manual_seed(0)
    cloud = make_settings(config.num_points)
    env = make_vec_env(variant, list(objects), config, seed=0, cloud=cloud, max_episode_steps=HORIZON)
    model = make_model(variant, env, config, seed=0, cloud=cloud)
    poser = CloudPoser(objects, cloud, config.collision, model.device) if variant == "geometry" else None
    return CycleTrainer(
        model, env, list(objects), config, reward_function(objects, training_env(config)), 0, poser, horizon=HORIZON
    )


@pytest.fixture(scope="module")
def trainer():
    tr = _trainer()
    tr.cycle()
    return tr


def test_a_cycle_collects_whole_episodes_and_runs_the_updates(trainer):
    assert trainer.replay.sizes.tolist() == [1] and trainer.env_steps == HORIZON
    assert trainer.updates == int(1 * HORIZON / 16 * 5.0)
    ep = trainer.replay.arrays
    quat = obs_slice("object_quat")
    np.testing.assert_array_equal(ep["obs"][0, 0, 1:, quat], ep["ag"][0, 0, 1:])  # next obs line up with ag
    assert trainer.model.normalizer.count == SMOKE.normalizer_samples_per_cycle  # HER samples of the new episodes


def test_one_polyak_update_per_cycle(trainer):
    before = [p.detach().clone() for p in trainer.model.actor_target.parameters()]
    trainer.learn()
    tau = 1 - trainer.config.polyak
    for old, target, online in zip(
        before, trainer.model.actor_target.parameters(), trainer.model.actor.parameters(), strict=True
    ):
        assert th.allclose(target, (1 - tau) * old + tau * online.detach(), atol=1e-6)


def test_action_l2_penalty_and_target_clip(trainer):
    obs, nxt, _, _, _ = trainer.batch()
    pi = trainer.model.actor(obs)
    config = trainer.config
    trainer.config = config.replace(action_l2=0.0)
    base = trainer.actor_loss(obs)
    trainer.config = config
    assert (trainer.actor_loss(obs) - base).item() == pytest.approx(pi.pow(2).mean().item(), rel=1e-5)
    lo, hi = trainer.target_q_bounds()
    assert (lo, hi) == (0.0, pytest.approx(1 / (1 - config.gamma)))
    n = len(pi)
    high = trainer.target_q(th.full((n, 1), 1e3), nxt)
    assert th.allclose(high, th.full_like(high, hi)) and th.all(trainer.target_q(-high, nxt) == 0)


def test_exploration_noise_and_random_actions(trainer):
    obs = trainer.env.reset()
    cfg = trainer.config
    with th.no_grad():
        greedy = trainer.model.actor(trainer.model.normalizer.normalize(trainer._tensors(obs))).numpy()
    trainer.config = cfg.replace(action_noise=0.0, random_eps=0.0)
    np.testing.assert_allclose(trainer.explore(obs), greedy, atol=1e-6)
    trainer.config = cfg.replace(action_noise=0.0, random_eps=1.0)
    draws = np.concatenate([trainer.explore(obs) for _ in range(20)])
    assert draws.std(axis=0).mean() > 0.3  # uniform in [-1, 1]: std ~0.58
    trainer.config = cfg


def test_update_sums_per_object_losses():
    tr = _trainer("multitask", ("cube", "dice"))
    tr.cycle()
    obs, nxt, actions, rewards, obj = tr.batch()
    model = tr.model
    per_object = []
    for rows in (slice(0, 16), slice(16, 32)):
        o = {k: v[rows] for k, v in obs.items()}
        target = tr.target_q(rewards[rows], {k: v[rows] for k, v in nxt.items()})
        per_object.append((target - model.critic(o, actions[rows])[0]).pow(2).mean())
    target = tr.target_q(rewards, nxt)
    summed = 2 * (target - model.critic(obs, actions)[0]).pow(2).mean()
    assert summed.item() == pytest.approx(sum(per_object).item(), rel=1e-5)
    assert tr._chunks(obj) == [(slice(None), 2.0)]
    tr.env.close()


def test_same_seed_same_training():
    runs = []
    for _ in range(2):
        tr = _trainer()
        stats = [tr.cycle() for _ in range(2)]
        runs.append(([s.actor_loss for s in stats], [p.detach().clone() for p in tr.model.actor.parameters()]))
        tr.env.close()
    assert runs[0][0] == runs[1][0]
    assert all(th.equal(a, b) for a, b in zip(runs[0][1], runs[1][1], strict=True))


def test_normalizer_statistics_and_tensor_cache():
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
    norm.update({"x": data + 10})  # the cached device statistics follow the update
    np.testing.assert_allclose(
        norm.normalize({"x": th.as_tensor(data[:5])})["x"].numpy(), norm.normalize({"x": data[:5]})["x"], atol=1e-5
    )


def test_normalizer_prior_is_the_originals():
    """``rl_modules/normalizer.py``: total_count starts at 1 (zero sums); mean 0, std 1 until the first update."""
    norm = RunningNormalizer(["x"], clip=5.0, eps=0.01, prior=True)
    first = np.array([[7.0, -0.5, 300.0]])
    assert norm.normalize({"x": first})["x"].tolist() == [[5.0, -0.5, 5.0]]  # clip((v - 0) / 1, -5, 5)
    assert RunningNormalizer(["x"]).normalize({"x": first})["x"] is first  # no prior: raw until an update
    data = np.random.default_rng(1).normal(2.0, 3.0, size=(100, 3))
    norm.update({"x": data})
    total_sum, total_sumsq, total_count = data.sum(0), np.square(data).sum(0), 1.0 + len(data)  # the original's
    mean = total_sum / total_count
    std = np.sqrt(np.maximum(0.01**2, total_sumsq / total_count - np.square(mean)))
    ours_mean, ours_std = norm.stats("x")
    np.testing.assert_allclose(ours_mean, mean, rtol=1e-12)
    np.testing.assert_allclose(ours_std, std, rtol=1e-12)
    tensor = norm.normalize({"x": th.as_tensor(first)})["x"].numpy()
    np.testing.assert_allclose(tensor, np.clip((first - mean) / std, -5, 5), rtol=1e-6)


# ---------------------------------------------------------------------------- geometry networks, clouds
def test_geometry_paper_network_matches_the_original():
    tr = _trainer("geometry", ("cube",))
    tr.cycle()
    policy = tr.model.policy
    assert isinstance(policy, GeometryPolicy)
    assert policy.critic.value[-1].out_features == 20  # one value per action dimension
    assert policy.actor.features.pointnet.in_channels == 2 * make_settings(32).channels
    obs, _, actions, _, _ = tr.batch()
    feats = policy.actor.features(obs)
    assert feats.shape == (16, 1024)
    np.testing.assert_allclose(feats[:, :512].norm(dim=1).detach().numpy(), 1.0, atol=1e-5)  # L2-normalised
    bn = policy.actor.features.pointnet.net[1]
    before = bn.running_mean.clone()
    tr.cycle()
    assert not th.equal(bn.running_mean, before)  # train-mode batch norm during updates (the quirk)
    assert all(p.grad is None for p in policy.actor.features.pointnet.parameters())  # frozen
    tr.env.close()


def test_frozen_encoder_runs_once_per_batch_with_the_original_result():
    """Two frozen-PointNet passes per batch give what five copies give (same losses, weights, actor BN stats)."""
    runs = []
    for shared in (True, False):
        tr = _trainer("geometry", ("cube", "dice"))
        calls = []
        nets = tr.model.policy.pointnets()
        for net in nets:
            net.load_state_dict(nets[0].state_dict())  # as load_encoder_into does: one encoder, four copies
            net.register_forward_hook(lambda *_, calls=calls: calls.append(1))
        if not shared:
            tr._encode_once = lambda obs, nxt: None
        stats = tr.cycle()
        bn = tr.model.policy.actor.features.pointnet.net[1]
        weights = [p.detach().clone() for p in tr.model.actor.parameters()]
        runs.append((stats.actor_loss, stats.critic_loss, weights, bn.running_mean.clone(), len(calls)))
        updates = tr.updates
        tr.env.close()
    (a1, c1, w1, bn1, n1), (a2, c2, w2, bn2, n2) = runs
    assert (a1, c1) == (a2, c2) and th.equal(bn1, bn2)
    assert all(th.equal(x, y) for x, y in zip(w1, w2, strict=True))
    chunks = 2 * updates  # one batch per object per update (train-mode batch norm)
    assert n1 - 2 * chunks == n2 - 5 * chunks > 0  # the same acting passes; 2 passes per batch against 5


def test_geometry_clean_variant_keeps_batch_norm_fixed():
    tr = _trainer("geometry", ("cube",), critic_outputs=1, encoder_bn_train=False)
    bn = tr.model.policy.critic.features.pointnet.net[1]
    before = bn.running_mean.clone()
    tr.cycle()
    assert tr.model.policy.critic.value[-1].out_features == 1 and th.equal(bn.running_mean, before)
    tr.env.close()


def test_encoder_goes_into_the_four_networks(tmp_path):
    from baselines.pointnet import CHECKPOINT_FORMAT
    from baselines.train import load_encoder_into

    config = SMOKE.replace(hidden=(32, 32))
    cloud = make_settings(config.num_points)
    env = make_vec_env("geometry", ["cube"], config, seed=0, cloud=cloud)
    model = make_model("geometry", env, config, cloud=cloud)
    encoder = PointNetEncoder(in_channels=12)
    th.save({"format": CHECKPOINT_FORMAT, "encoder": encoder.state_dict(), "in_channels": 12}, tmp_path / "e.pt")
    load_encoder_into(model, tmp_path / "e.pt", cloud)
    nets = model.policy.pointnets()
    assert len(nets) == 4 and all(th.equal(net.net[0].weight, encoder.net[0].weight) for net in nets)
    env.close()
    with pytest.raises(ValueError, match="channels"):
        load_encoder_into(model, tmp_path / "e.pt", PointCloudSettings(num_points=32, normals=False))


def test_cloud_poser_matches_pools_and_goals():
    from dexbench.scene_cache import object_model
    from dexbench.wrappers.point_cloud import build_point_set

    settings = make_settings(24)
    poser = CloudPoser(["cube"], settings, "convex_hull", th.device("cpu"))
    quats = Rotation.random(8, random_state=0).as_quat()[:, [3, 0, 1, 2]]
    goals = Rotation.random(8, random_state=1).as_quat()[:, [3, 0, 1, 2]]
    body = poser.draw(np.zeros(8, dtype=int))
    cur, goal = poser.pose(body, quats).numpy(), poser.pose(body, goals).numpy()
    pset = build_point_set(object_model("cube", "convex_hull"), settings.sampling, settings.normalize)
    for i in range(8):
        ra = Rotation.from_quat(quats[i, [1, 2, 3, 0]]).as_matrix()
        rd = Rotation.from_quat(goals[i, [1, 2, 3, 0]]).as_matrix()
        back = cur[i, :, :3] @ ra
        assert np.linalg.norm(back[:, None] - pset.points[None], axis=-1).min(axis=1).max() < 1e-5
        np.testing.assert_allclose(goal[i, :, :3], cur[i, :, :3] @ ra @ rd.T, atol=1e-5)
        np.testing.assert_allclose(np.linalg.norm(cur[i, :, 3:], axis=1), 1.0, atol=1e-5)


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


def test_encoder_and_heads_as_the_original():
    enc, heads = PointNetEncoder(in_channels=6), PretrainHeads(85)
    feat = enc(th.randn(4, 128, 3), th.randn(4, 128, 3))
    assert feat.shape == (4, 512)
    heads.eval()
    logp, rot = heads(feat)
    assert logp.shape == (4, 85) and rot.shape == (4, 3, 3)
    assert th.allclose(logp.exp().sum(-1), th.ones(4))
    kinds = [type(m).__name__ for m in heads.cls]
    assert kinds == ["Linear", "BatchNorm1d", "ReLU", "Linear", "Dropout", "BatchNorm1d", "ReLU", "Linear"]
    assert heads.cls[4].p == 0.3 and heads.cls[0].out_features == 512 and heads.cls[3].out_features == 256


# ------------------------------------------------------------------------------------------------- CLI
def _train_cli(argv):
    parser = argparse.ArgumentParser(prog="dexbench")
    register(parser.add_subparsers(dest="command", required=True))
    args = parser.parse_args(argv)
    return args.func(args)


@pytest.mark.parametrize(
    "argv",
    [
        ["train", "oracle", "--object", "cube", "--seed", "-1"],
        ["train", "oracle", "--object", "cube", "--seed", "2.5"],
        ["train", "oracle", "--object", "cube", "--total-env-steps", "-5"],
        ["train", "oracle", "--object", "cube", "--total-env-steps", "0"],
        ["train", "multitask", "--replay-ratio", "nan"],
        ["train", "multitask", "--num-envs", "0"],
    ],
)
def test_bad_numbers_are_usage_errors(argv, capsys):
    with pytest.raises(SystemExit) as exit_info:
        _train_cli(argv)
    assert exit_info.value.code == 2
    assert "Traceback" not in capsys.readouterr().err


@pytest.mark.parametrize(
    ("argv", "needle"),
    [
        (["train", "geometry", "--objects", "cube", "--encoder", "missing.pt"], "missing.pt"),
        (["train", "multitask", "--objects", "cube", "cube"], "twice"),
        (["train", "oracle", "--object", "no_such_object"], "no_such_object"),
        (["train", "multitask", "--objects", "cube", "dice", "--num-envs", "3"], "num_envs"),
        (["train", "multitask", "--objects", "cube", "--num-envs", "100000000"], "at most 4,096"),
        (
            ["train", "geometry", "--objects", "cube", "--budget", "lite2", "--finetune", "--encoder", "x.pt"],
            "finetune",
        ),
    ],
)
def test_bad_inputs_fail_before_any_work(argv, needle, tmp_path, capsys, monkeypatch):
    import baselines.train

    def no_envs(*args, **kwargs):
        raise AssertionError("an env was built before the arguments were checked")

    monkeypatch.setattr(baselines.train, "make_vec_env", no_envs)
    run = tmp_path / "run"
    assert _train_cli([*argv, "--run-dir", str(run)]) == 2
    err = capsys.readouterr().err.strip()
    assert needle in err and len(err.splitlines()) == 1 and not run.exists()


def test_bad_encoder_file_is_a_one_line_error(tmp_path, capsys):
    bad = tmp_path / "bad.pt"
    bad.write_text("not a checkpoint")
    assert _train_cli(["train", "geometry", "--objects", "cube", "--encoder", str(bad)]) == 2
    assert "bad.pt" in capsys.readouterr().err


# ----------------------------------------------------------------------------------- smoke runs, e2e
def _eval(tmp_path, run):
    """``dexbench eval`` of a run folder: the policy card gives the loader, the observation and the collision."""
    out = tmp_path / f"{run.name}.json"
    args = ["--objects", "cube", "--episodes", "1", "--max-steps", "20", "--out", str(out), "--quiet"]
    assert main(["eval", "--policy", str(run / "policy"), *args]) == 0  # the run's weights-only checkpoint
    full = tmp_path / f"{run.name}-full.json"
    assert main(["eval", "--policy", str(run / "model.zip"), *args[:-3], "--out", str(full), "--quiet"]) == 2
    assert (
        main(
            [
                "eval",
                "--policy",
                str(run / "model.zip"),
                *args[:-3],
                "--out",
                str(full),
                "--quiet",
                "--trust-policy-code",
            ]
        )
        == 0
    )
    doc = load_result(out)
    assert [r["runs"][0]["final_rotation_error"] for r in doc["results"]] == [
        r["runs"][0]["final_rotation_error"] for r in load_result(full)["results"]
    ]
    return doc


def test_smoke_oracle_multitask_geometry_end_to_end(tmp_path):
    oracle = tmp_path / "oracle"
    assert (
        _train_cli(
            [
                "train",
                "oracle",
                "--object",
                "cube",
                "--run-dir",
                str(oracle),
                "--total-env-steps",
                "400",
                "--no-progress",
            ]
        )
        == 0
    )
    assert len((oracle / "progress.csv").read_text().splitlines()) == 1 + 2  # header + 2 cycles of 2 episodes
    doc = _eval(tmp_path, oracle)
    assert doc["method"]["hyperparameters"]["config"]["hidden"] == [64, 64]
    assert doc["runs"][0]["training_env_steps"] == 400 and doc["method"]["training_objects"] == ["cube"]

    multi = tmp_path / "multitask"
    assert (
        _train_cli(
            [
                "train",
                "multitask",
                "--objects",
                "cube",
                "dice",
                "--run-dir",
                str(multi),
                "--total-env-steps",
                "400",
                "--no-progress",
            ]
        )
        == 0
    )
    _eval(tmp_path, multi)

    encoder = tmp_path / "encoder"
    assert (
        _train_cli(
            [
                "train",
                "encoder",
                "--budget",
                "smoke",
                "--objects",
                "cube",
                "dice",
                "--epochs",
                "2",
                "--samples-per-epoch",
                "16",
                "--collision",
                "convex_hull",
                "--out",
                str(encoder),
                "--device",
                "cpu",
            ]
        )
        == 0
    )
    metrics = json.loads((encoder / "metrics.json").read_text())
    assert 0 <= metrics["train_objects"]["accuracy"] <= 1 and [h["lr"] for h in metrics["history"]] == [4.086e-4] * 2
    geo = tmp_path / "geometry"
    assert (
        _train_cli(
            [
                "train",
                "geometry",
                "--objects",
                "cube",
                "dice",
                "--encoder",
                str(encoder / "encoder.pt"),
                "--run-dir",
                str(geo),
                "--total-env-steps",
                "400",
                "--no-progress",
            ]
        )
        == 0
    )
    _eval(tmp_path, geo)


def test_resume_continues_and_a_used_run_dir_is_refused(tmp_path, capsys):
    run = tmp_path / "run"
    base = ["train", "oracle", "--object", "cube", "--run-dir", str(run), "--no-progress"]
    assert _train_cli([*base, "--total-env-steps", "200"]) == 0
    assert _train_cli([*base, "--total-env-steps", "400"]) == 2  # would overwrite the run
    assert "--resume" in capsys.readouterr().err
    assert _train_cli([*base, "--total-env-steps", "400", "--resume"]) == 0
    assert "resumed from" in capsys.readouterr().out
    assert json.loads((run / "checkpoints" / "state.json").read_text())["env_steps"] == 400
    assert len((run / "progress.csv").read_text().splitlines()) == 1 + 2
    sb3 = (run / "logs" / "progress.csv").read_text().splitlines()  # SB3's logger mirrors it, resumed too
    assert len(sb3) == 1 + 2 and "rollout/success_rate" in sb3[0] and "time/total_timesteps" in sb3[0]


@pytest.mark.parametrize(
    ("change", "needle"),
    [
        ({"model": "../../victim.zip"}, "a file the trainer writes"),
        ({"replay": "/etc/passwd"}, "a file the trainer writes"),
        ({"env_steps": -5}, "non-negative integer"),
        ({"cycles": "2"}, "non-negative integer"),
        (None, "damaged"),
    ],
)
def test_a_damaged_resume_state_is_one_line_and_deletes_nothing(tmp_path, capsys, change, needle):
    run = tmp_path / "run"
    base = ["train", "oracle", "--object", "cube", "--run-dir", str(run), "--no-progress"]
    assert _train_cli([*base, "--total-env-steps", "200"]) == 0
    victim = tmp_path / "victim.zip"
    victim.write_text("someone else's file")
    state = run / "checkpoints" / "state.json"
    if change is None:
        state.write_text('{"env_steps": ')
    else:
        state.write_text(json.dumps({**json.loads(state.read_text()), **change}))
    capsys.readouterr()
    assert _train_cli([*base, "--total-env-steps", "400", "--resume"]) == 2
    err = capsys.readouterr().err.strip()
    assert needle in err and len(err.splitlines()) == 1 and "Traceback" not in err, err
    assert victim.read_text() == "someone else's file"


def test_a_second_training_on_one_run_folder_fails_at_once(tmp_path, capsys):
    from dexbench.eval.outputs import path_lock

    run = tmp_path / "run"
    with path_lock(run):  # another process trains there (a killed sweep driver's job, say)
        code = _train_cli(
            ["train", "oracle", "--object", "cube", "--run-dir", str(run), "--no-progress", "--total-env-steps", "200"]
        )
    err = capsys.readouterr().err
    assert code == 2 and "another training is writing this run folder" in err and not run.exists()


def test_run_folder_is_versioned_and_checked_on_resume(tmp_path, capsys):
    from baselines.run_folder import RUN_FORMAT

    run = tmp_path / "run"
    base = ["train", "oracle", "--object", "cube", "--run-dir", str(run), "--no-progress", "--resume"]
    assert _train_cli([*base, "--total-env-steps", "200"]) == 0
    meta = json.loads((run / "run.json").read_text())
    assert (meta["format"], meta["task"], meta["objects"]) == (RUN_FORMAT, "rotate", ["cube"])

    def refused(*extra):
        assert _train_cli([*base, "--total-env-steps", "400", *extra]) == 2
        err = capsys.readouterr().err.strip()
        assert len(err.splitlines()) == 1 and str(run / "run.json") in err
        return err

    assert "seed" in refused("--seed", "1")
    assert "batch_per_object=64" in refused("--batch-per-object", "32")
    (run / "run.json").write_text(json.dumps({**meta, "format": "dexbench-run/9"}))
    assert "'dexbench-run/9'" in refused() and "new --run-dir" in refused()
    (run / "run.json").write_text("{")
    assert "not valid JSON" in refused()
    # without the format key (no released version wrote one): refused, naming the format it reads
    (run / "run.json").write_text(json.dumps({k: v for k, v in meta.items() if k != "format"}))
    assert "format None is not 'dexbench-run/1'" in refused()


def test_reorient_task_trains_records_its_task_and_evaluates(tmp_path, capsys):
    from dexbench.eval.card import PolicyCard

    run = tmp_path / "reorient"
    base = ["train", "oracle", "--object", "cube", "--task", "reorient", "--run-dir", str(run), "--no-progress"]
    assert _train_cli([*base, "--total-env-steps", "200"]) == 0
    assert "--task reorient" in capsys.readouterr().out  # the printed eval command
    assert json.loads((run / "run.json").read_text())["task"] == "reorient"
    card = PolicyCard.read(run)
    assert (card.task, card.env_id) == ("reorient", "DexReorient-cube-v2")
    replay = json.loads((run / "checkpoints" / "state.json").read_text())["replay"]
    goals = np.load(run / "checkpoints" / replay)["g"][0, 0]
    assert np.abs(goals[:, 1:3]).max() > 0.1  # full-SO(3) goals: not yaw-only quaternions (w, 0, 0, z)
    assert _train_cli(["train", "oracle", "--object", "cube", "--run-dir", str(run), "--resume", "--no-progress"]) == 2
    assert "'reorient'" in capsys.readouterr().err  # resuming it as a rotate run is refused
    out = tmp_path / "reorient.json"
    args = ["--task", "reorient", "--objects", "cube", "--episodes", "1", "--max-steps", "20", "--out", str(out)]
    assert main(["eval", "--policy", str(run / "policy"), *args, "--quiet"]) == 0
    assert load_result(out)["task"]["family"] == "reorient"


def test_policy_loader_acts_and_checks_the_observation(tmp_path):
    from types import SimpleNamespace

    from baselines.policy_loader import load

    run = tmp_path / "run"  # through the core CLI: `train` is found as a `dexbench.commands` plugin
    assert (
        main(
            ["train", "oracle", "--object", "cube", "--run-dir", str(run), "--total-env-steps", "200", "--no-progress"]
        )
        == 0
    )
    env = gym.make(env_id("cube"), collision="convex_hull")
    policy = load(run / "model.zip", SimpleNamespace(observation="state"), env.observation_space, env.action_space)
    obs, _ = env.reset(seed=0)
    batch = policy.act_batch({k: np.stack([v, v, v]) for k, v in obs.items()})
    assert batch.shape == (3, 20) and np.allclose(batch[1], policy.act(obs), atol=1e-6)
    cloud_env = PointCloudObservation(env, settings=make_settings(8))
    with pytest.raises(ValueError, match="observation"):
        load(run / "model.zip", SimpleNamespace(observation="state"), cloud_env.observation_space, env.action_space)


def test_train_config_round_trip():
    config = BUDGETS["paper"].configs["geometry"]
    assert TrainConfig.from_dict(json.loads(json.dumps(config.to_dict()))) == config
    with pytest.raises(ValueError, match="bogus"):
        TrainConfig.from_dict({"total_env_steps": 1, "bogus": 2})


# ------------------------------------------------------------------------------------ SB3's training loop
def _weights(trainer) -> list[th.Tensor]:
    return [t.detach().clone() for t in trainer.model.policy.state_dict().values()]


@pytest.mark.parametrize("variant", ["oracle", "geometry"])
def test_learn_in_sb3s_loop_is_the_cycle_bit_for_bit(variant):
    """DexDDPG.learn (SB3's OffPolicyAlgorithm.learn) trains exactly as the trainer's own loop: three cycles'
    losses, success rates and every weight, for a state and a point-cloud variant."""
    objects = ("cube", "mug") if variant == "geometry" else ("cube",)
    runs = []
    for way in ("cycle", "learn"):
        trainer, stats = _trainer(variant, objects, num_points=16), []
        if way == "cycle":
            trainer.run(3 * trainer.steps_per_cycle, stats.append)
        else:
            assert trainer.model.learn(3 * trainer.steps_per_cycle, on_cycle=stats.append) is trainer.model
        losses = [(s.cycle, s.env_steps, s.success_rate, s.actor_loss, s.critic_loss) for s in stats]
        runs.append((losses, _weights(trainer), trainer.model.normalizer.count))
        trainer.env.close()
    (a_losses, a_weights, a_count), (b_losses, b_weights, b_count) = runs
    assert len(a_losses) == 3 and a_losses == b_losses and a_count == b_count
    assert all(th.equal(x, y) for x, y in zip(a_weights, b_weights, strict=True))


def test_sb3_callbacks_and_logger_work_in_learn(tmp_path):
    """SB3's CheckpointCallback, EvalCallback, ProgressBarCallback and a custom callback run inside learn(); the
    callbacks see every vector step; a callback that returns False stops training before the cycle's updates."""
    from stable_baselines3.common.callbacks import BaseCallback, CheckpointCallback, EvalCallback
    from stable_baselines3.common.logger import configure

    from baselines.sb3_ext import DexDDPG

    class Count(BaseCallback):
        def __init__(self, stop_at: int | None = None) -> None:
            super().__init__()
            self.stop_at, self.rollouts = stop_at, 0

        def _on_rollout_end(self) -> None:
            self.rollouts += 1

        def _on_step(self) -> bool:
            return self.stop_at is None or self.n_calls < self.stop_at

    trainer = _trainer()
    eval_env = make_vec_env("oracle", ["cube"], trainer.config, seed=1, max_episode_steps=HORIZON)
    count = Count()
    callbacks = [
        count,
        CheckpointCallback(save_freq=HORIZON, save_path=str(tmp_path / "ckpt"), name_prefix="dex"),
        EvalCallback(eval_env, n_eval_episodes=1, eval_freq=2 * HORIZON, log_path=str(tmp_path / "eval"), verbose=0),
    ]
    trainer.model.set_logger(configure(str(tmp_path / "logs"), ["csv"]))
    trainer.model.learn(2 * trainer.steps_per_cycle, callback=callbacks, progress_bar=True)
    assert count.n_calls == 2 * HORIZON and count.rollouts == 2 and trainer.cycles == 2
    assert sorted(p.name for p in (tmp_path / "ckpt").iterdir()) == [
        f"dex_{n}_steps.zip" for n in (HORIZON, 2 * HORIZON)
    ]
    assert DexDDPG.load(tmp_path / "ckpt" / f"dex_{2 * HORIZON}_steps.zip").normalizer.count > 0  # after cycle 1
    assert np.load(tmp_path / "eval" / "evaluations.npz")["timesteps"].tolist() == [2 * HORIZON]
    log = (tmp_path / "logs" / "progress.csv").read_text().splitlines()
    header, rows = log[0].split(","), [dict(zip(log[0].split(","), r.split(","), strict=True)) for r in log[1:]]
    assert "eval/mean_reward" in header  # EvalCallback's keys in the same logger
    assert [r["time/total_timesteps"] for r in rows if r["train/actor_loss"]] == ["20.0", "40.0"]  # a row per cycle
    stop = Count(stop_at=5)
    trainer.model.learn(trainer.steps_per_cycle, callback=stop)
    assert stop.n_calls == 5 and trainer.cycles == 2 and trainer.replay.sizes.tolist() == [2]  # nothing stored
    trainer.model.learn(trainer.steps_per_cycle)  # the next cycle starts from a reset and completes
    assert trainer.cycles == 3 and trainer.replay.sizes.tolist() == [3]
    eval_env.close()
    trainer.env.close()


def test_learn_needs_a_trainer(trainer):
    from baselines.sb3_ext import DexDDPG

    model = DexDDPG("MultiInputPolicy", trainer.env, buffer_size=1, learning_starts=0)
    with pytest.raises(RuntimeError, match="CycleTrainer"):
        model.learn(10)


def test_easy_never_replaces_a_budgets_own_env_settings(tmp_path, capsys):
    """--easy on a track budget (its own goals) is refused before any work; on a budget without them it applies."""
    run = tmp_path / "run"
    argv = ["train", "oracle", "--object", "cube", "--budget", "lite2", "--easy", "--run-dir", str(run)]
    assert _train_cli(argv) == 2
    err = capsys.readouterr().err
    assert "--easy: budget lite2 has its own env settings" in err and "smoke" in err and len(err.splitlines()) == 1
    assert not run.exists()


def test_a_checkpoint_sweeps_what_a_killed_run_left(tmp_path):
    """Files a run killed mid-checkpoint left (the previous checkpoint's, not yet removed; a half-written temp
    file) go at the next checkpoint; only its own files and state.json stay."""
    import json
    from pathlib import Path
    from types import SimpleNamespace

    from baselines.train import _checkpoint

    ckpt = tmp_path / "checkpoints"
    ckpt.mkdir()
    for name in ("latest-1.zip", "latest-2.zip", "replay-2.npz", ".replay-3.npz.abc.tmp", "notes.txt"):
        (ckpt / name).write_text("x")
    (ckpt / "state.json").write_text(
        json.dumps({"env_steps": 2, "cycles": 2, "model": "latest-2.zip", "replay": "replay-2.npz"})
    )
    save = lambda path: Path(path).write_text("y")  # noqa: E731
    trainer = SimpleNamespace(
        cycles=3, env_steps=3, model=SimpleNamespace(save=save), replay=SimpleNamespace(save=save)
    )
    _checkpoint(tmp_path, trainer)
    assert sorted(p.name for p in ckpt.iterdir()) == ["latest-3.zip", "notes.txt", "replay-3.npz", "state.json"]
