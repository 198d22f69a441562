"""Batched vector env throughput vs one ``DexRotateEnv`` in a loop over the same objects, in one run.

Run: ``python -m benchmarks.bench_vector_scaling`` (defaults: the ``Train`` objects of ``DexRotate-Train-v*`` with
convex-hull collision, N = 2, 8, 32, 128, T = 1, 2, one 100-step episode per configuration, 5 repeats of the whole
measurement (the table gives medians and ranges), random actions
uniform in [-1, 1]). Prints a table; ``--out`` also writes it as JSON.

Same work. Step cost differs up to 3x between objects and with the state an episode reaches, so every
figure compares identical simulations: sub-env ``i`` runs object ``k = i mod K`` of the split, seeded ``k``,
with the random actions of ``default_rng(k)``, exactly as its baseline (one ``gymnasium.make`` env of object
``k``, seeded ``k``, the same actions), so it computes the same trajectory bit for bit (checked: the table says
``same work: yes`` only if every sub-env's last observation equals its baseline's). The baseline is measured
once per object before and once after the vector runs and averaged, so load drift on a shared machine cancels.

Columns:

- ``steps/s``: sub-env steps per second including resets (one reset of every sub-env per episode);
- ``x one``: over the baseline on the same objects (wall time); ``cpu x``: the same on process CPU time
  (user + system, all threads): other processes' load does not inflate it, so for T=1 it is the figure that
  holds on a busy machine, and for T>1 it shows the cost of threading;
- ``x loop``: over the configuration's N single envs stepped in turn (``SyncVectorEnv``'s loop: the same work
  and the same interleaving of objects, hence the same cache misses), wall time;
- ``reset ms``: wall time of the batched reset per sub-env;
- ``python``: at T=1, the main thread's CPU time in ``step`` outside ``Batch.step`` over the time inside it
  (``mujoco.batch.Batch.step`` is timed by a wrapper this script installs);
- ``clouds``: with ``BatchedPointCloudObservation`` (128 points), step CPU time over the plain config's - 1;
- ``RSS MB``: resident set growth while building and first resetting the vector env.
"""

from __future__ import annotations

import argparse
import os
import threading
import time
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import gymnasium as gym
import mujoco.batch
import numpy as np

import dexbench
from benchmarks import envelope
from dexbench.objects import objects_of
from dexbench.scene_cache import object_model
from dexbench.vector import BatchedPointCloudObservation, DexRotateVectorEnv


@dataclass
class Timing:
    """Accumulated wall and CPU seconds of steps and resets."""

    step_s: float = 0.0
    step_cpu_s: float = 0.0
    reset_s: float = 0.0
    reset_cpu_s: float = 0.0
    steps: int = 0
    resets: int = 0
    extra: dict[str, float] = field(default_factory=dict)

    def per_step(self, cpu: bool = False) -> float:
        """Seconds per (sub-)env step including its share of resets."""
        step = self.step_cpu_s if cpu else self.step_s
        reset = self.reset_cpu_s if cpu else self.reset_s
        return step / self.steps + reset / self.steps


class BatchStepTimer:
    """Main-thread CPU time inside ``mujoco.batch.Batch.step`` (installed on the class for this script)."""

    def __init__(self) -> None:
        self.seconds = 0.0
        self._main = threading.get_ident()

    def install(self) -> None:
        original, timer = mujoco.batch.Batch.step, self

        def timed(batch: Any, *args: Any, **kwargs: Any) -> None:
            if threading.get_ident() != timer._main:
                return original(batch, *args, **kwargs)
            start = time.thread_time()
            try:
                original(batch, *args, **kwargs)
            finally:
                timer.seconds += time.thread_time() - start

        mujoco.batch.Batch.step = timed


def rss_mb() -> float:
    """Resident set size of this process (MB)."""
    with open("/proc/self/status") as status:
        for line in status:
            if line.startswith("VmRSS:"):
                return int(line.split()[1]) / 1024.0
    return float("nan")


def episode_actions(k: int, args: argparse.Namespace) -> np.ndarray:
    """Object ``k``'s random actions (episodes, steps, 20), uniform in [-1, 1] from ``default_rng(k)``."""
    return np.random.default_rng(k).uniform(-1.0, 1.0, (args.episodes, args.episode_steps, 20))


def run_episodes(env: Any, actions: np.ndarray, timer: BatchStepTimer) -> tuple[Timing, np.ndarray]:
    """Per episode: a timed reset, then the timed steps of ``actions[episode]``; returns the last observation."""
    out = Timing()
    obs: Any = None
    for episode in actions:
        wall, cpu = time.perf_counter(), time.process_time()
        env.reset()
        out.reset_s += time.perf_counter() - wall
        out.reset_cpu_s += time.process_time() - cpu
        out.resets += 1
        inside, main = timer.seconds, time.thread_time()
        wall, cpu = time.perf_counter(), time.process_time()
        for a in episode:
            obs = env.step(a)[0]
        out.step_s += time.perf_counter() - wall
        out.step_cpu_s += time.process_time() - cpu
        out.extra["main_cpu_s"] = out.extra.get("main_cpu_s", 0.0) + time.thread_time() - main
        out.extra["batch_cpu_s"] = out.extra.get("batch_cpu_s", 0.0) + timer.seconds - inside
        out.steps += len(episode)
    return out, obs["observation"]


def baseline(
    names: list[str], args: argparse.Namespace, timer: BatchStepTimer, first_seed: int = 0
) -> dict[str, tuple[Timing, np.ndarray]]:
    """Per object ``k``: one ``gymnasium.make`` env seeded ``first_seed + k``, its episodes; timing, last obs."""
    out = {}
    for k, name in enumerate(names, first_seed):
        env = gym.make(dexbench.env_id(name), collision=args.collision)
        env.reset(seed=k)
        out[name] = run_episodes(env, episode_actions(k, args), timer)
        env.close()
    return out


class EnvLoop:
    """N ``gymnasium.make`` envs stepped in turn (what ``SyncVectorEnv`` does), with ``run_episodes``' interface."""

    def __init__(self, names: list[str], seeds: list[int], collision: str) -> None:
        self.envs = [gym.make(dexbench.env_id(name), collision=collision) for name in names]
        for env, seed in zip(self.envs, seeds, strict=True):
            env.reset(seed=seed)

    def reset(self) -> None:
        """Reset every env (continuing its RNG)."""
        for env in self.envs:
            env.reset()

    def step(self, actions: np.ndarray) -> tuple[dict[str, np.ndarray]]:
        """Step env i with ``actions[i]``; the stacked observations."""
        obs = [env.step(a)[0]["observation"] for env, a in zip(self.envs, actions, strict=True)]
        return ({"observation": np.stack(obs)},)

    def close(self) -> None:
        """Close every env."""
        for env in self.envs:
            env.close()


def sub_env_work(names: list[str], args: argparse.Namespace) -> tuple[list[int], np.ndarray]:
    """Each sub-env's baseline seed (its object's index ``k``) and the stacked actions (episodes, steps, N, 20)."""
    k = [i % len(set(names)) for i in range(len(names))]
    per_object = {j: episode_actions(j, args) for j in set(k)}
    return k, np.stack([per_object[j] for j in k], axis=2)


def loop_run(names: list[str], args: argparse.Namespace, timer: BatchStepTimer) -> tuple[Timing, np.ndarray]:
    """The N single envs of a configuration stepped in turn, on the same objects, seeds and actions."""
    k, actions = sub_env_work(names, args)
    loop = EnvLoop(names, k, args.collision)
    timing, last = run_episodes(loop, actions, timer)
    loop.close()
    return timing, last


def vector_run(
    names: list[str], nthread: int, clouds: bool, args: argparse.Namespace, timer: BatchStepTimer
) -> tuple[Timing, float, np.ndarray]:
    """One vector configuration: sub-env i runs its baseline's object, seed and actions; timing, RSS, last obs."""
    k, actions = sub_env_work(names, args)
    before = rss_mb()
    env: Any = DexRotateVectorEnv(
        len(names), object_name=names, collision=args.collision, nthread=nthread, max_episode_steps=None
    )
    if clouds:
        env = BatchedPointCloudObservation(env, num_points=128)
    env.reset(seed=k)
    grown = rss_mb() - before
    timing, last = run_episodes(env, actions, timer)
    env.close()
    return timing, grown, last


def row(label: str, n: int, t: int, timing: Timing, base: list[Timing], rss: float) -> dict[str, Any]:
    """One table row: rates, ratios to the matched baseline, Python share."""
    base_wall = float(np.mean([b.per_step() for b in base]))
    base_cpu = float(np.mean([b.per_step(cpu=True) for b in base]))
    wall, cpu = timing.per_step() / n, timing.per_step(cpu=True) / n
    inside = timing.extra.get("batch_cpu_s", 0.0)
    python = (timing.extra["main_cpu_s"] - inside) / inside if t == 1 and inside else None
    return {
        "config": label,
        "num_envs": n,
        "nthread": t,
        "env_steps_per_s": 1 / wall,
        "x_baseline": base_wall / wall,
        "cpu_x_baseline": base_cpu / cpu,
        "baseline_steps_per_s": 1 / base_wall,
        "reset_ms_per_sub_env": 1e3 * timing.reset_s / timing.resets / n,
        "python_share": python,
        "step_cpu_s_per_sub_env_step": timing.step_cpu_s / timing.steps / n,
        "rss_mb": rss,
    }


def measure(args: argparse.Namespace) -> list[dict[str, Any]]:
    """Baseline per object (before and after), every vector configuration in between."""
    timer = BatchStepTimer()
    timer.install()
    split = objects_of(args.id.lower() if args.id in ("Train", "Test", "All") else [args.id])
    needed = list(split[: max(args.num_envs)])
    for name in needed:
        object_model(name, args.collision)  # compile first: compiling is not what is measured
    first = baseline(needed, args, timer)
    runs, loops = [], {}
    for n in args.num_envs:
        names = [split[i % len(split)] for i in range(n)]
        loops[n] = loop_run(names, args, timer)[0]
        for t in args.threads:
            for clouds in (False, True) if n == 32 else (False,):
                timing, rss, last = vector_run(names, t, clouds, args, timer)
                same = all(np.array_equal(last[i], first[name][1]) for i, name in enumerate(names))
                runs.append((f"N={n} T={t}" + (" +clouds" if clouds else ""), n, t, names, timing, rss, same))
    second = baseline(needed, args, timer)
    one_env = 1 / np.mean([first[o][0].per_step() for o in needed])
    rows = [
        {
            "config": "one env (mean of the objects)",
            "num_envs": 1,
            "nthread": 1,
            "env_steps_per_s": one_env,
            "python_share": None,
        }
    ]
    for label, n, t, names, timing, rss, same in runs:
        base = [first[o][0] for o in names] + [second[o][0] for o in names]
        loop_x = loops[n].per_step() / (timing.per_step() / n) / n
        rows.append({**row(label, n, t, timing, base, rss), "same_work": same, "x_env_loop": loop_x})
    plain = {r["config"]: r for r in rows}
    for r in rows:
        if r["config"].endswith("+clouds"):
            ref = plain[r["config"].replace(" +clouds", "")]
            r["cloud_cost_cpu"] = r["step_cpu_s_per_sub_env_step"] / ref["step_cpu_s_per_sub_env_step"] - 1
    return rows


#: Row fields summarised over repeats (median, with the min-max range for the ratios).
RATIOS = ("x_baseline", "cpu_x_baseline", "x_env_loop", "cloud_cost_cpu")


def summarise(repeats: list[list[dict[str, Any]]]) -> list[dict[str, Any]]:
    """Per configuration: the median of every numeric field over the repeats, ``<field>_range`` for the ratios."""
    out = []
    for rows in zip(*repeats, strict=True):
        merged: dict[str, Any] = dict(rows[0])
        for key, value in rows[0].items():
            if isinstance(value, float):
                values = [r[key] for r in rows]
                merged[key] = float(np.median(values))
                if key in RATIOS:
                    merged[f"{key}_range"] = (min(values), max(values))
        if "rss_mb" in merged:  # later repeats reuse the compiled models: the first says what a build adds
            merged["rss_mb"] = rows[0]["rss_mb"]
        merged["same_work"] = all(r.get("same_work", True) for r in rows)
        out.append(merged)
    return out


def print_table(rows: list[dict[str, Any]]) -> None:
    """The rows as a fixed-width table."""
    print(
        f"{'config':30} {'steps/s':>8} {'x one':>6} {'cpu x':>6} {'x loop':>6} {'reset ms':>8} {'python':>7}"
        f" {'clouds':>7}"
        f" {'RSS MB':>7} {'same work':>9}"
    )
    for r in rows:
        if "x_baseline" not in r:
            print(f"{r['config']:30} {r['env_steps_per_s']:8.0f}")
            continue
        py = f"{r['python_share']:.1%}" if r["python_share"] is not None else "-"
        cloud = f"{r['cloud_cost_cpu']:.1%}" if "cloud_cost_cpu" in r else "-"
        print(
            f"{r['config']:30} {r['env_steps_per_s']:8.0f} {r['x_baseline']:6.2f} {r['cpu_x_baseline']:6.2f}"
            f" {r['x_env_loop']:6.2f} {r['reset_ms_per_sub_env']:8.2f} {py:>7} {cloud:>7} {r['rss_mb']:7.1f}"
            f" {'yes' if r['same_work'] else 'NO':>9}"
        )


def main(argv: list[str] | None = None) -> int:
    """Parse arguments, measure, print the table (and the JSON with ``--out``)."""
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--id", default="Train", help="Train/Test/All or one object name (default Train)")
    parser.add_argument("--collision", default="convex_hull", choices=["convex_hull", "coacd"])
    parser.add_argument("--num-envs", type=int, nargs="+", default=[2, 8, 32, 128])
    parser.add_argument("--threads", type=int, nargs="+", default=[1, 2])
    parser.add_argument("--episodes", type=int, default=1, help="episodes per configuration and object")
    parser.add_argument("--repeats", type=int, default=5, help="whole measurements; the table gives medians")
    parser.add_argument("--episode-steps", type=int, default=100)
    parser.add_argument("--out", type=Path, default=None, help="also write the rows as JSON here")
    args = parser.parse_args(argv)
    if min(args.num_envs + args.threads + [args.episodes, args.episode_steps, args.repeats]) < 1:
        parser.error("counts must be >= 1")
    envelope.mark_start()
    load_before = os.getloadavg()
    repeats = [measure(args) for _ in range(args.repeats)]
    rows = summarise(repeats)
    load_after = os.getloadavg()
    print(f"load average before {load_before}, after {load_after}; {os.cpu_count()} CPUs; medians of {args.repeats}")
    print_table(rows)
    for r in rows:
        if "x_baseline_range" in r:
            ranges = "  ".join(
                f"{k} {lo:.2f}-{hi:.2f}" for k in RATIOS if (f"{k}_range" in r) for lo, hi in [r[f"{k}_range"]]
            )
            print(f"  {r['config']:28} range: {ranges}")
    if args.out is not None:
        payload = {
            "args": {k: str(v) for k, v in vars(args).items()},
            "load_before": load_before,
            "load_after": load_after,
            "cpus": os.cpu_count(),
            "rows": rows,
            "repeats": repeats,
        }
        envelope.write_result(args.out, payload)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
