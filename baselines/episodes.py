"""Per-object episode buffers with vectorised HER ``future`` sampling (the original's ``replay_buffer`` + ``her``).

One array per quantity holds every object's episodes: ``obs`` (objects, E, T + 1, obs_dim), ``ag`` (objects, E,
T + 1, goal_dim), ``g`` (objects, E, T, goal_dim), ``actions`` (objects, E, T, action_dim) and, for a geometry run
whose frozen encoder's feature is stored with each step, ``emb`` (objects, E, T + 1, feature_dim). An update samples
``batch_per_object`` transitions from *each* object's own episodes in one fancy-indexing pass (no per-sample
Python): rows ``[o * B, (o + 1) * B)`` of a batch come from object ``o``. Relabelling as the original
(``rl_modules/her.py``): with probability ``1 - 1 / (1 + k)`` the goal becomes the achieved goal at a uniformly
drawn later step ``t + 1 + floor(u * (T - t))``; the reward is recomputed for every sample.

``copies_per_episode``: slots one stored episode fills. 1 (the default) stores each episode once. The original
stores each episode ``T + 1`` times: ``ddpg_agent.py:136-138`` passes one episode as 2-D arrays, so
``replay_buffer.py:45`` reads ``batch_size = mb_obs.shape[0] = T + 1``, ``:47`` takes that many slots from its
ring index (``:73-87``: free slots first, then uniform draws over the filled ones, with repeats) and ``:49-52``
broadcast the episode into each. A sample draws a slot uniformly (``her.py:19``), so an episode's weight is the
number of its copies that survive; the buffer holds ``capacity // T`` slots, i.e. far fewer distinct episodes.
"""

from __future__ import annotations

import io
from collections.abc import Callable
from pathlib import Path

import numpy as np

from dexbench_assets.fsio import atomic_write_bytes

RewardFn = Callable[[np.ndarray, np.ndarray], np.ndarray]
KEYS = ("obs", "ag", "g", "actions")
#: The stored point feature of each step (``dims["emb"]``): sampled as ``emb`` and ``emb_next``.
FEATURE_KEY = "emb"


def future_probability(n_sampled_goal: int) -> float:
    """HER ``future`` relabelling probability for ``k`` sampled goals: ``1 - 1 / (1 + k)``."""
    return 1.0 - 1.0 / (1.0 + n_sampled_goal)


def her_batch(
    arrays: dict[str, np.ndarray],
    rows: tuple[np.ndarray, np.ndarray],
    t: np.ndarray,
    future_p: float,
    rng: np.random.Generator,
    reward_fn: RewardFn,
) -> dict[str, np.ndarray]:
    """Transitions at episode ``rows`` (index tuple) and steps ``t``, goals relabelled with probability ``future_p``."""
    horizon = arrays["actions"].shape[-2]
    out = {
        "obs": arrays["obs"][(*rows, t)],
        "obs_next": arrays["obs"][(*rows, t + 1)],
        "ag": arrays["ag"][(*rows, t)],
        "ag_next": arrays["ag"][(*rows, t + 1)],
        "g": arrays["g"][(*rows, t)],
        "actions": arrays["actions"][(*rows, t)],
    }  # fmt: skip  (fancy indexing copies: relabelling "g" in place leaves the buffer untouched)
    if FEATURE_KEY in arrays:  # a step's feature depends on its observation alone: relabelling leaves it valid
        out["emb"], out["emb_next"] = arrays[FEATURE_KEY][(*rows, t)], arrays[FEATURE_KEY][(*rows, t + 1)]
    her = np.flatnonzero(rng.random(len(t)) < future_p)
    offset = (rng.random(len(her)) * (horizon - t[her])).astype(np.int64)
    out["g"][her] = arrays["ag"][(*(r[her] for r in rows), t[her] + 1 + offset)]
    out["r"] = np.asarray(reward_fn(out["ag_next"], out["g"]), dtype=np.float32).reshape(-1, 1)
    return out


class EpisodeReplay:
    """Whole episodes of ``n_objects`` objects, ``capacity`` transitions each (see the module doc)."""

    def __init__(
        self,
        n_objects: int,
        horizon: int,
        dims: dict[str, int],
        capacity: int,
        seed: int = 0,
        copies_per_episode: int = 1,
    ) -> None:
        if capacity < horizon:
            raise ValueError(f"buffer capacity ({capacity} transitions per object) is below one episode ({horizon})")
        if copies_per_episode < 1:
            raise ValueError(f"copies_per_episode must be >= 1, got {copies_per_episode}")
        self.n_objects, self.horizon, self.copies = int(n_objects), int(horizon), int(copies_per_episode)
        self.episodes = capacity // horizon
        self.rng = np.random.default_rng(seed)
        e, t = self.episodes, self.horizon
        self.arrays = {
            "obs": np.zeros((n_objects, e, t + 1, dims["obs"]), np.float32),
            "ag": np.zeros((n_objects, e, t + 1, dims["goal"]), np.float32),
            "g": np.zeros((n_objects, e, t, dims["goal"]), np.float32),
            "actions": np.zeros((n_objects, e, t, dims["action"]), np.float32),
        }
        if dims.get(FEATURE_KEY):
            self.arrays[FEATURE_KEY] = np.zeros((n_objects, e, t + 1, dims[FEATURE_KEY]), np.float32)
        self.keys = tuple(self.arrays)
        self.sizes = np.zeros(n_objects, np.int64)

    @property
    def transitions(self) -> int:
        """Transitions stored over all objects."""
        return int(self.sizes.sum()) * self.horizon

    def _slots(self, obj: int, count: int) -> np.ndarray:
        """Storage rows for ``count`` new episodes: free rows first, then random old ones (as the original)."""
        size = int(self.sizes[obj])
        free = np.arange(size, min(size + count, self.episodes))
        extra = count - len(free)
        old = self.rng.integers(0, max(size, 1), extra) if extra > 0 else np.empty(0, np.int64)
        self.sizes[obj] = min(self.episodes, size + count)
        return np.concatenate([free, old]).astype(np.int64)

    def store(self, objects: np.ndarray, episodes: dict[str, np.ndarray]) -> None:
        """Add episodes (leading axis: episodes) of the given object indices."""
        objects = np.asarray(objects)
        for obj in np.unique(objects):
            sel = np.flatnonzero(objects == obj)
            if self.copies == 1:
                slots = self._slots(int(obj), len(sel))
                for key in self.keys:
                    self.arrays[key][obj, slots] = episodes[key][sel]
                continue
            for i in sel:  # one ring-index call per episode, as replay_buffer.py:47
                slots = self._slots(int(obj), self.copies)
                for key in self.keys:
                    self.arrays[key][obj, slots] = episodes[key][i]

    def sample(self, batch_per_object: int, future_p: float, reward_fn: RewardFn) -> dict[str, np.ndarray]:
        """``batch_per_object`` transitions from each object (rows grouped by object; ``obj`` says which)."""
        if np.any(self.sizes == 0):
            raise RuntimeError("every object needs at least one stored episode before sampling")
        obj = np.repeat(np.arange(self.n_objects), batch_per_object)
        episode = (self.rng.random(len(obj)) * self.sizes[obj]).astype(np.int64)
        t = self.rng.integers(0, self.horizon, len(obj))
        out = her_batch(self.arrays, (obj, episode), t, future_p, self.rng, reward_fn)
        out["obj"] = obj
        return out

    def save(self, path: Path) -> None:
        """Write the episodes, sizes and sampler state (atomically)."""
        buf = io.BytesIO()
        np.savez(
            buf,
            sizes=self.sizes,
            rng=np.frombuffer(repr(self.rng.bit_generator.state).encode(), np.uint8),
            **self.arrays,
        )
        atomic_write_bytes(path, buf.getvalue())

    def load(self, path: Path) -> None:
        """Read what :meth:`save` wrote (shapes must match this buffer's)."""
        import ast

        with np.load(path) as data:
            for key in self.keys:
                if key not in data:
                    raise ValueError(f"{path}: no {key!r} array, this run needs one; resume with the same config")
                if data[key].shape != self.arrays[key].shape:
                    raise ValueError(
                        f"{path}: {key} has shape {data[key].shape}, this run needs "
                        f"{self.arrays[key].shape}; resume with the same config"
                    )
                self.arrays[key][...] = data[key]
            sizes = np.asarray(data["sizes"])
            if sizes.shape != self.sizes.shape or sizes.min() < 0 or sizes.max() > self.episodes:
                raise ValueError(f"{path}: episode counts {sizes.tolist()[:4]} do not fit this buffer")
            self.sizes[...] = sizes
            state = ast.literal_eval(bytes(data["rng"]).decode())
            if not isinstance(state, dict):
                raise ValueError(f"{path}: the sampler state is not a generator state")
            self.rng.bit_generator.state = state


def sample_new_episodes(
    episodes: dict[str, np.ndarray], n: int, future_p: float, rng: np.random.Generator, reward_fn: RewardFn
) -> dict[str, np.ndarray]:
    """``n`` HER transitions from freshly collected episodes (the original's normaliser update)."""
    count = len(episodes["actions"])
    horizon = episodes["actions"].shape[1]
    rows = (rng.integers(0, count, n),)
    return her_batch(episodes, rows, rng.integers(0, horizon, n), future_p, rng, reward_fn)
