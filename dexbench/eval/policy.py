"""Policies for the evaluation harness: the protocol, built-ins and loaders.

A policy spec is one of:

- ``random``: uniform actions in the action space (seeded per evaluation unit);
- ``zero``: the all-zeros action, i.e. every actuator at the centre of its range;
- ``module:factory`` (e.g. ``mypkg.policies:make``): ``factory(observation_space, action_space, seed)``
  returning a :class:`Policy`;
- a Stable-Baselines3 model zip (``path/to/model.zip``, or ``sb3:ALGO:path`` to name the algorithm), acting
  deterministically. A ``vecnormalize.pkl`` beside the zip, if present, normalises its observations; a
  ``dexbench_policy.json`` beside it names the (sub)class to load it with (``"algorithm": "module:Class"``).
"""

from __future__ import annotations

import importlib
import json
from collections.abc import Callable
from pathlib import Path
from typing import Any, Protocol, runtime_checkable

import gymnasium as gym
import numpy as np

Observation = Any
#: Written by the baselines beside ``model.zip``: ``{"algorithm": "module:Class", ...}``.
SIDECAR = "dexbench_policy.json"


@runtime_checkable
class Policy(Protocol):
    """What the harness calls: ``reset()`` at each episode start, ``act(observation)`` every step."""

    def act(self, observation: Observation) -> np.ndarray:
        """The action for one (unbatched) observation."""
        ...

    def reset(self) -> None:
        """Forget any per-episode state."""
        ...


PolicyFactory = Callable[[gym.Space, gym.Space, int], Policy]


class RandomPolicy:
    """Uniform random actions from a seeded generator."""

    def __init__(self, observation_space: gym.Space, action_space: gym.Space, seed: int) -> None:
        self.low, self.high = action_space.low, action_space.high
        self.dtype = action_space.dtype
        self.rng = np.random.default_rng(seed)

    def act(self, observation: Observation) -> np.ndarray:
        """A uniform sample."""
        return self.rng.uniform(self.low, self.high).astype(self.dtype)

    def act_batch(self, observations: Observation, n: int) -> np.ndarray:
        """``n`` uniform samples."""
        return self.rng.uniform(self.low, self.high, size=(n, *self.low.shape)).astype(self.dtype)

    def reset(self) -> None:
        """Nothing to forget."""


class ZeroPolicy:
    """The all-zeros action: every actuator at the centre of its control range."""

    def __init__(self, observation_space: gym.Space, action_space: gym.Space, seed: int) -> None:
        self.action = np.zeros(action_space.shape, dtype=action_space.dtype)

    def act(self, observation: Observation) -> np.ndarray:
        """Zeros."""
        return self.action.copy()

    def reset(self) -> None:
        """Nothing to forget."""


class SB3Policy:
    """A saved Stable-Baselines3 model acting deterministically (optionally with saved VecNormalize stats)."""

    def __init__(self, path: Path, algorithm: str | None = None) -> None:
        import stable_baselines3 as sb3

        self.path = path
        sidecar = path.with_name(SIDECAR)
        if algorithm is None and sidecar.is_file():
            algorithm = json.loads(sidecar.read_text()).get("algorithm")
        if algorithm is not None and ":" in algorithm:  # an SB3 subclass, e.g. baselines.sb3_ext:DexDDPG
            module_name, _, attr = algorithm.partition(":")
            classes = [getattr(importlib.import_module(module_name), attr)]
        elif algorithm is not None:
            classes = [getattr(sb3, algorithm.upper())]
        else:
            classes = [sb3.DDPG, sb3.TD3, sb3.SAC, sb3.PPO, sb3.A2C]
        from stable_baselines3.common.buffers import DictReplayBuffer, ReplayBuffer

        errors = []
        for cls in classes:
            # Acting needs no replay buffer: a plain one avoids HER's need for an env at load time.
            try:
                self.model = cls.load(str(path), device="cpu", custom_objects={
                    "replay_buffer_class": DictReplayBuffer if cls.policy_aliases.get("MultiInputPolicy") else
                    ReplayBuffer, "replay_buffer_kwargs": {}})  # fmt: skip
                break
            except Exception as err:  # noqa: BLE001 - try the next algorithm, report all below
                errors.append(f"{cls.__name__}: {err}")
        else:
            raise ValueError(f"could not load SB3 model {path}: " + "; ".join(errors))
        self.normalizer = None
        stats = path.with_name("vecnormalize.pkl")
        if stats.is_file():
            import pickle

            with stats.open("rb") as f:
                self.normalizer = pickle.load(f)
            self.normalizer.training = False

    def act(self, observation: Observation) -> np.ndarray:
        """The model's deterministic action."""
        if self.normalizer is not None:
            observation = self.normalizer.normalize_obs(observation)
        action, _ = self.model.predict(observation, deterministic=True)
        return np.asarray(action)

    def reset(self) -> None:
        """Nothing to forget (feed-forward policies)."""


BUILTINS: dict[str, type] = {"random": RandomPolicy, "zero": ZeroPolicy}


def load_policy_factory(spec: str) -> PolicyFactory:
    """Resolve a policy spec (see the module doc) to a factory ``(obs_space, action_space, seed) -> Policy``."""
    if spec in BUILTINS:
        return BUILTINS[spec]
    if spec.startswith("sb3:") or spec.endswith(".zip"):
        parts = spec.split(":", 2)
        algorithm, path = (parts[1], parts[2]) if spec.startswith("sb3:") and len(parts) == 3 else (None, spec)
        zip_path = Path(path)
        if not zip_path.is_file():
            raise FileNotFoundError(f"SB3 model not found: {zip_path}")
        return _SB3Factory(str(zip_path), algorithm)
    if ":" in spec:
        module_name, _, attr = spec.partition(":")
        try:
            factory = getattr(importlib.import_module(module_name), attr)
        except (ImportError, AttributeError) as err:
            raise ValueError(f"policy {spec!r}: cannot import {attr!r} from {module_name!r} ({err})") from err
        if not callable(factory):
            raise ValueError(f"policy {spec!r}: {attr!r} is not callable")
        return factory
    raise ValueError(
        f"unknown policy {spec!r}: use one of {sorted(BUILTINS)}, 'module:factory', or a path to an SB3 .zip"
    )


class _SB3Factory:
    """Picklable factory loading an SB3 model once per process."""

    _loaded: dict[tuple[str, str | None], SB3Policy] = {}

    def __init__(self, path: str, algorithm: str | None) -> None:
        self.path, self.algorithm = path, algorithm

    def __call__(self, observation_space: gym.Space, action_space: gym.Space, seed: int) -> Policy:
        key = (self.path, self.algorithm)
        if key not in self._loaded:
            self._loaded[key] = SB3Policy(Path(self.path), self.algorithm)
        return self._loaded[key]
