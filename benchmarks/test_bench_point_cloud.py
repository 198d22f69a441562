"""Point-cloud wrapper cost and multi-object reset cost.

Run: ``pytest benchmarks/test_bench_point_cloud.py --benchmark-only``. ``test_wrapper_step`` records the
fraction the wrapper adds to ``env.step`` in ``extra_info`` (paired timing on the same trajectory);
``test_multi_reset`` compares reset with object switching (round robin over 5 objects, all models warm)
against resets of one object. ``test_point_sets`` times the point sets of five objects from the asset cache:
``geometry`` = :func:`dexbench.geometry.point_set` (no MuJoCo scene), ``compiled_scene`` = compiling each
object's hand scene first, as the wrapper, the replay buffer and pre-training did before the geometry layer.
"""

import time

import numpy as np
import pytest

from dexbench import DexRotateEnv, DexRotateMultiEnv, PointCloudObservation, geometry, scene_cache
from dexbench.wrappers.point_cloud import PointCloudSettings

FIVE = ["cube", "mug", "bleach_cleanser", "dice", "knife"]


@pytest.mark.parametrize("name", ["cube", "bleach_cleanser"])
def test_wrapper_step(benchmark, name):
    plain = DexRotateEnv(name)
    wrapped = PointCloudObservation(DexRotateEnv(name))
    plain.reset(seed=0)
    wrapped.reset(seed=0)
    action = np.zeros(20)
    benchmark.pedantic(wrapped.step, args=(action,), rounds=300, iterations=1, warmup_rounds=10)
    obs = wrapped.step(action)[0]
    t0 = time.perf_counter()
    for _ in range(2000):
        wrapped.observation(obs)
    per_obs = (time.perf_counter() - t0) / 2000
    t0 = time.perf_counter()
    for _ in range(200):
        plain.step(action)
    per_step = (time.perf_counter() - t0) / 200
    benchmark.extra_info.update(
        {"wrapper_s_per_step": per_obs, "env_step_s": per_step, "added_fraction": per_obs / per_step}
    )
    print(
        f"\n{name}: wrapper {per_obs * 1e6:.1f} us per step, env.step {per_step * 1e3:.2f} ms "
        f"-> +{per_obs / per_step:.1%}"
    )


@pytest.mark.parametrize("switching", [True, False])
def test_multi_reset(benchmark, switching):
    env = DexRotateMultiEnv(FIVE, object_sampling="round_robin")
    for i in range(len(FIVE)):  # compile every model once
        env.reset(seed=0 if i == 0 else None)
    options = None if switching else {"object": "cube"}
    benchmark.pedantic(lambda: env.reset(options=options), rounds=40, iterations=1, warmup_rounds=2)


@pytest.mark.parametrize("route", ["geometry", "compiled_scene"])
def test_point_sets(benchmark, route):
    settings = PointCloudSettings()
    for name in FIVE:  # the assets are prepared and cached on disk
        geometry.load_geometry(name, "convex_hull")

    def point_sets():
        scene_cache.clear_cache()  # also clears the loaded geometries and point sets: a cold start from the disk cache
        for name in FIVE:
            if route == "compiled_scene":
                scene_cache.object_model(name, "convex_hull")
            geometry.point_set(name, settings, "convex_hull")

    benchmark.pedantic(point_sets, rounds=3, iterations=1, warmup_rounds=1)
