"""The point branch's health of committed point-cloud checkpoints, on held-out objects, through the policy loader.

For each checkpoint folder (default: every committed one whose card observes point clouds), load the policy as
``dexbench eval`` does (``load_policy_factory``), run ``--episodes`` protocol episodes on each held-out object with
its card's env settings and clouds, and at every 10th step measure (``baselines.branch_health``):

- ``cloud_sensitivity``: the action's change when the same observation gets another held-out object's clouds (the
  next object in the split's order, drawn and posed by the trainer's ``CloudPoser``), over its change to the next
  step;
- ``active_units``, ``between_object_var`` and ``object_cosine`` of the actor's point branch over all objects.

Per checkpoint: the median of the per-object sensitivities, and the branch figures; per method (its checkpoints'
folder name without the ``-s<seed>``), the median over its checkpoints' objects.

    python -m benchmarks.bench_branch_health [--checkpoints leaderboard/checkpoints/lite-v2/*] \\
        [--episodes 2] --out benchmarks/results/branch_health.json
"""

from __future__ import annotations

import argparse
import re
import statistics
from pathlib import Path

import gymnasium as gym
import numpy as np

import dexbench
from benchmarks import envelope
from dexbench.eval.card import CARD_FILE, PolicyCard
from dexbench.eval.policy import load_policy_factory, resolve_policy_spec
from dexbench.eval.protocol import episode_seed
from dexbench.objects import TEST_OBJECTS
from dexbench.wrappers.point_cloud import PointCloudObservation, PointCloudSettings

ROOT = Path(__file__).resolve().parents[1]
CHECKPOINTS = ROOT / "leaderboard" / "checkpoints"
PROBE_EVERY = 10


def point_cloud_checkpoints() -> list[Path]:
    """Every committed checkpoint folder whose card observes point clouds."""
    cards = sorted(CHECKPOINTS.glob(f"*/*/{CARD_FILE}"))
    return [c.parent for c in cards if PolicyCard.read(c).observation == "point_cloud"]


def _env(name: str, card: PolicyCard) -> PointCloudObservation:
    env = card.env.make(name)
    return PointCloudObservation(env, PointCloudSettings.from_dict(card.point_cloud))


def _rollout(policy, env: PointCloudObservation, name: str, episodes: int) -> list[tuple[dict, dict]]:
    """(observation, next observation) pairs at every ``PROBE_EVERY``-th step of the policy's own episodes."""
    pairs = []
    for e in range(episodes):
        obs, _ = env.reset(seed=episode_seed(name, e))
        for t in range(100):
            nxt, *_ = env.step(policy.act(obs))
            if t % PROBE_EVERY == 0:
                pairs.append((obs, nxt))
            obs = nxt
    return pairs


def _swapped(own: dict, poser, other: int, generator) -> dict:
    """``own`` (stacked observations) with object ``other``'s clouds in the same poses: the trainer's cloud poser."""
    body = poser.draw(np.full(len(own["achieved_goal"]), other), generator)
    clouds = {
        "point_cloud": poser.pose(body, own["achieved_goal"].astype(np.float64)),
        "goal_point_cloud": poser.pose_goal(body, own["desired_goal"].astype(np.float64)),
    }
    return {**own, **{k: v.numpy() for k, v in clouds.items()}}


def checkpoint_health(folder: Path, objects: tuple[str, ...], episodes: int) -> dict:
    """The figures of one checkpoint (see the module doc)."""
    import torch as th

    from baselines.branch_health import feature_health
    from baselines.clouds import CloudPoser

    card = PolicyCard.read(folder / CARD_FILE)
    settings = PointCloudSettings.from_dict(card.point_cloud)
    poser = CloudPoser(objects, settings, card.collision, th.device("cpu"))
    generator = th.Generator()
    generator.manual_seed(0)
    per_object, rows, names = {}, [], []
    policy = None
    for i, name in enumerate(objects):
        env = _env(name, card)
        policy = load_policy_factory(resolve_policy_spec(str(folder)))(env.observation_space, env.action_space, 0)
        pairs = _rollout(policy, env, name, episodes)
        stack = lambda dicts: {k: np.stack([d[k] for d in dicts]) for k in dicts[0]}  # noqa: E731
        own, nxt = stack([p[0] for p in pairs]), stack([p[1] for p in pairs])
        swapped = _swapped(own, poser, (i + 1) % len(objects), generator)
        per_object[name] = _sensitivity(policy, own, swapped, nxt)
        rows.append(own)
        names += [name] * len(pairs)
        env.close()
    features = policy.policy.actor.features
    obs = {k: np.concatenate([r[k] for r in rows]) for k in rows[0]}
    tensors = {k: th.as_tensor(v) for k, v in policy.normalizer.normalize(obs).items()}
    with th.no_grad():
        units = features.point_units(tensors)
    health = feature_health(units, np.asarray(names))
    config = card.hyperparameters["config"]
    return {
        "folder": str(folder.relative_to(ROOT)) if folder.is_relative_to(ROOT) else str(folder),
        "method": card.method_name,
        "point_features": config.get("point_features", "encoder"),
        "num_points": config["num_points"],
        "median_cloud_sensitivity": statistics.median(per_object.values()),
        "cloud_sensitivity": per_object,
        **health,
    }


def _sensitivity(policy, own: dict, other: dict, nxt: dict) -> float:
    from baselines.branch_health import sensitivity

    return sensitivity(policy.act_batch, own, other, nxt)


def main(argv: list[str] | None = None) -> int:
    """Measure each checkpoint; print a line each and the medians per method."""
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument(
        "--checkpoints",
        nargs="*",
        type=Path,
        help="checkpoint folders (default: every committed point-cloud checkpoint)",
    )
    parser.add_argument("--episodes", type=int, default=2, help="episodes per held-out object")
    parser.add_argument("--objects", nargs="*", default=list(TEST_OBJECTS))
    parser.add_argument("--out", type=Path)
    args = parser.parse_args(argv)
    if args.episodes < 1 or len(args.objects) < 2:
        parser.error("--episodes must be >= 1 and --objects needs two objects or more")
    envelope.mark_start()
    gym.register_envs(dexbench)
    folders = args.checkpoints or point_cloud_checkpoints()
    rows = []
    for folder in folders:
        row = checkpoint_health(Path(folder).resolve(), tuple(args.objects), args.episodes)
        rows.append(row)
        print(
            f"{row['folder']}: sensitivity median {row['median_cloud_sensitivity']:.3f}, active units "
            f"{row['active_units']:.0f}/512, object cosine {row['object_cosine']:.3f}",
            flush=True,
        )
    methods: dict[str, list[float]] = {}
    for row in rows:  # a method: its checkpoints' folder names without the seed (e.g. lite-v2/geometry-clean-lite)
        methods.setdefault(re.sub(r"-s\d+$", "", row["folder"]), []).extend(row["cloud_sensitivity"].values())
    medians = {m: statistics.median(v) for m, v in methods.items()}
    for method, value in medians.items():
        print(f"{method}: median cloud/state sensitivity {value:.3f} over {len(methods[method])} object-runs")
    if args.out:
        envelope.write_result(args.out, {"episodes": args.episodes, "checkpoints": rows, "method_medians": medians})
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
