"""The point branch's health: whether a geometry-aware policy's action depends on the clouds it sees.

Three figures, for a policy whose features are :class:`~baselines.geometry_nets.StateCloudFeatures`:

- ``active_units``: ``points_fc`` units (of 512) whose ReLU output is positive for at least one probe observation;
- ``between_object_var``: the variance over objects of each object's mean L2-normalised point feature (summed
  over the 512 dimensions), and ``object_cosine``, the mean cosine between two objects' mean features (1: the
  branch tells no object from another);
- ``cloud_sensitivity``: how far the action moves when the same state is shown another object's clouds, over how
  far it moves from one step to the next: ``mean |a(s_t, other clouds) - a(s_t, own)| / mean |a(s_t+1, own) -
  a(s_t, own)|`` (Euclidean norms; the other object's clouds in the same pose). 0: the clouds are ignored.

The trainer logs them every cycle (:func:`trainer_health`, ``health.csv`` and the SB3 logger's ``health/``
keys); ``benchmarks/bench_branch_health.py`` measures them for committed checkpoints through the policy loader.
"""

from __future__ import annotations

from collections.abc import Callable
from typing import Any

import numpy as np
import torch as th
from torch.nn import functional as F  # noqa: N812

from baselines.geometry_nets import POINT_FEATURE

#: Steps of each collected episode the trainer probes (every 10th; ``t + 1`` is the next step).
PROBE_STEPS = tuple(range(0, 100, 10))


def feature_health(units: th.Tensor, objects: np.ndarray) -> dict[str, float]:
    """``active_units``, ``between_object_var`` and ``object_cosine`` of point units (B, 512) of rows' objects."""
    active = int((units > 0).any(dim=0).sum())
    feats = F.normalize(units, dim=-1)
    names = np.unique(objects)
    out = {"active_units": float(active), "between_object_var": float("nan"), "object_cosine": float("nan")}
    if len(names) < 2:
        return out
    means = th.stack([feats[th.as_tensor(objects == o, device=feats.device)].mean(dim=0) for o in names])
    out["between_object_var"] = float(means.var(dim=0, unbiased=False).sum())
    unit = F.normalize(means, dim=-1)
    cos = unit @ unit.T
    off = ~th.eye(len(names), dtype=th.bool, device=cos.device)
    out["object_cosine"] = float(cos[off].mean())
    return out


def sensitivity(act: Callable[[Any], np.ndarray], own: Any, other: Any, nxt: Any) -> float:
    """``mean |act(other) - act(own)| / mean |act(nxt) - act(own)|`` over rows (see the module doc)."""
    a, b, c = (np.asarray(act(x), dtype=np.float64) for x in (own, other, nxt))
    step = np.linalg.norm(c - a, axis=1).mean()
    return float(np.linalg.norm(b - a, axis=1).mean() / step) if step > 0 else float("nan")


def _probe(episodes: dict[str, np.ndarray], objects: np.ndarray) -> tuple[dict[str, np.ndarray], ...]:
    """Raw (obs, next obs) state dicts at :data:`PROBE_STEPS` of every episode, and the rows' object indices."""
    horizon = episodes["actions"].shape[1]
    steps = np.array([t for t in PROBE_STEPS if t + 1 <= horizon])
    e, t = np.meshgrid(np.arange(len(objects)), steps, indexing="ij")
    e, t = e.ravel(), t.ravel()
    g = episodes["g"][e, t]
    now = {"observation": episodes["obs"][e, t], "achieved_goal": episodes["ag"][e, t], "desired_goal": g}
    nxt = {"observation": episodes["obs"][e, t + 1], "achieved_goal": episodes["ag"][e, t + 1], "desired_goal": g}
    return now, nxt, objects[e]


def trainer_health(trainer: Any, episodes: dict[str, np.ndarray], objects: np.ndarray) -> dict[str, float]:
    """The three figures of the trainer's actor on probe steps of the cycle's episodes (clouds by its poser)."""
    poser, model = trainer.poser, trainer.model
    now, nxt, rows = _probe(episodes, objects)
    n_objects = len(trainer.objects)
    other_rows = (rows + 1) % n_objects
    generator = th.Generator(device=poser.device)
    generator.manual_seed(trainer.cycles)  # its own stream: the training draws are untouched

    def with_clouds(state: dict[str, np.ndarray], obj: np.ndarray) -> dict[str, th.Tensor]:
        out = trainer._tensors(state)
        body = poser.draw(obj, generator)
        out["point_cloud"] = poser.pose(body, state["achieved_goal"])
        out["goal_point_cloud"] = poser.pose_goal(body, state["desired_goal"])
        if trainer.cached:
            with th.no_grad():
                out[POINT_FEATURE] = model.actor.features.pointnet(out["point_cloud"], out["goal_point_cloud"])
        return out

    def act(obs: dict[str, th.Tensor]) -> np.ndarray:
        with th.no_grad():
            return model.actor(model.normalizer.normalize(obs)).cpu().numpy()

    own = with_clouds(now, rows)
    with th.no_grad():
        units = model.actor.features.point_units(model.normalizer.normalize(own))
    out = feature_health(units, rows)
    out["cloud_sensitivity"] = float("nan")
    if n_objects > 1:
        out["cloud_sensitivity"] = sensitivity(act, own, with_clouds(now, other_rows), with_clouds(nxt, rows))
    return out
