"""The geometry learner's point feature: cached at collection, the constant control, its standardisation, health."""

import numpy as np
import pytest

pytest.importorskip("torch")
pytest.importorskip("stable_baselines3")

import torch as th  # noqa: E402

from baselines.branch_health import feature_health, sensitivity  # noqa: E402
from baselines.clouds import CloudPoser, run_settings  # noqa: E402
from baselines.configs import BUDGETS, TrainConfig  # noqa: E402
from baselines.cycle import CycleTrainer  # noqa: E402
from baselines.geometry_nets import POINT_FEATURE  # noqa: E402
from baselines.train import make_model, make_vec_env, observes_clouds, reward_function, training_env  # noqa: E402

pytestmark = pytest.mark.needs_meshes
HORIZON = 10
OBJECTS = ("cube", "dice")
CACHED = {"point_features": "cached", "goal_pose": "fixed", "encoder_bn_train": False, "critic_outputs": 1}


def _trainer(**changes):
    config = (
        BUDGETS["smoke"]
        .configs["oracle"]
        .replace(
            num_envs=2,
            rollouts_per_cycle=2,
            batch_per_object=8,
            replay_ratio=4.0,
            hidden=(32, 32),
            num_points=16,
            **changes,
        )
    )
    th.manual_seed(0)
    cloud = run_settings(config)
    env = make_vec_env("geometry", list(OBJECTS), config, seed=0, cloud=cloud, max_episode_steps=HORIZON)
    model = make_model("geometry", env, config, seed=0, cloud=cloud)
    nets = model.policy.pointnets()
    for net in nets[1:]:
        net.load_state_dict(nets[0].state_dict())  # one frozen encoder in the four networks
    poser = CloudPoser(OBJECTS, cloud, config.collision, model.device) if observes_clouds("geometry", config) else None
    return CycleTrainer(
        model, env, list(OBJECTS), config, reward_function(OBJECTS, training_env(config)), 0, poser, horizon=HORIZON
    )


def test_cached_features_are_stored_with_each_step_and_updates_run_no_pointnet():
    tr = _trainer(**CACHED)
    episodes, rows, _ = tr.collect()
    assert episodes["emb"].shape == (2, HORIZON + 1, 512)
    tr.replay.store(rows, episodes)
    tr.update_normalizer(episodes)
    calls = []
    for net in tr.model.policy.pointnets():
        net.register_forward_hook(lambda *_: calls.append(1))
    tr.learn()
    assert calls == [] and tr.updates > 0  # an update reads the stored features
    tr.env.close()


def test_a_stored_feature_is_the_encoder_of_the_observation_the_policy_sees():
    """What training acted on (the stored feature) equals what evaluation computes from the wrapper's clouds."""
    tr = _trainer(**CACHED)
    obs = tr.env.reset()
    stored = tr.encode(obs)
    norm = tr.model.normalizer.normalize
    with th.no_grad():
        acted = tr.model.actor(norm({**tr._tensors(obs), POINT_FEATURE: th.as_tensor(stored)}))
        evaluated = tr.model.actor(norm(tr._tensors(obs)))
    assert th.equal(acted, evaluated)
    tr.env.close()


def test_cached_needs_the_fixed_goal_pose_and_eval_mode_batch_norm():
    base = BUDGETS["smoke"].configs["oracle"]
    for changes in ({"goal_pose": "goal", "encoder_bn_train": False}, {"goal_pose": "fixed", "encoder_bn_train": True}):
        with pytest.raises(ValueError, match="point_features='cached'"):
            base.replace(point_features="cached", **changes).check(1)
    with pytest.raises(ValueError, match="point_features must be one of"):
        base.replace(point_features="cloudy").check(1)
    assert TrainConfig.from_dict(base.to_dict()).point_features == "encoder"  # older cards: the encoder's


def test_the_feature_standardisation_follows_the_collected_features():
    tr = _trainer(**CACHED, feature_norm=True)
    tr.cycle()
    mean, std = tr.model.feature_normalizer.stats(POINT_FEATURE)
    for features in tr.model.policy.feature_modules():
        assert np.allclose(features.feature_mean.numpy(), mean, atol=1e-5)
        assert np.allclose(features.feature_std.numpy(), std, rtol=1e-5)
    tr.env.close()


def test_the_constant_control_observes_no_clouds_and_has_no_pointnet():
    tr = _trainer(point_features="constant", critic_outputs=1, encoder_bn_train=False)
    assert "point_cloud" not in tr.env.observation_space.spaces and tr.poser is None
    assert tr.model.policy.pointnets() == []
    stats = tr.cycle()
    assert stats.health is None and np.isfinite(stats.actor_loss)
    tr.env.close()


def test_health_is_logged_each_cycle_and_a_dead_branch_reads_zero():
    tr = _trainer(**CACHED, feature_norm=True)
    health = tr.cycle().health
    assert set(health) == {"active_units", "between_object_var", "object_cosine", "cloud_sensitivity"}
    assert health["active_units"] > 0 and health["cloud_sensitivity"] > 0
    with th.no_grad():  # kill the point branch: no unit can fire
        tr.model.actor.features.points_fc.weight.zero_()
        tr.model.actor.features.points_fc.bias.fill_(-1.0)
    from baselines.branch_health import trainer_health

    episodes, rows, _ = tr.collect()
    dead = trainer_health(tr, episodes, rows)
    assert dead["active_units"] == 0 and dead["cloud_sensitivity"] == 0.0
    tr.env.close()


def test_feature_health_and_sensitivity_on_known_values():
    units = th.tensor([[1.0, 0.0, 0.0], [1.0, 0.0, 0.0], [0.0, 2.0, 0.0]])
    health = feature_health(units, np.array([0, 0, 1]))
    assert health["active_units"] == 2 and health["object_cosine"] == pytest.approx(0.0)
    assert health["between_object_var"] == pytest.approx(0.5)  # two means, (1,0,0) and (0,1,0)
    act = lambda x: x  # noqa: E731
    assert sensitivity(act, np.zeros((2, 2)), np.ones((2, 2)), np.full((2, 2), 2.0)) == pytest.approx(0.5)
