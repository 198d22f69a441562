"""What an object's replay buffer holds under the ``paper`` preset, from the buffer arithmetic alone (no training).

Drives :class:`baselines.episodes.EpisodeReplay` with episodes that carry only their own label, cycle after cycle
with the ``paper`` preset's sizes, and reports at each cycle's updates (after the cycle's episodes are stored):
the distinct episodes the buffer holds, their effective number (``1 / sum(w ** 2)`` over the episodes' shares
``w`` of the slots: the number of equally weighted episodes with the same spread) and the share of samples (a
sample draws a filled slot uniformly, so the share of slots) whose episode is from the current cycle and from
the last three. Two storage rules: ``original`` (each episode in ``T + 1`` slots, the original's
``replay_buffer.py:45-52``) and ``once`` (dexbench's default).

Run ``python -m benchmarks.studies.replay_study`` (``--json`` for a machine-readable table).
"""

from __future__ import annotations

import argparse
import json
import sys
from dataclasses import asdict, dataclass

import numpy as np

from baselines.configs import BUDGETS
from baselines.episodes import EpisodeReplay

HORIZON = 100
#: Training objects of the multi-task variants (the original's ``ALL_TRAIN``).
MULTITASK_OBJECTS = 85


@dataclass(frozen=True)
class BufferFigures:
    """Steady-state contents of one object's buffer, averaged over the measured cycles."""

    setting: str
    storage: str
    slots: int
    episodes_per_cycle: int
    distinct_episodes: float
    effective_episodes: float
    share_current_cycle: float
    share_last_3_cycles: float


def simulate(
    capacity: int, episodes_per_cycle: int, copies: int, cycles: int, seed: int = 0, horizon: int = HORIZON
) -> tuple[float, float, float, float]:
    """(distinct episodes, effective episodes, share from the current cycle, from the last 3) of one buffer.

    Averaged over ``cycles`` cycles, each measured right after that cycle's store, once the buffer is full and
    ten more cycles have passed (the steady state).
    """
    warmup = -(-(capacity // horizon) // (episodes_per_cycle * copies)) + 10
    replay = EpisodeReplay(1, horizon, {"obs": 1, "goal": 1, "action": 1}, capacity, seed, copies_per_episode=copies)
    zeros = {
        "obs": np.zeros((episodes_per_cycle, horizon + 1, 1), np.float32),
        "ag": np.zeros((episodes_per_cycle, horizon + 1, 1), np.float32),
        "g": np.zeros((episodes_per_cycle, horizon, 1), np.float32),
        "actions": np.zeros((episodes_per_cycle, horizon, 1), np.float32),
    }
    objects = np.zeros(episodes_per_cycle, np.int64)
    distinct, effective, current, last3 = [], [], [], []
    for cycle in range(warmup + cycles):
        labels = cycle * episodes_per_cycle + np.arange(episodes_per_cycle)
        zeros["obs"][:, :, 0] = labels[:, None]
        replay.store(objects, zeros)
        if cycle < warmup:
            continue
        held = replay.arrays["obs"][0, : replay.sizes[0], 0, 0].astype(np.int64)
        born = held // episodes_per_cycle
        counts = np.unique(held, return_counts=True)[1]
        distinct.append(len(counts))
        effective.append(1.0 / float(np.sum(np.square(counts / counts.sum()))))
        current.append(float(np.mean(born == cycle)))
        last3.append(float(np.mean(born >= cycle - 2)))
    return float(np.mean(distinct)), float(np.mean(effective)), float(np.mean(current)), float(np.mean(last3))


def paper_figures(cycles: int = 50, seed: int = 0) -> list[BufferFigures]:
    """The ``paper`` multi-task (85 objects) and oracle buffers and the ``lite`` multi-task's, both storage rules.

    The ``lite`` multi-task buffer (10 objects) is the one ``benchmarks/studies/replay_comparison.py`` trains with.
    """
    paper, lite = BUDGETS["paper"].configs, BUDGETS["lite"].configs["multitask"]
    lite_objects = lite.num_envs  # one env per Lite training object
    settings = (
        (
            "multitask",
            paper["multitask"].buffer_capacity(MULTITASK_OBJECTS),
            paper["multitask"].rollouts_per_cycle // MULTITASK_OBJECTS,
        ),
        ("oracle", paper["oracle"].buffer_capacity(1), paper["oracle"].rollouts_per_cycle),
        ("lite multitask", lite.buffer_capacity(lite_objects), lite.rollouts_per_cycle // lite_objects),
    )
    rows = []
    for setting, capacity, per_cycle in settings:
        for storage, copies in (("original", HORIZON + 1), ("once", 1)):
            rows.append(
                BufferFigures(
                    setting,
                    storage,
                    capacity // HORIZON,
                    per_cycle,
                    *simulate(capacity, per_cycle, copies, cycles, seed),
                )
            )
    return rows


def main(argv: list[str] | None = None) -> int:
    """``python -m benchmarks.studies.replay_study``: print the table."""
    p = argparse.ArgumentParser(prog="python -m benchmarks.studies.replay_study", description=__doc__.splitlines()[0])
    p.add_argument("--cycles", type=int, default=50, help="steady-state cycles measured (default 50)")
    p.add_argument("--seed", type=int, default=0)
    p.add_argument("--json", action="store_true", help="print JSON rows")
    args = p.parse_args(argv)
    if args.cycles < 1:
        p.error(f"--cycles must be >= 1, got {args.cycles}")
    rows = paper_figures(args.cycles, args.seed)
    if args.json:
        print(json.dumps([asdict(r) for r in rows], indent=1))
        return 0
    print(
        "| setting | storage | slots | episodes per cycle | distinct episodes | effective episodes | "
        "from current cycle | from last 3 |"
    )
    print("|---|---|---|---|---|---|---|---|")
    for r in rows:
        print(
            f"| {r.setting} | {r.storage} | {r.slots} | {r.episodes_per_cycle} | {r.distinct_episodes:.1f} | "
            f"{r.effective_episodes:.1f} | "
            f"{100 * r.share_current_cycle:.1f}% | {100 * r.share_last_3_cycles:.1f}% |"
        )
    return 0


if __name__ == "__main__":
    sys.exit(main())
