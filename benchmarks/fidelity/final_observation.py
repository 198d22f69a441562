"""The original's final-observation bug: how much of its HER training data it touched.

Usage: ``python -m benchmarks.fidelity.final_observation [--samples 1000000] [--seed 0]``.

geometry-dex ``rl_modules/utils.py`` stores, as each episode's last observation and achieved goal (index T = 100;
lines 206-209), ``observation_new`` after the last step; its vector env resets an env when ``done`` (the 100-step
time limit), so that is the *next* episode's first observation (the comment on line 167 says so; ``final_observation``
is kept for the distance metric only). HER (``rl_modules/her.py`` lines 19-34) reads index T as ``ag_next`` of the
last transition and as the relabelled goal whenever ``future_t == T``. This script runs that sampler's index logic
(replay_k = 4, future_p = 0.8, T = 100) and counts the sampled transitions that read index T. It simulates no physics,
so no engine enters.
"""

from __future__ import annotations

import argparse

import numpy as np

T = 100
REPLAY_K = 4


def sample_indices(samples: int, seed: int) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """``t_samples``, HER mask and ``future_t`` exactly as ``her_sampler.sample_her_transitions`` draws them."""
    rng = np.random.default_rng(seed)
    future_p = 1 - (1.0 / (1 + REPLAY_K))
    t_samples = rng.integers(T, size=samples)
    her = rng.uniform(size=samples) < future_p
    future_offset = (rng.uniform(size=samples) * (T - t_samples)).astype(int)
    future_t = t_samples + 1 + future_offset
    return t_samples, her, future_t


def shares(samples: int, seed: int) -> dict[str, float]:
    """Shares of sampled transitions that read index T (the next episode's first observation), by kind."""
    t, her, future_t = sample_indices(samples, seed)
    last = t == T - 1
    goal_from_next = her & (future_t == T)
    return {
        "last": float(last.mean()),
        "last_wrong_reward": float((last & ~her).mean()),  # the real goal scored against the next episode's start
        "goal_from_next": float(goal_from_next.mean()),
        "expected_goal_from_next": 0.8 * sum(1 / k for k in range(1, T + 1)) / T,
        "any": float((last | goal_from_next).mean()),
    }


def main() -> None:
    """Print the shares of sampled transitions that read the next episode's first observation."""
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--samples", type=int, default=1_000_000)
    parser.add_argument("--seed", type=int, default=0)
    args = parser.parse_args()
    if args.samples < 1:
        parser.error("--samples must be >= 1")
    r = shares(args.samples, args.seed)
    print(f"{args.samples} HER samples (T = {T}, replay_k = {REPLAY_K}), seed {args.seed}:")
    print(f"  last transition: obs_next and ag_next are the next episode's first ones: {r['last']:.2%}")
    print(
        "    of which not relabelled, so the reward scores the next episode's start against the real goal:"
        f" {r['last_wrong_reward']:.2%}"
    )
    print(
        f"  relabelled goal taken from the next episode (future_t == T): {r['goal_from_next']:.2%}"
        f" (expected {r['expected_goal_from_next']:.2%})"
    )
    print(f"  any sampled transition reading index T: {r['any']:.2%}")


if __name__ == "__main__":
    main()
