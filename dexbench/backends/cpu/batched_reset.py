"""Batched resets on the CPU backend: placement with the penetration lift, the settle steps and the goal.

The stages are :mod:`dexbench.envs.reset_stages`'s (the single env's) and the random draws the task's, per sub-env in
the same order, so a sub-env's reset is bit-identical to ``DexHandEnv.reset`` for the same RNG state:

1. per attempt: ``task.sample_pose`` (the task's draws), ``mj_resetData`` and ``place_object`` (pose + penetration
   lift: ``mj_forward`` on a lane's scratch MjData, GIL released; the resetting rows are split over the
   lanes when one object resets alone, and the objects are the lanes' units otherwise);
2. the placed states go into their batch rows and settle together: all but the last substep of the
   ``settle_steps`` control steps of zero action in one ``Batch.step(ids=...)`` call per object (the single env's
   ``settle``); each row's last substep runs on scratch data, whose contacts the acceptance reads;
3. ``settled`` (finite state, not dropped, not pressed into the hand), the single env's own test on that scratch
   data; the others try again, bounded per sub-env;
4. ``task.sample_goal`` (the goal's draws), the goal marker's pose, then one ``Batch.forward(ids=...)`` (the
   single env's ``finish``).

The lift reads the contacts, which a batch does not expose (they live in MjData's arena), hence the scratch
MjData; placing costs 1-3 ``mj_forward`` per attempt against ``settle_steps * n_substeps`` steps.
"""

from __future__ import annotations

from collections.abc import Sequence

import mujoco
import numpy as np

from dexbench.backends.cpu.batches import ObjectBatch
from dexbench.backends.cpu.lanes import Mapper, in_turn
from dexbench.envs import reset_stages as stages
from dexbench.envs.hand_env import reset_error
from dexbench.tasks.base import TaskConfig, TaskSpec


def _try_place(
    ob: ObjectBatch, lane: int, row: int, rng: np.random.Generator, task: TaskSpec, cfg: TaskConfig
) -> np.ndarray | None:
    """One attempt's draws and placement of ``row`` on ``lane``'s scratch: its drawn orientation if placed."""
    sim = ob.sim
    sample = task.sample_pose(rng, cfg, sim.spawn)
    scratch = ob.scratch(lane)
    mujoco.mj_resetData(sim.model, scratch)
    if not stages.place_object(sim.model, scratch, sim.indices, sample, cfg):
        return None
    ob.load_scratch(lane, row)
    ob.ctrl[row] = sim.ctrl_center
    return sample.quat


def _settle(ob: ObjectBatch, rows: np.ndarray, cfg: TaskConfig) -> np.ndarray:
    """Settle ``rows`` together; return those whose object came to rest (the single env's ``settled``).

    All but the last settle substep run in one ``Batch.step`` call; each row's last substep runs on scratch data
    (``mj_step``, bit for bit what the batch would compute), whose contacts and positions decide the row exactly
    as the single env decides from its own data after its last substep. The row gets the stepped state back.
    """
    total = cfg.n_substeps * cfg.settle_steps
    if total > 1:
        ob.batch.step(ids=rows, nstep=total - 1)
    model, indices, scratch = ob.sim.model, ob.sim.indices, ob.scratch(0)
    rested = []
    for row in rows.tolist():
        ob.read_row(0, row)
        if total:
            mujoco.mj_step(model, scratch)
            ob.load_scratch(0, row)
        else:
            mujoco.mj_forward(model, scratch)  # the placed state's contacts, as the single env's last forward
        if stages.settled(scratch, indices, cfg):
            rested.append(row)
    return np.asarray(rested, dtype=np.int32)


def reset_rows(
    ob: ObjectBatch,
    rows: np.ndarray,
    rngs: Sequence[np.random.Generator],
    task: TaskSpec,
    cfg: TaskConfig,
    mapper: Mapper = in_turn,
) -> np.ndarray:
    """Reset sorted sub-env ``rows`` of one object's batch with their ``rngs``; return their goals (k, 4).

    ``mapper`` spreads the placements of an attempt over lanes (each lane its own scratch MjData); the settle
    steps run in one ``Batch.step`` call. Raises :class:`~dexbench.envs.hand_env.ResetError` naming the first
    sub-env whose object did not come to rest in ``cfg.max_reset_attempts`` attempts.
    """
    rng_of = dict(zip(rows.tolist(), rngs, strict=True))
    start_of: dict[int, np.ndarray] = {}  # each row's last placed attempt's orientation (the goal's start)

    def place(lane: int, chunk: list[int]) -> list[int]:
        placed = []
        for r in chunk:
            start = _try_place(ob, lane, r, rng_of[r], task, cfg)
            if start is not None:
                start_of[r] = start
                placed.append(r)
        return placed

    pending = rows
    for _ in range(cfg.max_reset_attempts):
        placed = np.asarray(sorted(mapper(place, pending.tolist())), dtype=np.int32)
        rested = _settle(ob, placed, cfg) if placed.size else placed
        pending = np.setdiff1d(pending, rested, assume_unique=True).astype(np.int32)
        if not pending.size:
            break
    else:
        raise reset_error(f"sub-env {int(pending[0])} ({ob.sim.name})", ob.sim, cfg)
    starts = [start_of[r] for r in rows.tolist()]
    return _finish(ob, rows, [rng_of[r] for r in rows.tolist()], starts, task, cfg)


def _finish(
    ob: ObjectBatch,
    rows: np.ndarray,
    rngs: Sequence[np.random.Generator],
    starts: Sequence[np.ndarray],
    task: TaskSpec,
    cfg: TaskConfig,
) -> np.ndarray:
    """Draw each row's goal, pose the goal marker and run ``mj_forward`` on the rows (``stages.finish``)."""
    goals = np.empty((rows.size, 4))
    mocap = ob.sim.indices.mocap
    for k, (row, rng, start) in enumerate(zip(rows.tolist(), rngs, starts, strict=True)):
        goals[k] = task.sample_goal(rng, cfg, start)
        ob.mocap_pos[row, mocap] = ob.sim.marker_pos
        ob.mocap_quat[row, mocap] = goals[k]
    ob.batch.forward(ids=rows)
    return goals
