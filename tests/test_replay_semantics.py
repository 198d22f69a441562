"""The ``paper`` replay buffer against a copy of the original's ``replay_buffer`` (geometry-dex, 2021).

``OriginalReplayBuffer`` below is the original class's ``store_episode``, ``_get_storage_idx`` and ``sample``
(``rl_modules/replay_buffer.py:43-87``) with its episode draw (``rl_modules/her.py:15-22``), written out with one
change: its ``np.random.randint`` is a constructor argument, so both buffers can share one stream of draws. The
trainer stores one episode per call as 2-D arrays (``rl_modules/ddpg_agent.py:136-138``), so ``batch_size`` at
``replay_buffer.py:45`` is ``T + 1`` and every episode fills ``T + 1`` slots.
"""

from __future__ import annotations

import numpy as np
import pytest

from baselines.configs import BUDGETS, CLEAN_CHANGES
from baselines.episodes import EpisodeReplay
from benchmarks.studies.replay_study import simulate


class OriginalReplayBuffer:
    """The original's buffer (see the module doc); ``randint`` replaces ``np.random.randint``."""

    def __init__(self, max_timesteps, obs_size, goal_size, action_size, buffer_size, randint):
        self.T = max_timesteps
        self.size = buffer_size // self.T
        self.current_size = 0
        self.randint = randint
        self.buffers = {
            "obs": np.empty([self.size, self.T + 1, obs_size], dtype=np.float32),
            "ag": np.empty([self.size, self.T + 1, goal_size], dtype=np.float32),
            "g": np.empty([self.size, self.T, goal_size], dtype=np.float32),
            "actions": np.empty([self.size, self.T, action_size], dtype=np.float32),
        }

    def store_episode(self, episode_batch):
        mb_obs, mb_ag, mb_g, mb_actions = episode_batch
        batch_size = mb_obs.shape[0]
        idxs = self._get_storage_idx(inc=batch_size)
        self.buffers["obs"][idxs] = mb_obs
        self.buffers["ag"][idxs] = mb_ag
        self.buffers["g"][idxs] = mb_g
        self.buffers["actions"][idxs] = mb_actions
        return idxs

    def _get_storage_idx(self, inc=None):
        inc = inc or 1
        if self.current_size + inc <= self.size:
            idx = np.arange(self.current_size, self.current_size + inc)
        elif self.current_size < self.size:
            overflow = inc - (self.size - self.current_size)
            idx_a = np.arange(self.current_size, self.size)
            idx_b = self.randint(0, self.current_size, overflow)
            idx = np.concatenate([idx_a, idx_b])
        else:
            idx = self.randint(0, self.size, inc)
        self.current_size = min(self.size, self.current_size + inc)
        if inc == 1:
            idx = idx[0]
        return idx

    def sample_episode_rows(self, batch_size):
        """The rows a sample reads: ``her.py:19`` over the filled slots (``replay_buffer.py:56-61``)."""
        return self.randint(0, self.current_size, batch_size)


class SharedStream:
    """``Generator.integers`` answered from a legacy ``RandomState`` (the original's draws)."""

    def __init__(self, seed: int) -> None:
        self.state = np.random.RandomState(seed)

    def integers(self, low, high, size):
        return self.state.randint(low, high, size)


def _episode(label: float, horizon: int, dims=(3, 2, 4)) -> dict[str, np.ndarray]:
    obs, goal, action = dims
    shapes = {"obs": (horizon + 1, obs), "ag": (horizon + 1, goal), "g": (horizon, goal), "actions": (horizon, action)}
    return {key: np.full((1, *shape), label, np.float32) for key, shape in shapes.items()}


def _pair(horizon: int, slots: int, seed: int = 3) -> tuple[EpisodeReplay, OriginalReplayBuffer]:
    ours = EpisodeReplay(
        1, horizon, {"obs": 3, "goal": 2, "action": 4}, slots * horizon, copies_per_episode=horizon + 1
    )
    ours.rng = SharedStream(seed)
    original = OriginalReplayBuffer(horizon, 3, 2, 4, slots * horizon, SharedStream(seed).integers)
    return ours, original


def test_one_episode_fills_t_plus_one_slots():
    """An episode of T = 100 steps takes 101 slots, each a full copy of it."""
    ours, original = _pair(100, 1176)
    ep = _episode(7.0, 100)
    ours.store(np.zeros(1, np.int64), ep)
    idxs = original.store_episode([ep["obs"][0], ep["ag"][0], ep["g"][0], ep["actions"][0]])
    assert len(idxs) == 101 and original.current_size == 101 == ours.sizes[0]
    for key in ("obs", "ag", "g", "actions"):
        assert np.all(ours.arrays[key][0, :101] == 7.0)
        np.testing.assert_array_equal(ours.arrays[key][0, :101], original.buffers[key][:101])


@pytest.mark.parametrize(("horizon", "slots", "episodes"), [(4, 12, 9), (100, 1176, 40), (5, 7, 6)])
def test_ring_index_and_eviction_match_the_original(horizon, slots, episodes):
    """Same draws, same slots: free slots first, then the overflow over the filled ones, then uniform evictions."""
    ours, original = _pair(horizon, slots)
    for label in range(episodes):
        ep = _episode(float(label), horizon)
        ours.store(np.zeros(1, np.int64), ep)
        original.store_episode([ep["obs"][0], ep["ag"][0], ep["g"][0], ep["actions"][0]])
        assert ours.sizes[0] == original.current_size
        for key in ("obs", "ag", "g", "actions"):
            np.testing.assert_array_equal(
                ours.arrays[key][0, : ours.sizes[0]], original.buffers[key][: original.current_size]
            )


def test_a_cycle_stores_each_objects_episodes_in_order():
    """Several objects in one store: each object's episodes go in collection order, one ring call each."""
    horizon, slots = 4, 12
    ours = EpisodeReplay(
        2, horizon, {"obs": 3, "goal": 2, "action": 4}, slots * horizon, copies_per_episode=horizon + 1
    )
    ours.rng = SharedStream(5)
    originals = [OriginalReplayBuffer(horizon, 3, 2, 4, slots * horizon, SharedStream(5).integers)]
    cycle = [_episode(float(i), horizon) for i in range(6)]
    batch = {k: np.concatenate([e[k] for e in cycle]) for k in cycle[0]}
    ours.store(np.array([0, 0, 0, 1, 1, 1]), batch)  # object-major, as the original's env order (base_agent.py:33-37)
    for ep in cycle[:3]:
        originals[0].store_episode([ep["obs"][0], ep["ag"][0], ep["g"][0], ep["actions"][0]])
    np.testing.assert_array_equal(ours.arrays["obs"][0], originals[0].buffers["obs"])
    assert set(np.unique(ours.arrays["obs"][1, :, 0, 0])) <= {3.0, 4.0, 5.0}


def test_a_sample_returns_episodes_in_proportion_to_their_surviving_copies():
    """A sample draws a filled slot uniformly: only episodes still held, weighted by their copies."""
    horizon, slots = 4, 12
    ours, original = _pair(horizon, slots)
    for label in range(8):
        ep = _episode(float(label), horizon)
        ours.store(np.zeros(1, np.int64), ep)
        original.store_episode([ep["obs"][0], ep["ag"][0], ep["g"][0], ep["actions"][0]])
    held, copies = np.unique(original.buffers["obs"][: original.current_size, 0, 0], return_counts=True)
    ours.rng = np.random.default_rng(0)
    s = ours.sample(20_000, 0.8, lambda ag, g: np.zeros(len(ag), np.float32))
    labels, counts = np.unique(s["obs"][:, 0], return_counts=True)
    np.testing.assert_array_equal(labels, held)
    np.testing.assert_allclose(counts / counts.sum(), copies / copies.sum(), atol=0.015)
    # every sampled transition reads one episode: next obs and relabelled goals carry the same label
    np.testing.assert_array_equal(s["obs_next"][:, 0], s["obs"][:, 0])
    np.testing.assert_array_equal(s["g"][:, 0], s["obs"][:, 0])


def test_the_paper_buffer_figures():
    """The multi-task buffer: ~23 effective episodes, ~72% of samples from the last 3 cycles; oracle ~98.6% new."""
    paper = BUDGETS["paper"].configs
    distinct, effective, current, last3 = simulate(paper["multitask"].buffer_capacity(85), 5, 101, cycles=30)
    assert 50 < distinct < 72 and 20 < effective < 27
    assert 0.70 < last3 < 0.75 and 0.32 < current < 0.38
    *_, current, last3 = simulate(paper["oracle"].buffer_capacity(1), 425, 101, cycles=3)
    assert 0.982 < current < 0.99
    distinct, effective, current, _ = simulate(paper["multitask"].buffer_capacity(85), 5, 1, cycles=3)
    assert distinct == effective == 1176 and current == pytest.approx(5 / 1176)


def test_paper_stores_t_plus_one_copies_and_clean_once():
    for variant in ("oracle", "multitask", "geometry"):
        assert BUDGETS["paper"].configs[variant].original_replay
        assert not BUDGETS["paper"].configs[variant].replace(**CLEAN_CHANGES).original_replay
    assert not BUDGETS["short"].configs["oracle"].original_replay
    with pytest.raises(ValueError, match="copies_per_episode"):
        EpisodeReplay(1, 4, {"obs": 1, "goal": 1, "action": 1}, 40, copies_per_episode=0)


def _cli_config(*argv: str):
    import argparse

    from baselines.cli import _recipe, register

    parser = argparse.ArgumentParser()
    register(parser.add_subparsers())
    args = parser.parse_args(["train", *argv])
    return _recipe(args, 3).config()


def test_cli_clean_and_replay_override():
    paper = _cli_config("multitask", "--budget", "paper")
    assert paper.original_replay and paper.collision == "convex_hull"
    clean = _cli_config("multitask", "--budget", "paper", "--clean")
    assert not clean.original_replay and clean.collision == "coacd" and clean.critic_outputs == 1
    assert (
        _cli_config(
            "oracle", "--object", "cube", "--budget", "paper", "--clean", "--collision", "convex_hull"
        ).collision
        == "convex_hull"
    )
    assert _cli_config("multitask", "--budget", "short", "--replay", "original").original_replay
    assert not _cli_config("multitask", "--budget", "paper", "--replay", "once").original_replay
