"""Batched vector env: step, reset and point-cloud cost beside single envs on the same objects.

Run: ``pytest benchmarks/test_bench_vector.py --benchmark-only`` (convex-hull collision, 8 training objects,
one sub-env per object; random actions). Each benchmark's ``extra_info`` has ``sub_env_steps_per_s`` (or
``ms_per_sub_env`` for resets); compare ``test_single_envs_step`` (8 single envs stepped in a loop, one per
object) with ``test_vector_step[T]``. The throughput table with resets, N = 2..128 and the Python share is
``python -m benchmarks.bench_vector_scaling``.
"""

import gymnasium as gym
import numpy as np
import pytest

import dexbench
from dexbench import TRAIN_OBJECTS
from dexbench.vector import BatchedPointCloudObservation, DexRotateVectorEnv

OBJECTS = list(TRAIN_OBJECTS[:8])
ROUNDS = 20


def random_actions(shape):
    rng = np.random.default_rng(0)
    return lambda: rng.uniform(-1, 1, shape)


def vector_env(nthread, clouds=False):
    env = DexRotateVectorEnv(
        len(OBJECTS), object_name=OBJECTS, collision="convex_hull", nthread=nthread, max_episode_steps=None
    )
    env = BatchedPointCloudObservation(env, num_points=128) if clouds else env
    env.reset(seed=0)
    return env


def test_single_envs_step(benchmark):
    envs = [gym.make(dexbench.env_id(name), collision="convex_hull", max_episode_steps=10**6) for name in OBJECTS]
    for k, env in enumerate(envs):
        env.reset(seed=k)
    sample = random_actions((20,))

    def step_all():
        for env in envs:
            env.step(sample())

    benchmark.pedantic(step_all, rounds=ROUNDS, iterations=1, warmup_rounds=2)
    benchmark.extra_info["sub_env_steps_per_s"] = len(envs) / benchmark.stats.stats.mean


@pytest.mark.parametrize("nthread", [1, 2])
def test_vector_step(benchmark, nthread):
    env = vector_env(nthread)
    sample = random_actions((len(OBJECTS), 20))
    benchmark.pedantic(lambda: env.step(sample()), rounds=ROUNDS, iterations=1, warmup_rounds=2)
    benchmark.extra_info["sub_env_steps_per_s"] = len(OBJECTS) / benchmark.stats.stats.mean
    env.close()


@pytest.mark.parametrize("nthread", [1, 2])
def test_vector_step_with_point_clouds(benchmark, nthread):
    env = vector_env(nthread, clouds=True)
    sample = random_actions((len(OBJECTS), 20))
    benchmark.pedantic(lambda: env.step(sample()), rounds=ROUNDS, iterations=1, warmup_rounds=2)
    benchmark.extra_info["sub_env_steps_per_s"] = len(OBJECTS) / benchmark.stats.stats.mean
    env.close()


@pytest.mark.parametrize("nthread", [1, 2])
def test_vector_reset(benchmark, nthread):
    env = vector_env(nthread)
    benchmark.pedantic(env.reset, rounds=5, iterations=1, warmup_rounds=1)
    benchmark.extra_info["ms_per_sub_env"] = 1e3 * benchmark.stats.stats.mean / len(OBJECTS)
    env.close()


def test_single_env_reset(benchmark):
    envs = [gym.make(dexbench.env_id(name), collision="convex_hull") for name in OBJECTS]

    def reset_all():
        for env in envs:
            env.reset()

    benchmark.pedantic(reset_all, rounds=5, iterations=1, warmup_rounds=1)
    benchmark.extra_info["ms_per_sub_env"] = 1e3 * benchmark.stats.stats.mean / len(envs)
