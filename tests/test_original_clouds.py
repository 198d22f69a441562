"""The original's clouds (mesh vertices, its engine's normals, each cloud normalised on its own) and pre-training.

The ``paper`` preset trains, pre-trains and evaluates on these clouds; ``--clean`` keeps dexbench's surface clouds.
"""

import numpy as np
import pytest

from dexbench import DexRotateEnv, PointCloudObservation
from dexbench.geometry import PointCloudSettings, normalize_clouds, point_set
from dexbench.rotations import quat_to_mat

pytestmark = pytest.mark.needs_meshes

th = pytest.importorskip("torch")
ORIGINAL = PointCloudSettings(num_points=64, sampling="vertices", vertex_normals="original", normalization="cloud")


def _original_normalize(point_set):
    """``wrappers.py:27-33`` of the original, verbatim."""
    point_set = point_set - np.expand_dims(np.mean(point_set, axis=0), 0)
    dist = np.max(np.sqrt(np.sum(point_set**2, axis=1)), 0)
    return point_set / dist


def test_normalization_setting_is_validated_and_round_trips():
    assert PointCloudSettings().normalization == "object"
    assert PointCloudSettings.from_dict(ORIGINAL.to_dict()) == ORIGINAL
    assert ORIGINAL.per_cloud and not ORIGINAL.point_set_normalize
    assert not PointCloudSettings(normalize=False, normalization="cloud").per_cloud
    with pytest.raises(ValueError, match="normalization"):
        PointCloudSettings(normalization="sphere")


def test_each_cloud_is_normalised_on_its_own_as_the_original():
    env = PointCloudObservation(DexRotateEnv("mug", collision="convex_hull"), ORIGINAL)
    obs, _ = env.reset(seed=3)
    for _ in range(3):
        cur = obs["point_cloud"].astype(np.float64)
        goal = obs["goal_point_cloud"].astype(np.float64)
        np.testing.assert_allclose(cur[:, :3].mean(axis=0), 0.0, atol=1e-6)
        assert np.linalg.norm(cur[:, :3], axis=1).max() == pytest.approx(1.0, abs=1e-6)
        # The original normalises after posing: the same cloud up to rounding.
        pset = env.point_set()
        assert pset.scale == 1.0  # the point set is raw (body-frame metres)
        rel = quat_to_mat(obs["desired_goal"]) @ quat_to_mat(obs["achieved_goal"]).T
        np.testing.assert_allclose(goal[:, :3], cur[:, :3] @ rel.T, atol=1e-5)
        np.testing.assert_allclose(np.linalg.norm(cur[:, 3:], axis=1), 1.0, atol=1e-5)  # normals never scaled
        obs, *_ = env.step(np.zeros(20))
    raw = point_set("mug", ORIGINAL, "convex_hull").points[:64] @ quat_to_mat(obs["achieved_goal"]).T
    np.testing.assert_allclose(normalize_clouds(raw), _original_normalize(raw), atol=1e-12)


def test_batched_clouds_equal_the_single_wrappers_and_object_draws_can_be_shared():
    from dexbench.vector import BatchedPointCloudObservation, make_vec

    names = ["cube", "mug"]  # sub-envs: cube, cube, mug, mug
    vec = BatchedPointCloudObservation(
        make_vec(names, num_envs=4, vectorization="batched", collision="convex_hull"), ORIGINAL
    )
    obs, _ = vec.reset(seed=5)
    single = PointCloudObservation(DexRotateEnv("cube", collision="convex_hull"), ORIGINAL)
    one, _ = single.reset(seed=5)
    assert obs["point_cloud"][0].tobytes() == one["point_cloud"].tobytes()  # bit for bit, as with per-object
    assert not np.array_equal(obs["point_cloud"][0], obs["point_cloud"][1])  # own streams by default
    vec.close()

    env = make_vec(names, num_envs=4, vectorization="batched", collision="convex_hull")
    shared = BatchedPointCloudObservation(env, ORIGINAL, shared_object_draws=True)
    shared.reset(seed=5)
    for _ in range(3):
        states = [rng.bit_generator.state["state"] for rng in shared._rngs]
        assert states[0] == states[1] != states[2] == states[3]  # one stream per object, as the original's envs
        shared.step(np.zeros((4, 20)))
    shared.close()


def test_training_batches_use_per_cloud_normalisation_and_two_draws_per_transition():
    from baselines.clouds import CloudPoser, make_settings

    settings = make_settings(32, "original")
    assert settings == PointCloudSettings(
        num_points=32, sampling="vertices", vertex_normals="original", normalization="cloud"
    )
    poser = CloudPoser(["mug", "cube"], settings, "convex_hull", th.device("cpu"))
    body = poser.draw(np.array([0, 1, 0])).numpy().astype(np.float64)
    np.testing.assert_allclose(body[..., :3].mean(axis=1), 0.0, atol=1e-6)
    np.testing.assert_allclose(np.linalg.norm(body[..., :3], axis=-1).max(axis=1), 1.0, atol=1e-6)
    with pytest.raises(ValueError, match="clouds"):
        make_settings(32, "poisson")


def test_pretraining_balances_classes_and_replays_worker_streams():
    from baselines.pointnet import EncoderConfig, epoch_labels, epoch_streams

    config = EncoderConfig(samples_per_epoch=850)
    rng = np.random.default_rng(0)
    labels = epoch_labels(85, config, rng)
    assert np.bincount(labels, minlength=85).tolist() == [10] * 85  # index % 85 over a shuffled epoch
    assert not np.array_equal(labels, epoch_labels(85, config, rng))  # a new shuffle each epoch
    uniform = epoch_labels(85, EncoderConfig(samples_per_epoch=850, balanced_classes=False), rng)
    assert np.bincount(uniform, minlength=85).max() > 10
    assert epoch_streams(config, 7) is None
    first = [s.random(3) for s in epoch_streams(EncoderConfig(worker_streams=4), 7)]
    again = [s.random(3) for s in epoch_streams(EncoderConfig(worker_streams=4), 7)]
    assert len(first) == 4 and all(np.array_equal(a, first[0]) for a in first + again)  # same in every worker/epoch


@pytest.mark.parametrize(("before", "halved_at"), [(True, 4), (False, 5)])
def test_pretraining_scheduler_order(before, halved_at, tmp_path):
    from baselines.pointnet import EncoderConfig, pretrain

    config = EncoderConfig(
        epochs=6,
        samples_per_epoch=16,
        batch_size=8,
        num_points=8,
        eval_samples_per_object=2,
        scheduler_before_epoch=before,
    )
    th.set_num_threads(1)
    _, metrics = pretrain(["cube", "mug"], [], tmp_path, config, collision="convex_hull", log=lambda _: None)
    lrs = [row["lr"] for row in metrics["history"]]
    assert lrs.index(config.lr * 0.5) == halved_at and lrs[0] == config.lr


def test_an_encoder_of_other_clouds_is_refused(tmp_path):
    from baselines.configs import BUDGETS
    from baselines.pointnet import EncoderConfig, pretrain
    from baselines.train import load_encoder_into, make_model, make_vec_env

    config = BUDGETS["smoke"].configs["geometry"].replace(hidden=(16,), num_points=8)
    encoder_config = EncoderConfig(epochs=1, samples_per_epoch=4, batch_size=4, num_points=8, eval_samples_per_object=1)
    path, _ = pretrain(["cube"], [], tmp_path, encoder_config, collision="convex_hull", log=lambda _: None)
    from baselines.clouds import run_settings

    cloud = run_settings(config)  # surface clouds; the encoder saw the original's
    env = make_vec_env("geometry", ["cube"], config.replace(num_envs=1, rollouts_per_cycle=1), seed=0, cloud=cloud)
    try:
        model = make_model("geometry", env, config, cloud=cloud)
        with pytest.raises(ValueError, match="--clouds surface"):
            load_encoder_into(model, path, cloud)
    finally:
        env.close()


def test_a_geometry_run_on_the_originals_clouds_trains_and_evaluates_on_them(tmp_path):
    """Pre-train and train on the original's clouds; the policy card carries them into the evaluation."""
    import json

    from baselines.configs import BUDGETS
    from baselines.pointnet import EncoderConfig, pretrain
    from baselines.train import train
    from dexbench.cli import main

    th.set_num_threads(1)
    objects = ["cube", "mug"]
    encoder, _ = pretrain(
        objects,
        [],
        tmp_path / "encoder",
        EncoderConfig(epochs=1, samples_per_epoch=8, batch_size=4, num_points=8, eval_samples_per_object=1),
        collision="convex_hull",
        log=lambda _: None,
    )
    config = (
        BUDGETS["smoke"]
        .configs["geometry"]
        .replace(num_envs=2, rollouts_per_cycle=2, total_env_steps=400, num_points=8, hidden=(16,), clouds="original")
    )
    model = train(
        "geometry",
        tmp_path / "run",
        objects=objects,
        config=config,
        encoder=encoder,
        progress=False,
        log=lambda _: None,
    )
    card = json.loads((tmp_path / "run" / "dexbench_policy.json").read_text())
    assert card["point_cloud"]["normalization"] == "cloud" and card["point_cloud"]["sampling"] == "vertices"
    out = tmp_path / "result.json"
    assert (
        main(
            [
                "eval",
                "--policy",
                str(model.parent / "policy"),
                "--objects",
                "cube",
                "--episodes",
                "1",
                "--max-steps",
                "3",
                "--out",
                str(out),
                "--quiet",
            ]
        )
        == 0
    )  # fmt: skip (the weights-only checkpoint)
    result = json.loads(out.read_text())
    assert result["evaluation"]["point_cloud"] == card["point_cloud"]  # the card's clouds, normalisation included
