import gymnasium as gym
import mujoco
import numpy as np
import pytest
import trimesh

from dexbench import DexRotateEnv, DexRotateMultiEnv, PointCloudObservation, env_id
from dexbench.rotations import quat_to_mat
from dexbench.wrappers.point_cloud import PointCloudSettings

pytestmark = pytest.mark.needs_meshes


_quat_mat = quat_to_mat


def _kinematics(env):
    """A copy of the env's data with positions recomputed from qpos (after mj_step they lag a substep)."""
    d = mujoco.MjData(env.model)
    mujoco.mj_copyData(d, env.model, env.data)
    mujoco.mj_kinematics(env.model, d)
    return d


def _world_visual_mesh(env):
    """The object's visual mesh where MuJoCo puts it (independent of the wrapper's own transforms)."""
    m, d = env.model, _kinematics(env)
    g = m.geom("object:visual").id
    mesh_id = m.geom_dataid[g]
    v0, nv = m.mesh_vertadr[mesh_id], m.mesh_vertnum[mesh_id]
    f0, nf = m.mesh_faceadr[mesh_id], m.mesh_facenum[mesh_id]
    verts = m.mesh_vert[v0 : v0 + nv] @ d.geom_xmat[g].reshape(3, 3).T + d.geom_xpos[g]
    return trimesh.Trimesh(verts, m.mesh_face[f0 : f0 + nf], process=False)


def _world_points(wrapper, cloud):
    """Undo normalisation and add the object's position: world coordinates of the current cloud."""
    base = wrapper.unwrapped
    pset = wrapper.point_set()
    d = _kinematics(base)
    body = base.object_indices.body
    rot = _quat_mat(d.xquat[body])
    return cloud[:, :3] * pset.scale + rot @ pset.center + d.xipos[body]


def test_spaces_dtypes_and_space_not_mutated():
    env = gym.make(env_id("cube"), collision="convex_hull")
    before = env.observation_space
    wrapped = PointCloudObservation(env)
    assert env.observation_space is before and "point_cloud" not in before.spaces
    space = wrapped.observation_space
    assert space["point_cloud"].shape == (128, 6) and space["point_cloud"].dtype == np.float32
    assert space["goal_point_cloud"].shape == (128, 6)
    obs, _ = wrapped.reset(seed=0)
    assert space.contains(obs)
    small = PointCloudObservation(
        gym.make(env_id("cube"), collision="convex_hull"),
        PointCloudSettings(num_points=16, normals=False),
        goal_cloud=False,
    )
    obs, _ = small.reset(seed=0)
    assert obs["point_cloud"].shape == (16, 3) and "goal_point_cloud" not in obs
    with pytest.raises(ValueError, match="sampling"):
        PointCloudObservation(env, sampling="poisson")
    with pytest.raises(ValueError, match="twice"):
        PointCloudObservation(wrapped)
    assert wrapped.spec.additional_wrappers[-1].kwargs["settings"]["num_points"] == 128  # serialisable spec
    assert wrapped.spec.to_json()


@pytest.mark.parametrize(
    ("name", "sampling"), [("bleach_cleanser", "surface"), ("knife", "surface"), ("mug", "vertices")]
)
def test_points_lie_on_the_posed_mesh_with_consistent_normals(name, sampling):
    env = PointCloudObservation(DexRotateEnv(name, collision="convex_hull"), sampling=sampling)
    obs, _ = env.reset(seed=1)
    for _ in range(3):
        obs, *_ = env.step(env.action_space.sample())
    cloud = obs["point_cloud"].astype(np.float64)
    assert np.abs(cloud[:, :3]).max() <= 1.0 + 1e-5  # normalised into the unit sphere
    np.testing.assert_allclose(np.linalg.norm(cloud[:, 3:], axis=1), 1.0, atol=1e-5)
    mesh = _world_visual_mesh(env.unwrapped)
    points = _world_points(env, cloud)
    closest, dist, tri = trimesh.proximity.closest_point(mesh, points)
    assert dist.max() < 2e-5, f"max distance to the surface {dist.max():.2e} m"
    if sampling == "surface":
        agreement = np.sum(cloud[:, 3:] * mesh.face_normals[tri], axis=1)
        assert np.median(agreement) > 0.99


def test_goal_cloud_is_current_cloud_rotated_by_relative_rotation():
    env = PointCloudObservation(DexRotateEnv("power_drill", collision="convex_hull"))
    obs, _ = env.reset(seed=2)
    obs, *_ = env.step(env.action_space.sample())
    rel = _quat_mat(obs["desired_goal"]) @ _quat_mat(obs["achieved_goal"]).T
    cur, goal = obs["point_cloud"].astype(np.float64), obs["goal_point_cloud"].astype(np.float64)
    np.testing.assert_allclose(cur[:, :3] @ rel.T, goal[:, :3], atol=1e-5)
    np.testing.assert_allclose(cur[:, 3:] @ rel.T, goal[:, 3:], atol=1e-5)


@pytest.mark.parametrize("per_cloud", [False, True], ids=["object", "cloud"])
def test_fixed_goal_pose_shows_the_draw_in_the_body_frame_and_batches_bit_for_bit(per_cloud):
    """``goal_pose="fixed"``: the goal cloud is the current one rotated back by the object's orientation, for any goal;
    the batched wrapper gives the single wrapper's clouds."""
    from dexbench.vector import BatchedPointCloudObservation, DexRotateVectorEnv

    settings = PointCloudSettings(num_points=32, goal_pose="fixed", normalization="cloud" if per_cloud else "object")
    env = PointCloudObservation(DexRotateEnv("power_drill", collision="convex_hull"), settings)
    obs, _ = env.reset(seed=2)
    obs, *_ = env.step(env.action_space.sample())
    back = _quat_mat(obs["achieved_goal"]).T
    cur, goal = obs["point_cloud"].astype(np.float64), obs["goal_point_cloud"].astype(np.float64)
    np.testing.assert_allclose(cur[:, :3] @ back.T, goal[:, :3], atol=1e-5)
    np.testing.assert_allclose(cur[:, 3:] @ back.T, goal[:, 3:], atol=1e-5)
    venv = BatchedPointCloudObservation(
        DexRotateVectorEnv(1, object_name="power_drill", collision="convex_hull"), settings
    )
    single, _ = env.reset(seed=5)
    batched, _ = venv.reset(seed=5)
    for key in ("point_cloud", "goal_point_cloud"):
        assert batched[key][0].tobytes() == single[key].tobytes(), key
    venv.close()
    env.close()


def test_seeded_draws_and_resampling_every_step():
    def clouds(seed):
        env = PointCloudObservation(DexRotateEnv("cube", collision="convex_hull"))
        obs, _ = env.reset(seed=seed)
        out = [obs["point_cloud"]]
        for _ in range(3):
            out.append(env.step(np.zeros(20))[0]["point_cloud"])
        return np.stack(out)

    a, b, c = clouds(0), clouds(0), clouds(1)
    assert a.tobytes() == b.tobytes() and a.tobytes() != c.tobytes()
    assert not np.array_equal(a[1], a[2])  # re-sampled each step
    # The wrapper leaves the env's own trajectory untouched.
    plain = DexRotateEnv("cube", collision="convex_hull")
    wrapped = PointCloudObservation(DexRotateEnv("cube", collision="convex_hull"))
    assert plain.reset(seed=4)[0]["observation"].tobytes() == wrapped.reset(seed=4)[0]["observation"].tobytes()


def test_multi_object_env_switches_pool():
    env = PointCloudObservation(
        DexRotateMultiEnv(["cube", "knife"], collision="convex_hull", object_sampling="round_robin")
    )
    for i in range(2):
        obs, info = env.reset(seed=0 if i == 0 else None)
        mesh = _world_visual_mesh(env.unwrapped)
        dist = trimesh.proximity.closest_point(mesh, _world_points(env, obs["point_cloud"].astype(float)))[1]
        assert dist.max() < 2e-5, info["object"]
    assert len(env.point_set("cube").points) != len(env.point_set("knife").points) or not np.array_equal(
        env.point_set("cube").points, env.point_set("knife").points
    )


def test_her_replay_buffer_round_trip():
    from stable_baselines3.common.vec_env import DummyVecEnv
    from stable_baselines3.her import HerReplayBuffer

    def make():
        return PointCloudObservation(
            gym.make(env_id("cube"), collision="convex_hull", max_episode_steps=6), num_points=32
        )

    vec = DummyVecEnv([make])
    buf = HerReplayBuffer(
        500, vec.observation_space, vec.action_space, env=vec, n_sampled_goal=4, goal_selection_strategy="future"
    )
    vec.seed(0)
    np.random.seed(0)  # SB3's buffer samples with numpy's global generator
    rng = np.random.default_rng(0)
    obs = vec.reset()
    for _ in range(12):  # two whole episodes
        action = rng.uniform(-1, 1, (1, 20)).astype(np.float32)
        next_obs, reward, done, infos = vec.step(action)
        stored = {k: v.copy() for k, v in next_obs.items()}
        if done[0]:  # as SB3's off-policy loop stores it: the episode's last state, not the next reset's
            for k, v in infos[0]["terminal_observation"].items():
                stored[k][0] = v
        buf.add(obs, stored, action, reward, done, infos)
        obs = next_obs
    batch = buf.sample(64)
    assert batch.observations["point_cloud"].shape == (64, 32, 6)
    assert batch.next_observations["goal_point_cloud"].shape == (64, 32, 6)
    expected = vec.env_method(
        "compute_reward",
        batch.next_observations["achieved_goal"].numpy(),
        batch.observations["desired_goal"].numpy(),
        None,
    )[0]
    np.testing.assert_allclose(batch.rewards.numpy().ravel(), expected)


def test_vertices_are_mujocos_compiled_vertices():
    env = PointCloudObservation(DexRotateEnv("mug", collision="convex_hull"), sampling="vertices")
    m = env.unwrapped.model
    mesh_id = m.geom_dataid[m.geom("object:visual").id]
    pset = env.point_set()
    assert len(pset.points) == m.mesh_vertnum[mesh_id] == 1912  # not the STL's 11,472 triangle corners
    np.testing.assert_allclose(np.linalg.norm(pset.normals, axis=1), 1.0, atol=1e-9)


def test_pools_need_no_compiled_scene(tmp_path):
    import json
    import os
    import subprocess
    import sys
    from pathlib import Path

    code = (
        "import json, sys\n"
        "from dexbench.geometry import load_geometry, point_set\n"
        "from dexbench.wrappers.point_cloud import PointCloudSettings\n"
        "g = load_geometry('cube', 'convex_hull')\n"
        "p = point_set('cube', PointCloudSettings(), 'convex_hull')\n"
        "print(json.dumps([len(p.points), g.mass, 'dexbench.scene' in sys.modules,\n"
        "                  'dexbench.scene_cache' in sys.modules]))"
    )
    repo = Path(__file__).resolve().parents[1]
    out = subprocess.run(
        [sys.executable, "-c", code],
        capture_output=True,
        text=True,
        check=True,
        env=dict(os.environ, PYTHONPATH=str(repo)),
    )
    points, mass, scene_loaded, models_loaded = json.loads(out.stdout.strip().splitlines()[-1])
    assert points == 16384 and mass > 0
    assert not scene_loaded and not models_loaded


def test_point_cloud_settings_contract():
    default = PointCloudSettings()
    assert (default.num_points, default.sampling, default.normalize, default.normals) == (128, "surface", True, True)
    assert default.channels == 6 and PointCloudSettings(normals=False).channels == 3
    assert PointCloudSettings.from_dict(default.to_dict()) == default
    assert PointCloudSettings.from_dict({"num_points": 16}).num_points == 16
    for bad, err in [
        ({"num_points": 0}, ValueError),
        ({"num_points": 2**40}, ValueError),
        ({"num_points": 2.5}, TypeError),
        ({"goal_pose": "sideways"}, ValueError),
        ({"num_points": True}, TypeError),
        ({"sampling": "poisson"}, ValueError),
        ({"normals": "yes"}, TypeError),
        ({"channels": 6}, TypeError),
    ]:
        with pytest.raises(err, match="PointCloudSettings"):
            PointCloudSettings.from_dict(bad)
    env = PointCloudObservation(DexRotateEnv("cube", collision="convex_hull"), {"num_points": 8, "normals": False})
    assert env.settings == PointCloudSettings(num_points=8, normals=False)
    assert env.observation_space["point_cloud"].shape == (8, env.settings.channels)


# ------------------------------------------------------------------- vertex normals: the original engine's rule
_NORMALS_RESULT = (
    __import__("pathlib").Path(__file__).resolve().parents[1]
    / "benchmarks"
    / "fidelity"
    / "results"
    / "vertex_normals.json"
)


def _angles_deg(a, b):
    a = a / np.linalg.norm(a, axis=1, keepdims=True)
    b = b / np.linalg.norm(b, axis=1, keepdims=True)
    return np.degrees(np.arccos(np.clip(np.einsum("ij,ij->i", a, b), -1.0, 1.0)))


def test_vertex_normals_setting_is_validated():
    assert PointCloudSettings(sampling="vertices", vertex_normals="original").vertex_normals == "original"
    assert PointCloudSettings().to_dict()["vertex_normals"] == "compiled"
    with pytest.raises(ValueError, match="vertex_normals"):
        PointCloudSettings(sampling="vertices", vertex_normals="mujoco2")
    with pytest.raises(ValueError, match="sampling='vertices'"):
        PointCloudSettings(sampling="surface", vertex_normals="original")


@pytest.mark.parametrize("name", ["flute", "knife", "toothbrush", "wristwatch", "mug", "cube"])
def test_original_vertex_normals_are_mujoco_2s(name):
    """The rule's normals at vertices sampled from mujoco 2.3.7's (``benchmarks/fidelity/vertex_normals.py``)."""
    import json

    from dexbench.geometry import load_geometry, mesh_vertices, original_vertex_normals
    from dexbench_assets.original_normals import normals_on

    row = json.loads(_NORMALS_RESULT.read_text())["result"]["objects"][name]
    geometry = load_geometry(name, "convex_hull")
    vertices, compiled = mesh_vertices(geometry)
    sample = np.asarray(row["sample"]["vertices"])
    engine = np.asarray(row["sample"]["engine_normals"])
    ours = normals_on(sample, vertices, original_vertex_normals(geometry))
    assert np.mean(_angles_deg(ours, engine) < 1.0) >= 31 / 32
    if row["compiled"]["share_off"] > 0.5:  # MuJoCo 4's own normals are far off for these (the doc's figure)
        assert np.mean(_angles_deg(normals_on(sample, vertices, compiled), engine) > 10.0) > 0.3


def test_original_normals_point_set():
    """sampling='vertices' with vertex_normals='original': the same points, the original's normals."""
    from dexbench.geometry import point_set

    compiled = point_set("flute", PointCloudSettings(sampling="vertices"), collision="convex_hull")
    original = point_set(
        "flute", PointCloudSettings(sampling="vertices", vertex_normals="original"), collision="convex_hull"
    )
    assert np.array_equal(compiled.points, original.points)
    assert np.linalg.norm(original.normals, axis=1) == pytest.approx(1.0)
    assert np.mean(_angles_deg(compiled.normals, original.normals) > 10.0) > 0.5


def test_make_normal_drops_creases():
    """A cube's corners: faces far from the corner normal are dropped, leaving one face's axis or (0, 0, 1)."""
    from dexbench_assets.original_normals import make_normal

    box = trimesh.creation.box()
    normals = make_normal(box.vertices, box.faces)
    assert np.allclose(np.sort(np.abs(normals), axis=1), [0.0, 0.0, 1.0])  # axis-aligned: creases removed
    smooth = make_normal(box.vertices, box.faces, crease_cosine=None)
    assert (np.einsum("ij,ij->i", smooth, box.vertices) > 0).all()  # outward, kept without the crease rule
