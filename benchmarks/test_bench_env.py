"""Env speed: step rate vs raw ``mj_step`` (Python overhead), ``gymnasium.make`` time, reset rate.

Run: ``pytest benchmarks/test_bench_env.py --benchmark-only`` (prepares the objects' CoACD assets first
if they are not cached). Each step benchmark records in ``extra_info`` the raw ``mj_step(nstep=20)`` rate
measured on the same trajectory and the overhead fraction ``1 - env_rate / (mj_step_rate / 20)``.
"""

import time

import gymnasium as gym
import mujoco
import numpy as np
import pytest

import dexbench
from dexbench.envs.hand_env import DexRotateEnv
from dexbench.scene_cache import clear_cache, object_model

#: ``f_cups`` is the object with the highest CoACD step cost in ``python -m benchmarks.bench_step_scan``. On a fresh
#: cache its CoACD decomposition alone takes minutes (83 pieces; ~160 s on 2 cores): CI's coacd tier prepares it
#: before this (bench) tier runs, in the same cache.
OBJECTS = ("cube", "bleach_cleanser", "f_cups")


def paired_step_times(env: DexRotateEnv, episodes: int = 4, steps: int = 100) -> tuple[float, float]:
    """Seconds per env.step and per raw mj_step(nstep=20) on the identical trajectory."""
    raw = mujoco.MjData(env.model)
    center, half = env.ctrl_center, env.ctrl_half_range
    rng = np.random.default_rng(0)
    t_env = t_raw = 0.0
    for episode in range(episodes):
        env.reset(seed=episode)
        mujoco.mj_copyData(raw, env.model, env.data)
        for _ in range(steps):
            a = rng.uniform(-1, 1, 20)
            t0 = time.perf_counter()
            env.step(a)
            t1 = time.perf_counter()
            raw.ctrl[:] = center + a * half
            mujoco.mj_step(env.model, raw, nstep=20)
            t2 = time.perf_counter()
            t_env += t1 - t0
            t_raw += t2 - t1
    n = episodes * steps
    return t_env / n, t_raw / n


@pytest.mark.parametrize("name", OBJECTS)
def test_step_rate_and_overhead(benchmark, name):
    env = DexRotateEnv(name)
    env.reset(seed=0)
    action = np.zeros(20)
    benchmark.pedantic(env.step, args=(action,), rounds=300, iterations=1, warmup_rounds=10)
    per_env, per_raw = paired_step_times(env)
    env_rate, mj_rate = 1.0 / per_env, 20.0 / per_raw
    overhead = 1.0 - env_rate / (mj_rate / 20.0)
    benchmark.extra_info.update(
        {
            "env_steps_per_s": env_rate,
            "mj_steps_per_s": mj_rate,
            "overhead_fraction": overhead,
            "hulls": env.object_model.asset_metadata["hull_count"],
        }
    )
    print(
        f"\n{name}: env {env_rate:.0f} steps/s, mj_step {mj_rate:.0f}/s (= {mj_rate / 20:.0f} env-steps/s), "
        f"overhead {overhead:.1%}"
    )


@pytest.mark.parametrize("name", ["bleach_cleanser"])
def test_make_time_prepared_object(benchmark, name):
    object_model(name)  # the asset is prepared and cached on disk

    def make():
        clear_cache()  # measure the compile from the on-disk cache, not the in-process one
        return gym.make(dexbench.env_id(name))

    benchmark.pedantic(make, rounds=5, iterations=1, warmup_rounds=1)


@pytest.mark.parametrize("name", ["cube", "bleach_cleanser"])
def test_reset_rate(benchmark, name):
    env = DexRotateEnv(name)
    seeds = iter(range(10**6))
    benchmark.pedantic(lambda: env.reset(seed=next(seeds)), rounds=30, iterations=1, warmup_rounds=2)
