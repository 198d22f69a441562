"""The ``dexddpg`` policy loader (entry point ``dexbench.policy_loaders: dexddpg = baselines.policy_loader:load``).

``dexbench eval`` reads a run's policy card and calls :func:`load` with the spaces of the env it built from the
card; the returned policy acts deterministically with the model's saved running normaliser.
"""

from __future__ import annotations

from pathlib import Path
from typing import Any

import numpy as np
from gymnasium import spaces


class DexDDPGPolicy:
    """A trained :class:`~baselines.sb3_ext.DexDDPG`: ``act`` one observation, ``act_batch`` stacked ones."""

    def __init__(self, model: Any) -> None:
        self.model = model

    def reset(self) -> None:
        """Nothing to forget: the policy is memoryless."""

    def act(self, observation: dict[str, np.ndarray]) -> np.ndarray:
        """The deterministic action (20,) for one observation."""
        return self.act_batch({k: np.asarray(v)[None] for k, v in observation.items()})[0]

    def act_batch(self, observations: dict[str, np.ndarray]) -> np.ndarray:
        """Deterministic actions (N, 20) for a dict of stacked observations."""
        action, _ = self.model.predict(observations, deterministic=True)
        return np.asarray(action, dtype=np.float32).reshape(len(next(iter(observations.values()))), -1)


def _check_spaces(
    path: Path, card: Any, observation_space: spaces.Space, action_space: spaces.Space, model: Any
) -> None:
    if not isinstance(observation_space, spaces.Dict):
        raise ValueError(f"{path}: a DexDDPG policy needs the dexbench Dict observation, got {observation_space}")
    has_cloud = all(k in observation_space.spaces for k in ("point_cloud", "goal_point_cloud"))
    if (card.observation == "point_cloud") != has_cloud:
        raise ValueError(
            f"{path}: the card says observation {card.observation!r} but the env gives "
            f"{sorted(observation_space.spaces)}; evaluate with the card's observation"
        )
    for key, space in model.observation_space.spaces.items():
        given = observation_space.spaces.get(key)
        if given is None or tuple(given.shape) != tuple(space.shape):
            raise ValueError(
                f"{path}: observation {key!r} has shape {None if given is None else given.shape}, "
                f"the model was trained on {space.shape}"
            )
    if tuple(action_space.shape) != tuple(model.action_space.shape):
        raise ValueError(f"{path}: action shape {action_space.shape}, the model acts in {model.action_space.shape}")


def load(path: Path, card: Any, observation_space: spaces.Space, action_space: spaces.Space) -> DexDDPGPolicy:
    """Load ``model.zip`` at ``path`` (with its normaliser) for the env's spaces; a mismatch is a one-line error."""
    from stable_baselines3.common.buffers import DictReplayBuffer

    from baselines.sb3_ext import DexDDPG

    path = Path(path)
    if not path.is_file():
        raise FileNotFoundError(f"{path}: no such model file")
    # Acting needs no replay buffer: a plain one avoids HER's need for an env at load time.
    custom = {"replay_buffer_class": DictReplayBuffer, "replay_buffer_kwargs": {}}
    model = DexDDPG.load(str(path), device="cpu", custom_objects=custom)
    _check_spaces(path, card, observation_space, action_space, model)
    model.policy.set_training_mode(False)
    return DexDDPGPolicy(model)
