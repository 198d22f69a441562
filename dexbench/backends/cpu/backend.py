"""``CpuBackend``: the sub-envs' simulations on ``mujoco.batch``, one batch per object, over thread lanes.

Bit for bit: sub-env ``i``'s trajectory is the single env's for the same seed and actions, at any ``nthread``
(the batched reset reproduces the single env's stages and draws; a batch steps each row as ``mj_step`` does).
"""

from __future__ import annotations

import mujoco
import numpy as np

from dexbench.backends.cpu import batches
from dexbench.backends.cpu.batched_reset import reset_rows
from dexbench.backends.cpu.batches import BatchSet, copy_rows
from dexbench.backends.cpu.lanes import Lanes, Mapper
from dexbench.layout import hand_columns
from dexbench.scene_cache import ObjectSim
from dexbench.tasks.base import TaskConfig, TaskSpec

#: One unit of lane work: an object, its sub-envs to reset, its sub-envs to step (sorted ids).
WorkItem = tuple[str, np.ndarray, np.ndarray]
_NO_ROWS = np.zeros(0, dtype=np.int32)


class CpuBackend:
    """Sub-env rows on ``mujoco.batch`` batches, one per object in use.

    Args:
        num_envs: sub-envs N (rows of every batch).
        task: the task family (its samplers run the resets).
        config: the task's config.
        nthread: threads. With one object for all sub-envs (``one_object``), its batch runs on ``nthread``
            threads (MuJoCo's pool); with several, the objects' single-threaded batches are spread over
            ``nthread`` lanes (:mod:`dexbench.backends.cpu.lanes`). Results do not depend on it.
        one_object: whether every sub-env runs one fixed object.
    """

    name = "cpu"
    bit_exact = True
    supports_device_steps = False

    def __init__(self, num_envs: int, task: TaskSpec, config: TaskConfig, nthread: int, one_object: bool) -> None:
        self.num_envs, self.task, self.config = int(num_envs), task, config
        # one object: its batch's own pool runs all rows; several: single-threaded batches on the lanes (a
        # batch's pool spin-waits for its threads, wasted CPU when a call has fewer rows than threads)
        self.batches = BatchSet(self.num_envs, nthread if one_object else 1, keep_idle=batches.KEEP_IDLE)
        self.lanes: Lanes[WorkItem] = Lanes(nthread, self._work, self._units, key=lambda item: item[0])
        self.goals = np.tile(np.array([1.0, 0.0, 0.0, 0.0]), (self.num_envs, 1))
        self._rngs: list[np.random.Generator | None] = [None] * self.num_envs
        self.columns = hand_columns(())  # the hand's, set by plan()

    def plan(self, sims: list[ObjectSim]) -> None:
        """Learn the hand's observation columns; each sub-env compiles and keeps its object's model on assignment."""
        self.columns = hand_columns(sims)

    def assign(self, index: int, sim: ObjectSim) -> None:
        """Sub-env ``index`` runs ``sim``'s object (its batch is created if needed)."""
        self.batches.assign(index, sim)

    def run(self, resetting: np.ndarray, stepping: np.ndarray, rngs: list[np.random.Generator | None]) -> None:
        """Reset the ``resetting`` rows and step the ``stepping`` rows, object by object over the lanes."""
        self._rngs = rngs
        self.lanes.run(self._items(resetting, stepping))

    def _items(self, resetting: np.ndarray, stepping: np.ndarray) -> list[WorkItem]:
        """Per object in use: its sub-envs to reset and to step."""
        groups = self.batches.groups()
        if not resetting.any() and stepping.all():
            return [(name, _NO_ROWS, rows) for name, rows in groups.items()]
        items = []
        for name, rows in groups.items():
            reset, step = rows[resetting[rows]], rows[stepping[rows]]
            if reset.size or step.size:
                items.append((name, reset, step))
        return items

    def _units(self, item: WorkItem) -> int:
        """Substep rows an item runs: one per stepping row, ``settle_steps + 1`` per resetting row."""
        _, reset, step = item
        return step.size + (self.config.settle_steps + 1) * reset.size

    def _work(self, item: WorkItem, mapper: Mapper) -> None:
        """Reset, then step, one object's sub-envs (on whichever lane runs the item)."""
        name, reset, step = item
        ob = self.batches.batches[name]
        if reset.size:
            rngs = [self._rngs[i] for i in reset.tolist()]
            self.goals[reset] = reset_rows(ob, reset, rngs, self.task, self.config, mapper)
        ob.step(step, self.config.n_substeps)

    def write_controls(self, ctrl: np.ndarray, rows: np.ndarray) -> None:
        """Set the controls of the rows in the bool mask ``rows`` (all rows: one copy per batch)."""
        every = rows.all()
        for name, group in self.batches.groups().items():
            ob = self.batches.batches[name]
            if every and group.size == self.num_envs:
                ob.ctrl[:] = ctrl
                continue
            copy_rows(ob.ctrl, ctrl, group if every else group[rows[group]])

    def observe(self) -> tuple[dict[str, np.ndarray], np.ndarray]:
        """Fresh observation arrays of every sub-env (the hand's layout order) and each object's COM height.

        Every scene has the hand's layout (same state slices; the vector env checks it when it loads an
        object), so each object's batch contributes its rows with three gathers and the columns are assembled
        once. Sub-envs never reset read zeros.
        """
        n, groups = self.num_envs, self.batches.groups()
        if len(groups) == 1 and next(iter(groups.values())).size == n:
            ob = self.batches.batches[next(iter(groups))]
            qpos, qvel, height = ob.qpos, ob.qvel, ob.xipos[:, ob.sim.indices.body, 2]
        else:
            qpos, qvel, height = self._gather_rows(groups)
        parts = next(iter(self.batches.batches.values())).sim.slices if self.batches.batches else None
        c = self.columns
        observation = np.zeros((n, c.dim))
        if parts is not None:
            observation[:, c.hand_qpos] = qpos[:, parts.hand_qpos]
            observation[:, c.hand_qvel] = qvel[:, parts.hand_qvel]
            observation[:, c.object_qpos] = qpos[:, parts.object_qpos]
            observation[:, c.object_qvel] = qvel[:, parts.object_qvel]
        quat = observation[:, c.object_quat].copy()
        return {"observation": observation, "achieved_goal": quat, "desired_goal": self.goals.copy()}, height

    def _gather_rows(self, groups: dict[str, np.ndarray]) -> tuple[np.ndarray, ...]:
        """qpos, qvel rows and object heights of every sub-env, from each object's batch."""
        n = self.num_envs
        first = next(iter(self.batches.batches.values()))
        qpos, qvel, height = np.zeros((n, first.qpos.shape[1])), np.zeros((n, first.qvel.shape[1])), np.zeros(n)
        for name, rows in groups.items():
            ob = self.batches.batches[name]
            copy_rows(qpos, ob.qpos, rows)
            copy_rows(qvel, ob.qvel, rows)
            copy_rows(height, ob.xipos[:, ob.sim.indices.body, 2], rows)
        return qpos, qvel, height

    def get_data(self, index: int) -> mujoco.MjData:
        """A fresh MjData with sub-env ``index``'s state and ``mj_forward`` run on it."""
        name = self.batches.object_of[int(index)]
        ob = self.batches.batches[name]
        data = ob.batch.get_data(int(index))
        mujoco.mj_forward(ob.sim.model, data)
        return data

    def close(self) -> None:
        """Stop the lanes and drop every batch."""
        self.lanes.close()
        self.batches.close()
