"""Success angle: dexbench's ``2 arccos|<q_a, q_b>|`` vs the original's ``2 arccos(w(q_a q_b*))`` (no absolute value).

Usage: ``python -m benchmarks.fidelity.success_angle [--episodes 4000] [--seed 0]``.

Episodes are drawn as both codes draw them (initial yaw and goal yaw uniform in [-pi, pi), independent). The object
then turns about world z along the shortest path to the goal, ending within ``--residual`` rad of it, and MuJoCo
itself integrates the free joint's quaternion (a free body, no gravity, no contacts, constant angular velocity): the
quaternion stays continuous, so an arrival whose unwrapped yaw passes +-pi ends at ``-q_goal``. Both criteria score
the same final quaternions against the 0.1 rad threshold. No scene of the original is simulated (a free body without
contacts, integrated on the installed MuJoCo), so the original's engine does not enter: the two criteria are its
formulas, copied in ``_original.py``.
"""

from __future__ import annotations

import argparse
import math

import mujoco
import numpy as np

from benchmarks.fidelity._original import original_angle
from dexbench.rotations import quat_angle, yaw_quat

THRESHOLD = 0.1
_FREE_BODY_XML = """
<mujoco>
  <option timestep="0.002" gravity="0 0 0"/>
  <worldbody>
    <body name="object"><freejoint/><geom type="box" size="0.03 0.02 0.01" contype="0" conaffinity="0"/></body>
  </worldbody>
</mujoco>
"""


def arrive(model: mujoco.MjModel, data: mujoco.MjData, yaw0: float, turn: float, seconds: float) -> np.ndarray:
    """Final quaternion after turning by ``turn`` rad about world z from ``yaw0`` at constant rate for ``seconds``."""
    mujoco.mj_resetData(model, data)
    data.qpos[3:7] = yaw_quat(yaw0)
    nstep = round(seconds / model.opt.timestep)
    data.qvel[3:6] = (0.0, 0.0, turn / (nstep * model.opt.timestep))  # body frame = world z for a pure yaw
    mujoco.mj_step(model, data, nstep=nstep)
    return data.qpos[3:7].copy()


def measure(episodes: int, seed: int, residual: float) -> dict[str, float]:
    """Success fractions of both criteria over shortest-path arrivals."""
    rng = np.random.default_rng(seed)
    model = mujoco.MjModel.from_xml_string(_FREE_BODY_XML)
    data = mujoco.MjData(model)
    yaw0 = rng.uniform(-math.pi, math.pi, episodes)
    goal_yaw = rng.uniform(-math.pi, math.pi, episodes)
    miss = rng.uniform(-residual, residual, episodes)
    shortest = (goal_yaw - yaw0 + math.pi) % (2 * math.pi) - math.pi
    final = np.array([arrive(model, data, y, t + m, 1.0) for y, t, m in zip(yaw0, shortest, miss, strict=True)])
    goals = np.array([yaw_quat(g) for g in goal_yaw])
    ours = quat_angle(final, goals) < THRESHOLD
    original = original_angle(final, goals) < THRESHOLD
    wrapped = np.abs(yaw0 + shortest) > math.pi
    return {
        "episodes": episodes,
        "dexbench_success": float(ours.mean()),
        "original_success": float(original.mean()),
        "unwrapped_yaw_past_pi": float(wrapped.mean()),
        "original_fails_exactly_when_past_pi": bool(np.array_equal(~original, wrapped)),
    }


def main() -> None:
    """Print the measured success fractions."""
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--episodes", type=int, default=4000)
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--residual", type=float, default=0.05, help="final yaw error, uniform in +-residual (rad)")
    args = parser.parse_args()
    if args.episodes < 1 or not 0 <= args.residual < THRESHOLD:
        parser.error(f"--episodes must be >= 1 and 0 <= --residual < {THRESHOLD}")
    result = measure(args.episodes, args.seed, args.residual)
    print(
        f"shortest-path arrivals within {args.residual} rad of the goal, {result['episodes']} episodes,"
        f" seed {args.seed}:"
    )
    print(f"  dexbench |<q_a,q_b>| criterion: success {result['dexbench_success']:.4f}")
    print(f"  original 2 arccos(w) criterion: success {result['original_success']:.4f} (analytically 3/4)")
    print(
        f"  unwrapped yaw past +-pi: {result['unwrapped_yaw_past_pi']:.4f} of the episodes;"
        f" the original fails exactly on those: {result['original_fails_exactly_when_past_pi']}"
    )


if __name__ == "__main__":
    main()
