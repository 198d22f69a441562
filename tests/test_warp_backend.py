"""The warp backend on Warp's CPU device (``pytest -m warp``): per-world meshes, agreement with ``cpu``, resets.

Few worlds and few steps: Warp's CPU device runs MuJoCo Warp's kernels one world after another (tens of ms per
substep), and the first run compiles MuJoCo Warp's kernels into Warp's kernel cache (minutes on two cores; a
warm cache loads them in seconds).
"""

from __future__ import annotations

import numpy as np
import pytest

pytest.importorskip("mujoco_warp")
pytest.importorskip("warp")

import gymnasium as gym  # noqa: E402
import mujoco  # noqa: E402

import dexbench  # noqa: E402, F401  (registers the ids)
from dexbench.backends.warp import warp_options  # noqa: E402
from dexbench.backends.warp.backend import BufferOverflow  # noqa: E402
from dexbench.backends.warp.model import GEOM_FIELDS, PIECE, _host_rows  # noqa: E402
from dexbench.envs import reset_stages as stages  # noqa: E402
from dexbench.layout import OBS_DIM, OBS_LAYOUT  # noqa: E402
from dexbench.rotations import quat_angle  # noqa: E402
from dexbench.vector.checker import check_vector_env  # noqa: E402
from dexbench.vector.env import DexHandVectorEnv  # noqa: E402

pytestmark = [pytest.mark.warp, pytest.mark.needs_meshes]

#: Object kinds: single convex hulls, and CoACD pieces padded to a common count (knife: 2 pieces, mug: 18).
KINDS = {
    "convex_hull": ("convex_hull", ["apple", "banana", "cube"]),
    "coacd": ("coacd", ["knife", "mug"]),
}
#: Control steps compared against the cpu backend, from the same states with the same actions.
K_STEPS = 5
#: Agreement after K_STEPS (0.2 s): object position (m), object orientation (rad), hand joints (rad). Measured on
#: Warp's CPU device: below 1e-6 m, 6e-6 rad and 4e-6 rad for both kinds; the bounds leave a 100x margin.
TOLERANCE = {"object_pos": 1e-4, "object_angle": 1e-3, "hand_qpos": 1e-3}


def _pair(kind: str) -> tuple[DexHandVectorEnv, DexHandVectorEnv]:
    collision, names = KINDS[kind]
    kwargs = {"num_envs": len(names), "object_name": names, "collision": collision, "reward_type": "dense"}
    return DexHandVectorEnv(**kwargs), DexHandVectorEnv(**kwargs, backend="warp")


@pytest.fixture(scope="module", params=list(KINDS))
def envs(request: pytest.FixtureRequest):
    """A cpu and a warp env of one object kind, both reset with seed 0."""
    cpu, warp = _pair(request.param)
    cpu_obs, _ = cpu.reset(seed=0)
    warp_obs, _ = warp.reset(seed=0)
    yield request.param, cpu, warp, cpu_obs, warp_obs
    cpu.close()
    warp.close()


def test_every_world_runs_its_own_mesh_and_mass(envs) -> None:
    """Per-world rows on the device equal each object's own scene (not world 0's), pads are absent."""
    _, _, warp, _, _ = envs
    backend = warp.backend
    device = {f: getattr(backend.m, f).numpy() for f in (*GEOM_FIELDS, "body_mass", "body_inertia")}
    world = backend.world
    for w, name in enumerate(warp.sub_env_objects):
        own = warp.get_model(w)
        body = own.body("object").id
        assert device["body_mass"][w, body] == pytest.approx(own.body_mass[body], rel=1e-6), name
        np.testing.assert_allclose(device["body_inertia"][w, body], own.body_inertia[body], rtol=1e-6)
        pieces = [g for g in range(own.ngeom) if own.geom(g).name.startswith("object:hull")]
        for k, geom in enumerate(world.piece_geoms.tolist()):
            if k >= len(pieces):
                assert device["geom_dataid"][w, geom] == -1, f"{name}: pad piece {k} present"
                continue
            src = own.geom(PIECE.format(k)).id
            np.testing.assert_allclose(device["geom_aabb"][w, geom], _host_rows(own, "geom_aabb")[src], rtol=1e-6)
            np.testing.assert_allclose(device["geom_size"][w, geom], own.geom_size[src], rtol=1e-6)
            np.testing.assert_allclose(device["geom_pos"][w, geom], own.geom_pos[src], atol=1e-7)
            mesh = int(device["geom_dataid"][w, geom])
            m = world.model
            verts = m.mesh_vert[m.mesh_vertadr[mesh] : m.mesh_vertadr[mesh] + m.mesh_vertnum[mesh]]
            j = own.geom_dataid[src]
            own_verts = own.mesh_vert[own.mesh_vertadr[j] : own.mesh_vertadr[j] + own.mesh_vertnum[j]]
            np.testing.assert_allclose(verts, own_verts, atol=1e-8, err_msg=f"{name}: piece {k} mesh")
    # the objects' collision bounds differ, so a world running world 0's mesh could not pass the loop above
    bounds = {name: tuple(np.round(world.mesh_bounds(name).ravel(), 6)) for name in world.names}
    assert len(set(bounds.values())) == len(bounds)


def test_resets_draw_the_cpu_backends_poses_and_do_not_penetrate(envs) -> None:
    """Same RNG order as cpu (same goals, near-same settled states); resting states are valid and separate."""
    _, cpu, warp, cpu_obs, warp_obs = envs
    np.testing.assert_array_equal(warp_obs["desired_goal"], cpu_obs["desired_goal"])
    # the settle steps ran on different engines (float32 MuJoCo Warp vs float64 MuJoCo): near, not equal
    for part, atol in (("hand_qpos", 2e-3), ("object_pos", 2e-3), ("object_quat", 5e-3), ("object_angvel", 0.05)):
        cols = getattr(OBS_LAYOUT, part).slice
        np.testing.assert_allclose(warp_obs["observation"][:, cols], cpu_obs["observation"][:, cols], atol=atol)
    cfg = warp.config
    for w in range(warp.num_envs):
        data = warp.get_data(w)
        sim = warp.backend._sims[warp.sub_env_objects[w]]
        assert np.isfinite(data.qpos).all() and np.isfinite(data.qvel).all()
        assert data.xipos[sim.indices.body, 2] >= cfg.drop_height
        assert np.linalg.norm(data.qpos[sim.indices.qpos][3:]) == pytest.approx(1.0, abs=1e-5)
        # resting contact: the cpu backend's acceptance rule (at most 0.8 of max_penetration after the settle)
        depth = stages.penetration_depth(data, sim.indices.geoms)
        assert depth <= stages.SETTLED_PENETRATION_SHARE * cfg.max_penetration, (warp.sub_env_objects[w], depth)


def test_trajectories_agree_with_cpu_from_the_same_states(envs) -> None:
    """K control steps from the cpu backend's reset states, with the same actions, stay within TOLERANCE."""
    kind, cpu, warp, _, _ = envs
    cpu.reset(seed=1)
    warp.reset(seed=1)
    for w in range(warp.num_envs):
        warp.backend.load_data(w, cpu.get_data(w))
    rng = np.random.default_rng(0)
    worst = dict.fromkeys(TOLERANCE, 0.0)
    for _ in range(K_STEPS):
        actions = rng.uniform(-0.3, 0.3, size=(cpu.num_envs, 20))
        a, *_ = cpu.step(actions)
        b, *_ = warp.step(actions)
        pos, hand = OBS_LAYOUT.object_pos.slice, OBS_LAYOUT.hand_qpos.slice
        oa, ob = a["observation"], b["observation"]
        angle = quat_angle(a["achieved_goal"], b["achieved_goal"])
        worst["object_pos"] = max(worst["object_pos"], float(np.abs(oa[:, pos] - ob[:, pos]).max()))
        worst["object_angle"] = max(worst["object_angle"], float(angle.max()))
        worst["hand_qpos"] = max(worst["hand_qpos"], float(np.abs(oa[:, hand] - ob[:, hand]).max()))
    print(f"\nagreement {kind} after {K_STEPS} steps: {worst}")
    for key, bound in TOLERANCE.items():
        assert worst[key] <= bound, (kind, key, worst[key])


def test_success_and_reward_agree_exactly_given_the_same_states(envs) -> None:
    """Rewards, success and infos come from the observation by the same host code on both backends."""
    _, cpu, warp, _, _ = envs
    obs, rewards, _, _, infos = warp.step(np.zeros((warp.num_envs, 20)))
    expected = cpu.compute_reward(obs["achieved_goal"], obs["desired_goal"])
    np.testing.assert_array_equal(rewards, expected)
    angle = quat_angle(obs["achieved_goal"], obs["desired_goal"])
    np.testing.assert_array_equal(infos["is_success"], cpu.task.success(angle, cpu.config))
    torch_obs = warp.backend.observe_torch()
    np.testing.assert_allclose(torch_obs["observation"].cpu().numpy(), obs["observation"], atol=1e-6)


def test_check_vector_env_passes() -> None:
    """The vector-env checker on the warp backend (short episodes and settles keep it quick)."""
    config = {"settle_steps": 2}
    env = DexHandVectorEnv(
        num_envs=2,
        objects=["apple", "cube"],
        collision="convex_hull",
        config=config,
        max_episode_steps=2,
        backend="warp",
    )
    try:
        check_vector_env(env, max_steps=4)
    finally:
        env.close()


def test_buffer_overflow_names_the_option_to_raise() -> None:
    """A contact buffer too small for the scene is an error naming nconmax, never dropped contacts."""
    with warp_options(nconmax=1):
        env = DexHandVectorEnv(num_envs=1, object_name="cube", collision="convex_hull", backend="warp")
    with pytest.raises(BufferOverflow, match="raise nconmax"):
        env.reset(seed=0)
    env.close()


def test_make_vec_train_split_steps_on_cpu() -> None:
    """``gymnasium.make_vec`` of the Train split with 64 worlds resets and steps on Warp's CPU device."""
    envs = gym.make_vec(
        "DexRotate-Train-v2",
        num_envs=64,
        vectorization_mode="vector_entry_point",
        backend="warp",
        collision="convex_hull",
        config={"settle_steps": 3},
    )
    try:
        obs, _ = envs.reset(seed=0)
        obs, rewards, *_ = envs.step(np.zeros((64, 20)))
        assert obs["observation"].shape == (64, OBS_DIM) and np.isfinite(obs["observation"]).all()
        names = set(envs.unwrapped.sub_env_objects)
        assert len(names) > 10 and envs.unwrapped.backend.world.names
        assert isinstance(envs.unwrapped.get_data(0), mujoco.MjData)
    finally:
        envs.close()


# ------------------------------------------------------------------------------- training on the device
def _trainer(backend: str, noise: bool, variant: str = "multitask"):
    """A smoke trainer of ``variant`` on 2 objects (episodes of 4 steps), its envs on ``backend``."""
    th = pytest.importorskip("torch")
    from baselines.clouds import CloudPoser, run_settings
    from baselines.configs import BUDGETS
    from baselines.cycle import CycleTrainer
    from baselines.train import make_model, make_vec_env, reward_function, training_env
    from dexbench.env_settings import EnvSettings

    th.manual_seed(0)
    config = (
        BUDGETS["smoke"].configs[variant].replace(num_envs=2, rollouts_per_cycle=2, total_env_steps=16, num_points=8)
    )
    if not noise:
        config = config.replace(action_noise=0.0, random_eps=0.0)
    objects, settings = ["cube", "apple"], EnvSettings(config={"settle_steps": 2})
    cloud = run_settings(config)
    env = make_vec_env(variant, objects, config, 0, cloud=cloud, env=settings, backend=backend, max_episode_steps=4)
    model = make_model(variant, env, config, seed=0, cloud=cloud)
    reward = reward_function(objects, training_env(config, env=settings))
    poser = CloudPoser(objects, cloud, config.collision, th.device("cpu")) if variant == "geometry" else None
    trainer = CycleTrainer(model, env, objects, config, reward, seed=0, poser=poser, horizon=4)
    return trainer, env


def test_device_collection_matches_the_vector_env_path() -> None:
    """Without noise, a pass collected on the device equals the pass through the vector env on the same backend."""
    host, host_env = _trainer("warp", noise=False)
    device, device_env = _trainer("warp", noise=False)
    device.collect_on_device()
    try:
        a, a_success = host._one_pass()
        b, b_success = device._one_pass()
        for key in ("obs", "ag", "g", "actions"):
            assert a[key].shape == b[key].shape, key
            np.testing.assert_allclose(a[key], b[key], atol=1e-4, err_msg=key)  # float32 controls: ulps apart
        assert np.array_equal(a_success, b_success)
    finally:
        host_env.close()
        device_env.close()


def test_training_cycles_collect_on_the_device() -> None:
    """Cycles of device collection fill the buffers and train; the trainer refuses a device path it cannot take."""
    trainer, env = _trainer("warp", noise=True)
    try:
        trainer.collect_on_device()
        before = [p.detach().clone() for p in trainer.model.actor.parameters()]
        stats = []
        trainer.run(16, stats.append)
        assert trainer.env_steps == 16 and len(stats) == 2 and trainer.replay.sizes.tolist() == [2, 2]
        assert any(
            not np.array_equal(b, p.detach()) for b, p in zip(before, trainer.model.actor.parameters(), strict=True)
        )
    finally:
        env.close()
    cpu, cpu_env = _trainer("cpu", noise=True)
    try:
        with pytest.raises(ValueError, match="a backend with device steps"):
            cpu.collect_on_device()
    finally:
        cpu_env.close()


def test_the_geometry_variant_collects_on_the_device_with_its_clouds() -> None:
    """The geometry variant's clouds are drawn and posed on the device; a cycle collects and trains."""
    trainer, env = _trainer("warp", noise=True, variant="geometry")
    try:
        trainer.collect_on_device()
        episodes, success = trainer._one_pass()
        assert episodes["obs"].shape == (2, 5, OBS_DIM) and episodes["actions"].shape == (2, 4, 20)
        assert np.isfinite(episodes["actions"]).all() and np.abs(episodes["actions"]).max() <= 1.0
        assert success.shape == (2,)
        trainer.run(8)
        assert trainer.env_steps == 8
    finally:
        env.close()


def test_the_leap_hand_runs_on_warp_as_on_cpu() -> None:
    """The LEAP hand's worlds: its 45-d observation, resets, and K steps from the cpu backend's states within
    TOLERANCE (the agreement is printed, as for the Shadow hand's kinds: ``pytest -m warp -s -k leap``)."""
    import os
    from pathlib import Path

    from dexbench.hands import get_hand
    from dexbench.layout import observation_layout

    if not (Path(os.environ.get("DEXBENCH_HAND_SOURCE", "")) / "leap_hand" / "right_hand.xml").is_file():
        pytest.skip("the LEAP hand's model: set DEXBENCH_HAND_SOURCE (<repo>/../shared/hands/mujoco_menagerie)")
    kwargs = {"num_envs": 2, "object_name": ["cube", "mug"], "collision": "convex_hull", "hand": "leap"}
    cpu, warp = DexHandVectorEnv(**kwargs), DexHandVectorEnv(**kwargs, backend="warp")
    a, _ = cpu.reset(seed=1)
    b, _ = warp.reset(seed=1)
    layout = observation_layout(get_hand("leap").joints)
    assert a["observation"].shape == b["observation"].shape == (2, layout[-1].stop)
    for w in range(warp.num_envs):
        warp.backend.load_data(w, cpu.get_data(w))
    rng = np.random.default_rng(0)
    for _ in range(K_STEPS):
        actions = rng.uniform(-0.3, 0.3, size=(2, 16))
        a, *_ = cpu.step(actions)
        b, *_ = warp.step(actions)
    pos, hand = layout.object_pos.slice, layout.hand_qpos.slice
    worst = {
        "object_pos": float(np.abs(a["observation"][:, pos] - b["observation"][:, pos]).max()),
        "object_angle": float(quat_angle(a["achieved_goal"], b["achieved_goal"]).max()),
        "hand_qpos": float(np.abs(a["observation"][:, hand] - b["observation"][:, hand]).max()),
    }
    print(f"\nagreement leap after {K_STEPS} steps: {worst}")
    assert worst["object_pos"] <= TOLERANCE["object_pos"]
    assert worst["object_angle"] <= TOLERANCE["object_angle"]
    assert worst["hand_qpos"] <= TOLERANCE["hand_qpos"]
    cpu.close()
    warp.close()
