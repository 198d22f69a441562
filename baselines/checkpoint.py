"""Policy-only checkpoints: a trained run's actor and normaliser with its card, small enough to commit.

A checkpoint folder holds ``model.zip`` (a ``torch.save`` archive, format :data:`FORMAT`: the actor's state dict and
the running normaliser's statistics) and the run's policy card ``dexbench_policy.json`` with loader
``dexddpg-actor`` (:func:`load`, entry point ``dexbench.policy_loaders``). ``dexbench eval --policy <folder>``
evaluates it. Weights are stored in float32 when the file fits :data:`MAX_BYTES`, else in float16 (the
geometry-aware actor carries its PointNet: 0.77M parameters); the policy acts in float32 either way, and results
evaluated from a checkpoint are reproduced exactly by evaluating it again.
"""

from __future__ import annotations

import io
import json
from pathlib import Path
from typing import Any

import numpy as np
from gymnasium import spaces

FORMAT = "dexbench-actor/1"
#: Largest checkpoint file written in float32 (a committed checkpoint stays under it).
MAX_BYTES = 2_000_000
LOADER = "dexddpg-actor"


def _payload(model: Any, dtype: Any) -> dict[str, Any]:
    import torch as th

    norm = model.normalizer
    return {
        "format": FORMAT,
        "dtype": str(dtype).removeprefix("torch."),
        "actor": {k: (v.to(dtype) if v.is_floating_point() else v).cpu() for k, v in model.actor.state_dict().items()},
        "normalizer": {
            "keys": list(norm.keys),
            "clip": norm.clip,
            "eps": norm.eps,
            "obs_clip": norm.obs_clip,
            "count": norm.count,
            "sum": {k: th.as_tensor(np.asarray(v, dtype=np.float64)) for k, v in norm.sum.items()},
            "sumsq": {k: th.as_tensor(np.asarray(v, dtype=np.float64)) for k, v in norm.sumsq.items()},
        },
    }


def export_policy(model_zip: str | Path, out_dir: str | Path) -> Path:
    """Write the policy-only checkpoint of a run's ``model.zip`` (card beside it) into ``out_dir``."""
    import torch as th

    from baselines.policy_loader import load as load_full
    from dexbench.eval.card import CARD_FILE, PolicyCard

    model_zip = Path(model_zip)
    card = PolicyCard.read(model_zip.parent / CARD_FILE)
    full = load_full(model_zip, card, *_spaces(card)).model
    data = b""
    for dtype in (th.float32, th.float16):
        buffer = io.BytesIO()
        th.save(_payload(full, dtype), buffer)
        data = buffer.getvalue()
        if len(data) <= MAX_BYTES:
            break
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    (out / "model.zip").write_bytes(data)
    doc = json.loads((model_zip.parent / CARD_FILE).read_text(encoding="utf-8"))
    doc["loader"] = LOADER
    (out / CARD_FILE).write_text(json.dumps(doc, indent=1) + "\n", encoding="utf-8")
    return out / "model.zip"


def _spaces(card: Any) -> tuple[spaces.Space, spaces.Space]:
    """The spaces of the card's evaluation env (one env built and closed)."""
    import gymnasium as gym

    import dexbench  # noqa: F401  (registers the ids)

    env = gym.make(card.env_id, **card.env.make_kwargs())
    if card.observation == "point_cloud":
        from dexbench import PointCloudObservation, PointCloudSettings

        env = PointCloudObservation(env, PointCloudSettings.from_dict(card.point_cloud))
    try:
        return env.observation_space, env.action_space
    finally:
        env.close()


class ActorPolicy:
    """A checkpoint's actor: normalise, then act deterministically (``act`` / ``act_batch``)."""

    def __init__(self, policy: Any, normalizer: Any) -> None:
        self.policy, self.normalizer = policy, normalizer

    def reset(self) -> None:
        """Nothing to forget: the policy is memoryless."""

    def act(self, observation: dict[str, np.ndarray]) -> np.ndarray:
        """The deterministic action (20,) for one observation."""
        return self.act_batch({k: np.asarray(v)[None] for k, v in observation.items()})[0]

    def act_batch(self, observations: dict[str, np.ndarray]) -> np.ndarray:
        """Deterministic actions (N, 20) for a dict of stacked observations."""
        action, _ = self.policy.predict(self.normalizer.normalize(observations), deterministic=True)
        return np.asarray(action, dtype=np.float32).reshape(len(next(iter(observations.values()))), -1)


def load(path: Path, card: Any, observation_space: spaces.Space, action_space: spaces.Space) -> ActorPolicy:
    """Rebuild the card's actor for the env's spaces and load the checkpoint's weights and normaliser."""
    import torch as th
    from stable_baselines3.td3.policies import MultiInputPolicy

    from baselines.clouds import run_settings
    from baselines.configs import TrainConfig
    from baselines.sb3_ext import RunningNormalizer
    from baselines.train import _policy

    path = Path(path)
    if not path.is_file():
        raise FileNotFoundError(f"{path}: no such checkpoint file")
    data = th.load(path, map_location="cpu", weights_only=True)
    if not isinstance(data, dict) or data.get("format") != FORMAT:
        raise ValueError(f"{path}: not a {FORMAT} checkpoint")
    config = TrainConfig.from_dict(card.hyperparameters["config"])
    variant = card.training["variant"]
    finetune = bool(card.hyperparameters.get("finetune", False))
    policy_class, kwargs = _policy(variant, config, run_settings(config), finetune)
    policy_class = MultiInputPolicy if policy_class == "MultiInputPolicy" else policy_class
    policy = policy_class(observation_space, action_space, lambda _: 0.0, **kwargs)
    policy.actor.load_state_dict({k: v.float() if v.is_floating_point() else v for k, v in data["actor"].items()})
    policy.set_training_mode(False)
    raw = data["normalizer"]
    norm = RunningNormalizer(raw["keys"], clip=raw["clip"], eps=raw["eps"], obs_clip=raw["obs_clip"])
    norm.count = float(raw["count"])
    norm.sum = {k: v.numpy() for k, v in raw["sum"].items()}
    norm.sumsq = {k: v.numpy() for k, v in raw["sumsq"].items()}
    return ActorPolicy(policy, norm)


#: ``torch.load(weights_only=True)`` of tensors and plain data: dexbench loads it without ``--trust-policy-code``.
load.weights_only = True
