"""Reward {0, 1} (dexbench, the paper's text) vs {-1, 0} (the original code): a zero-initialised critic's start.

Usage: ``python -m benchmarks.fidelity.reward_offset [--seeds 100] [--length 14] [--episodes 200]``.

The original's sparse reward is ``success - 1`` (gym 0.17.3 ``manipulate.py`` lines 120-123) and its critic target is
clamped to ``[-1/(1-gamma), 0]`` (geometry-dex ``rl_modules/ddpg_agent.py`` lines 278-279). Optimal values differ
by the constant 1/(1-gamma), so the optimal greedy policy is the same, but a critic that starts at 0 starts at the
*top* of the original's value range (optimistic: actions not yet tried look as good as success) and at the *bottom*
of dexbench's (pessimistic: no signal until the first success). Illustration, measured: tabular Q-learning from
Q = 0 on a chain (start at one end, success = being at the other end; two actions; episodes of 50 steps that never
terminate, bootstrapped through the time limit as both codes do; greedy with random tie-breaks, no other
exploration), gamma 0.98, step size 0.5, targets clamped to each reward's range; the third variant keeps the
original's clamp with the {0, 1} reward (every target clamped to 0: the critic cannot learn). A tabular illustration:
no scene of the original is simulated, so no engine enters.
"""

from __future__ import annotations

import argparse
import random

import numpy as np

GAMMA = 0.98
STEP_SIZE = 0.5
HORIZON = 50

#: name: (reward on failure, reward on success, target clamp low, target clamp high)
VARIANTS = {
    "{-1,0} (original)": (-1.0, 0.0, -1.0 / (1 - GAMMA), 0.0),
    "{0,1} (dexbench)": (0.0, 1.0, 0.0, 1.0 / (1 - GAMMA)),
    "{0,1} + original clamp": (0.0, 1.0, -1.0 / (1 - GAMMA), 0.0),
}


def _greedy(q_row: list[float], rng: random.Random) -> int:
    """The action with the larger value; a fair coin on ties."""
    if q_row[0] != q_row[1]:
        return int(q_row[1] > q_row[0])
    return int(rng.random() < 0.5)


def run(length: int, episodes: int, variant: tuple[float, float, float, float], seed: int) -> tuple[int, bool]:
    """Episodes until the first success (``episodes`` if none) and whether the final greedy policy succeeds."""
    fail, success, lo, hi = variant
    rng = random.Random(seed)
    q = [[0.0, 0.0] for _ in range(length)]
    goal = length - 1
    first = episodes
    for episode in range(episodes):
        state = 0
        for _ in range(HORIZON):
            action = _greedy(q[state], rng)
            nxt = min(max(state + (1 if action else -1), 0), goal)
            reward = success if nxt == goal else fail
            target = min(max(reward + GAMMA * max(q[nxt]), lo), hi)
            q[state][action] += STEP_SIZE * (target - q[state][action])
            if nxt == goal and episode < first:
                first = episode
            state = nxt
    return first, _evaluate(q, length, rng)


def _evaluate(q: list[list[float]], length: int, rng: random.Random) -> bool:
    state = 0
    for _ in range(HORIZON):
        state = min(max(state + (1 if _greedy(q[state], rng) else -1), 0), length - 1)
        if state == length - 1:
            return True
    return False


def summarise(length: int, episodes: int, seeds: int) -> dict[str, tuple[float, float, float]]:
    """Per variant: (median episode of the first success, share of seeds reaching it, greedy success after)."""
    out = {}
    for name, variant in VARIANTS.items():
        results = [run(length, episodes, variant, seed) for seed in range(seeds)]
        first = np.array([r[0] for r in results])
        out[name] = (float(np.median(first)), float(np.mean(first < episodes)), float(np.mean([r[1] for r in results])))
    return out


def main() -> None:
    """Print, per reward variant, the episodes to the first success and the greedy policy's success."""
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--seeds", type=int, default=100)
    parser.add_argument("--length", type=int, default=14, help="chain length (start to success state)")
    parser.add_argument("--episodes", type=int, default=200)
    args = parser.parse_args()
    if args.seeds < 1 or args.length < 2 or args.episodes < 1:
        parser.error("--seeds and --episodes must be >= 1, --length >= 2")
    print(f"chain of {args.length}, {HORIZON}-step episodes, {args.episodes} episodes, {args.seeds} seeds, Q0 = 0:")
    for name, (first, reached, solved) in summarise(args.length, args.episodes, args.seeds).items():
        print(
            f"  {name:24s} first success by episode: median {first:.0f}"
            f" (reached in {reached:.0%} of seeds); greedy policy succeeds after training: {solved:.0%}"
        )


if __name__ == "__main__":
    main()
