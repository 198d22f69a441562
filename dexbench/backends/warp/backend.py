"""``WarpBackend``: every sub-env a world of one MuJoCo Warp model, each world running its own object's mesh.

Not bit-exact (:attr:`WarpBackend.bit_exact` is False): MuJoCo Warp runs in float32 with its own collision
and solver kernels, so trajectories agree with the ``cpu`` backend within a tolerance (``docs/warp.md``), not
bit for bit. Rewards, success and infos are computed by the vector env from the observations, as on ``cpu``.

Resets run the task's samplers on the host, per sub-env with its own RNG and in the ``cpu`` backend's order
(every attempt's ``task.sample_pose`` and penetration lift on the object's own host model, then the goal
draws), so the placed poses are the ``cpu`` backend's; the settle steps run on the device. A call that
advances only some worlds steps all of them and puts the others' state back (MuJoCo Warp steps every world).
"""

from __future__ import annotations

import os
from concurrent.futures import ThreadPoolExecutor
from typing import Any

import mujoco
import mujoco_warp as mjw
import numpy as np
import warp as wp

from dexbench.backends.warp import kernels
from dexbench.backends.warp.model import WORLD_FIELDS, WorldModel
from dexbench.backends.warp.options import positive_int, resolve
from dexbench.envs import reset_stages as stages
from dexbench.envs.hand_env import reset_error
from dexbench.layout import hand_columns
from dexbench.scene_cache import ObjectSim
from dexbench.tasks.base import TaskConfig, TaskSpec

#: Data fields that make a world's state (``mjSTATE_INTEGRATION`` less the applied forces, which stay zero).
STATE_FIELDS = ("qpos", "qvel", "act", "ctrl", "qacc_warmstart", "mocap_pos", "mocap_quat", "time")
#: Constraint rows per contact: the pyramidal cone of a condim-4 contact.
ROWS_PER_CONTACT = 6
#: Object pieces a world's hand is assumed to touch at once when the buffers are sized.
PIECES_IN_REACH = 8
#: Host threads that place resetting worlds (``mj_forward`` releases the GIL), and the fewest rows per thread.
PLACE_THREADS = max(1, min(8, os.cpu_count() or 1))
PLACE_CHUNK = 64
#: Which buffer an overflow bit of MuJoCo Warp (``OverflowType``) asks to raise.
OVERFLOW_FIELDS = {
    int(mjw.OverflowType.BROADPHASE): "nconmax",
    int(mjw.OverflowType.NARROWPHASE): "nconmax",
    int(mjw.OverflowType.CCD): "nconmax",
    int(mjw.OverflowType.NEFC): "njmax",
    int(mjw.OverflowType.NJMAX_NNZ): "njmax",
}


class BufferOverflow(RuntimeError):
    """A fixed contact or constraint buffer of the warp backend overflowed (the message names the option)."""


def default_device() -> str:
    """``"cuda:0"`` where Warp sees a GPU, else ``"cpu"``."""
    wp.init()
    return "cuda:0" if wp.is_cuda_available() else "cpu"


class WarpBackend:
    """Sub-envs as the worlds of one MuJoCo Warp model holding every object of the env.

    Args:
        num_envs: sub-envs N (worlds).
        task: the task family (its samplers run the resets).
        config: the task's config.
        nthread: unused (the device runs every world); kept for the backend constructor's signature.
        one_object: unused (one model serves one object or many).
        device: Warp device (``"cpu"``, ``"cuda:0"``, ...); see :mod:`dexbench.backends.warp.options`.
        objects: names of every object the env may run (the model is built once for all of them); without it,
            the model holds the objects assigned so far and is rebuilt when a new one is assigned.
        nconmax: contacts per world (``naconmax = N * nconmax``); default sized from the objects.
        njmax: constraint rows per world; default sized from the objects.
        graph: replay the substeps as one CUDA graph (CUDA devices only; default on).
    """

    name = "warp"
    bit_exact = False
    supports_device_steps = True

    def __init__(
        self,
        num_envs: int,
        task: TaskSpec,
        config: TaskConfig,
        nthread: int = 1,
        one_object: bool = False,
        *,
        device: str | None = None,
        objects: list[str] | None = None,
        nconmax: int | None = None,
        njmax: int | None = None,
        graph: bool | None = None,
    ) -> None:
        self.num_envs, self.task, self.config = int(num_envs), task, config
        wp.init()
        self.device = str(wp.get_device(resolve("device", device) or default_device()))
        self._nconmax = positive_int("nconmax", resolve("nconmax", nconmax))
        self._njmax = positive_int("njmax", resolve("njmax", njmax))
        use_graph = resolve("graph", graph)
        self._graph = wp.get_device(self.device).is_cuda and str(use_graph if use_graph is not None else 1) not in (
            "0",
            "False",
            "false",
        )
        self._planned = list(resolve("objects", objects) or [])
        self.goals = np.tile(np.array([1.0, 0.0, 0.0, 0.0]), (self.num_envs, 1))
        self._start_quat = self.goals.copy()  # each row's accepted attempt's drawn orientation (the goal's start)
        self._sims: dict[str, ObjectSim] = {}
        self.columns = hand_columns(())  # the hand's observation columns, set by plan()
        self._object_of: list[str | None] = [None] * self.num_envs
        self._world_object = np.full(self.num_envs, -1, dtype=np.int32)
        self._ctrl: np.ndarray | None = None
        self._started = np.zeros(self.num_envs, dtype=bool)
        self._scratch: dict[tuple[int, str], mujoco.MjData] = {}
        self._pool: ThreadPoolExecutor | None = None
        self.world: WorldModel | None = None
        self.m: Any = None
        self.d: Any = None
        self.nconmax = self.njmax = 0
        self.builds = 0
        self._graphs: dict[int, Any] = {}
        self._rows_dirty = True
        self._columns: Any = None  # the observation's qpos/qvel columns on the device (observation_torch)

    # ------------------------------------------------------------------------------------------ model
    def assign(self, index: int, sim: ObjectSim) -> None:
        """Sub-env ``index`` runs ``sim``'s object from its next reset on."""
        self._sims.setdefault(sim.name, sim)
        if self._object_of[index] != sim.name:
            self._object_of[index] = sim.name
            self._rows_dirty = True

    def plan(self, sims: list[ObjectSim]) -> None:
        """Every object the env may run (its fixed objects or its pool): the model is built once for all of them."""
        for sim in sims:
            self._sims.setdefault(sim.name, sim)
        self.columns = hand_columns(self._sims.values())  # every scene has one hand
        self._planned = list(dict.fromkeys([*self._planned, *(s.name for s in sims)]))

    def _ensure_model(self) -> None:
        """Build (or grow) the world model so that it holds every assigned object."""
        assigned = [name for name in dict.fromkeys(self._object_of) if name is not None]
        if self.world is not None and all(name in self.world.index for name in assigned):
            return
        known = list(self.world.names) if self.world is not None else []
        for name in self._planned:
            if name not in self._sims and self._sims:
                # planned objects compile with the env's collision mode (that of any assigned one)
                self._sims[name] = _like(next(iter(self._sims.values())), name, self.config.spawn_clearance)
        names = list(dict.fromkeys([*known, *self._planned, *assigned]))
        state = self._host_state() if self.d is not None else None
        self._build(WorldModel([self._sims[n] for n in names]))
        if state is not None:
            self._push_state(state, np.ones(self.num_envs, dtype=bool))

    def _build(self, world: WorldModel) -> None:
        """Put ``world``'s model and data on the device, with fixed contact and constraint buffers."""
        self.world, n = world, self.num_envs
        host = world.model
        with wp.ScopedDevice(self.device):
            self.m = mjw.put_model(host, batch_sizes=dict.fromkeys(WORLD_FIELDS, n))
            self.nconmax, self.njmax = self._buffer_sizes()
            self.d = mjw.make_data(host, nworld=n, nconmax=self.nconmax, njmax=self.njmax)
            self._tables = {f: wp.array(world.table(f), dtype=getattr(self.m, f).dtype) for f in WORLD_FIELDS}
            self._obj = wp.zeros(n, dtype=int)
            self._advance = wp.zeros(n, dtype=int)
            self._saved = {f: wp.empty_like(getattr(self.d, f)) for f in STATE_FIELDS}
        self._graphs.clear()
        self._columns = None
        self.builds += 1
        self._rows_dirty = True
        if self._ctrl is None:
            self._ctrl = np.tile(next(iter(self._sims.values())).ctrl_center, (n, 1))

    def _buffer_sizes(self) -> tuple[int, int]:
        """(contacts, constraint rows) per world: given, or sized from the hand's and the pieces' pair count.

        The broadphase pairs that can occur are the hand's own plus hand x piece for at most
        :data:`PIECES_IN_REACH` pieces; each may make two contacts, each contact :data:`ROWS_PER_CONTACT` rows,
        plus two rows per joint and tendon limit.
        """
        host, world = self.world.model, self.world
        pairs = np.asarray(
            self.m.nxn_geom_pair_filtered.numpy()
            if hasattr(self.m.nxn_geom_pair_filtered, "numpy")
            else self.m.nxn_geom_pair_filtered
        ).reshape(-1, 2)
        piece = np.isin(pairs, world.piece_geoms).any(axis=1)
        per_piece = int(piece.sum()) // max(1, world.pieces)
        bound = int((~piece).sum()) + per_piece * min(world.pieces, PIECES_IN_REACH)
        nconmax = self._nconmax or _round_up(2 * bound, 16)
        limits = 2 * (host.njnt + host.ntendon) + 6 * host.neq
        njmax = self._njmax or _round_up(ROWS_PER_CONTACT * bound + limits, 16)
        return nconmax, njmax

    def _sync_rows(self) -> None:
        """Each world's object index and per-world mesh and mass rows (after assignments changed)."""
        if not self._rows_dirty:
            return
        index = self.world.index
        self._world_object = np.array([index[n] if n is not None else 0 for n in self._object_of], dtype=np.int32)
        with wp.ScopedDevice(self.device):
            self._obj.assign(self._world_object)
            for field in WORLD_FIELDS:
                out, table = kernels.as_rows(getattr(self.m, field)), kernels.as_rows(self._tables[field])
                wp.launch(kernels.gather_rows, dim=out.shape, inputs=[table, self._obj], outputs=[out])
        self._rows_dirty = False

    # ------------------------------------------------------------------------------------------ state
    def _host_state(self) -> dict[str, np.ndarray]:
        return {f: getattr(self.d, f).numpy() for f in STATE_FIELDS}

    def _push_state(self, state: dict[str, np.ndarray], rows: np.ndarray) -> None:
        """Write ``state``'s ``rows`` (bool mask) into the device data (the other rows keep theirs)."""
        every = bool(rows.all())
        for field in STATE_FIELDS:
            target = getattr(self.d, field)
            if not target.size:
                continue
            current = target.numpy()
            value = state[field] if every else np.where(_expand(rows, current.ndim), state[field], current)
            target.assign(np.ascontiguousarray(value, dtype=current.dtype))

    def _step_worlds(self, advance: np.ndarray, nstep: int) -> None:
        """Advance the worlds of the bool mask ``advance`` by ``nstep`` substeps (the others keep their state)."""
        if not nstep or not advance.any():
            return
        every = bool(advance.all())
        with wp.ScopedDevice(self.device):
            if not every:
                for f in STATE_FIELDS:
                    wp.copy(self._saved[f], getattr(self.d, f))
                self._advance.assign(advance.astype(np.int32))
            self.d.overflow.zero_()
            self._substeps(nstep)
            if not every:
                for f in STATE_FIELDS:
                    live = getattr(self.d, f)
                    if live.size:
                        saved, rows = kernels.as_rows(self._saved[f]), kernels.as_rows(live)
                        wp.launch(kernels.keep_rows, dim=rows.shape, inputs=[self._advance, saved], outputs=[rows])
        self._check_overflow()

    def _substeps(self, nstep: int) -> None:
        if not self._graph:
            for _ in range(nstep):
                mjw.step(self.m, self.d)
            return
        graph = self._graphs.get(nstep)
        if graph is None:
            mjw.step(self.m, self.d)  # loads every module before the capture
            with wp.ScopedCapture() as capture:
                for _ in range(nstep):
                    mjw.step(self.m, self.d)
            graph = self._graphs[nstep] = capture.graph
            self.d.overflow.zero_()  # the warm-up step and the capture's replay below count once
        wp.capture_launch(graph)

    def _check_overflow(self) -> None:
        """Raise :class:`BufferOverflow` naming the option to raise if any world overflowed a buffer."""
        bits = int(np.bitwise_or.reduce(self.d.overflow.numpy()))
        if not bits:
            return
        raise_ = sorted({name for bit, name in OVERFLOW_FIELDS.items() if bits & bit}) or ["nconmax", "njmax"]
        sizes = {"nconmax": self.nconmax, "njmax": self.njmax}
        detail = ", ".join(f"{name}={sizes[name]} per world" for name in raise_)
        raise BufferOverflow(
            f"warp backend: contact/constraint buffer overflow ({detail}; MuJoCo Warp overflow bits {bits:#x}); "
            f"raise {' and '.join(raise_)} (WarpBackend({raise_[0]}=...), warp_options({raise_[0]}=...) or "
            f"DEXBENCH_WARP_{raise_[0].upper()})"
        )

    # ------------------------------------------------------------------------------------------ run
    def run(self, resetting: np.ndarray, stepping: np.ndarray, rngs: list[np.random.Generator | None]) -> None:
        """Reset the ``resetting`` rows (host draws, device settle), then step the ``stepping`` rows."""
        self._ensure_model()
        self._sync_rows()
        if resetting.any():
            self._reset(np.flatnonzero(resetting), rngs)
        if stepping.any():
            with wp.ScopedDevice(self.device):
                self.d.ctrl.assign(self._ctrl.astype(np.float32))
            self._step_worlds(stepping, self.config.n_substeps)

    def _reset(self, rows: np.ndarray, rngs: list[np.random.Generator | None]) -> None:
        """The task's reset of ``rows`` (sorted): placement per attempt, settle on the device, goals."""
        cfg, task = self.config, self.task
        state = self._host_state()
        pending = rows
        for _ in range(cfg.max_reset_attempts):
            placed = self._place_rows(pending, rngs, state)
            if placed.size:
                mask = np.zeros(self.num_envs, dtype=bool)
                mask[placed] = True
                self._push_state(state, mask)
                self._step_worlds(mask, cfg.n_substeps * cfg.settle_steps)
                state = self._host_state()
                rested = placed[self._rested(state, placed)]
            else:
                rested = placed
            pending = np.setdiff1d(pending, rested)
            if not pending.size:
                break
        else:
            first = int(pending[0])
            raise reset_error(f"sub-env {first} ({self._object_of[first]})", self._sims[self._object_of[first]], cfg)
        for r in rows.tolist():
            sim = self._sims[self._object_of[r]]
            self.goals[r] = task.sample_goal(rngs[r], cfg, self._start_quat[r])
            state["mocap_pos"][r, sim.indices.mocap] = sim.marker_pos
            state["mocap_quat"][r, sim.indices.mocap] = self.goals[r]
        mask = np.zeros(self.num_envs, dtype=bool)
        mask[rows] = True
        self._push_state(state, mask)
        self._started[rows] = True

    def _place_rows(
        self, rows: np.ndarray, rngs: list[np.random.Generator | None], state: dict[str, np.ndarray]
    ) -> np.ndarray:
        """One attempt for each of ``rows``: the placed ones (sorted). Many rows: chunks on host threads.

        Each row draws from its own RNG only, so which thread places it never changes its draws.
        """
        chunks = np.array_split(rows, max(1, min(PLACE_THREADS, rows.size // PLACE_CHUNK)))

        def place(lane: int, chunk: np.ndarray) -> list[int]:
            return [r for r in chunk.tolist() if self._place(lane, r, rngs[r], state)]

        if len(chunks) == 1:
            return np.array(place(0, rows), dtype=np.int64)
        if self._pool is None:
            self._pool = ThreadPoolExecutor(PLACE_THREADS, "dexbench-warp-place")
        futures = [self._pool.submit(place, lane, chunk) for lane, chunk in enumerate(chunks)]
        return np.array(sorted(r for f in futures for r in f.result()), dtype=np.int64)

    def _place(self, lane: int, row: int, rng: np.random.Generator, state: dict[str, np.ndarray]) -> bool:
        """One attempt's draws and placement of ``row`` on its object's host model (into ``state``)."""
        sim = self._sims[self._object_of[row]]
        sample = self.task.sample_pose(rng, self.config, sim.spawn)
        data = self._scratch.get((lane, sim.name))
        if data is None:
            data = self._scratch[(lane, sim.name)] = mujoco.MjData(sim.model)
        mujoco.mj_resetData(sim.model, data)
        if not stages.place_object(sim.model, data, sim.indices, sample, self.config):
            return False
        self._start_quat[row] = sample.quat
        state["qpos"][row] = data.qpos
        state["qvel"][row] = 0.0
        state["act"][row] = data.act
        state["qacc_warmstart"][row] = 0.0
        state["time"][row] = 0.0
        state["mocap_pos"][row] = data.mocap_pos
        state["mocap_quat"][row] = data.mocap_quat
        state["ctrl"][row] = sim.ctrl_center
        self._ctrl[row] = sim.ctrl_center
        return True

    def _rested(self, state: dict[str, np.ndarray], rows: np.ndarray) -> np.ndarray:
        """Which of ``rows`` came to rest, by the ``cpu`` backend's rule (``reset_stages.settled``).

        Finite state, the object's centre of mass above ``drop_height``, and the object no deeper in the hand
        than ``SETTLED_PENETRATION_SHARE`` of ``max_penetration``: each settled world's state on its object's own
        host model, its contacts from one ``mj_forward`` (the ``cpu`` backend reads its last settle substep's).
        """
        rested = np.zeros(len(rows), dtype=bool)
        for k, row in enumerate(rows.tolist()):
            sim = self._sims[self._object_of[row]]
            data = self._scratch.get((0, sim.name))
            if data is None:
                data = self._scratch[(0, sim.name)] = mujoco.MjData(sim.model)
            _load_row(data, state, row)
            if not (np.isfinite(data.qpos).all() and np.isfinite(data.qvel).all()):
                continue
            mujoco.mj_forward(sim.model, data)
            rested[k] = stages.settled(data, sim.indices, self.config)
        return rested

    def write_controls(self, ctrl: np.ndarray, rows: np.ndarray) -> None:
        """Set the controls of the rows in the bool mask ``rows`` (sent to the device with the next step)."""
        if self._ctrl is None:
            self._ctrl = np.zeros((self.num_envs, ctrl.shape[1]))
        self._ctrl[rows] = ctrl[rows]

    # ------------------------------------------------------------------------------------------ observe
    def observe(self) -> tuple[dict[str, np.ndarray], np.ndarray]:
        """Observation arrays of every sub-env (the hand's layout order, float64 from the device's float32)."""
        n, c = self.num_envs, self.columns
        observation, height = np.zeros((n, c.dim)), np.zeros(n)
        if self.d is not None and self._sims:
            parts = next(iter(self._sims.values())).slices
            qpos = self.d.qpos.numpy().astype(np.float64)
            qvel = self.d.qvel.numpy().astype(np.float64)
            observation[:, c.hand_qpos] = qpos[:, parts.hand_qpos]
            observation[:, c.hand_qvel] = qvel[:, parts.hand_qvel]
            observation[:, c.object_qpos] = qpos[:, parts.object_qpos]
            observation[:, c.object_qvel] = qvel[:, parts.object_qvel]
            height = np.where(self._started, qpos[:, parts.object_qpos.start + 2], 0.0)
            observation[~self._started] = 0.0
        quat = observation[:, c.object_quat].copy()
        return {"observation": observation, "achieved_goal": quat, "desired_goal": self.goals.copy()}, height

    def observe_torch(self) -> dict[str, Any]:
        """The observation as torch tensors on the device (float32; ``observation`` gathered on the device)."""
        observation = self.observation_torch()
        with wp.ScopedDevice(self.device):
            goals = wp.to_torch(wp.array(self.goals.astype(np.float32)))
        quat = observation[:, self.columns.object_quat]
        return {"observation": observation, "achieved_goal": quat, "desired_goal": goals}

    def observation_torch(self) -> Any:
        """The ``observation`` array (N, obs dim) as a float32 torch tensor on the device: one gather, no host copy."""
        c = self.columns
        if self._columns is None:
            parts = next(iter(self._sims.values())).slices
            nq = self.world.model.nq
            columns = np.zeros(c.dim, dtype=np.int32)
            columns[c.hand_qpos] = np.arange(parts.hand_qpos.start, parts.hand_qpos.stop)
            columns[c.hand_qvel] = nq + np.arange(parts.hand_qvel.start, parts.hand_qvel.stop)
            columns[c.object_qpos] = np.arange(parts.object_qpos.start, parts.object_qpos.stop)
            columns[c.object_qvel] = nq + np.arange(parts.object_qvel.start, parts.object_qvel.stop)
            with wp.ScopedDevice(self.device):
                self._columns = wp.array(columns)
        with wp.ScopedDevice(self.device):
            out = wp.empty((self.num_envs, c.dim), dtype=float)
            wp.launch(
                kernels.gather_columns, dim=out.shape, inputs=[self.d.qpos, self.d.qvel, self._columns], outputs=[out]
            )
            return wp.to_torch(out)

    def step_torch(self, ctrl: Any) -> None:
        """One control step of every world with controls from a float32 torch tensor (N, nu) on the device.

        For a trainer that keeps its networks on the device: nothing goes through the host. The overflow flags
        are not read here; call :meth:`start_device_steps` before a run of these steps and
        :meth:`check_overflow` after it.
        """
        with wp.ScopedDevice(self.device):
            wp.copy(self.d.ctrl, wp.from_torch(ctrl.contiguous(), dtype=wp.float32))
            self._substeps(self.config.n_substeps)

    def start_device_steps(self) -> None:
        """Clear the overflow flags before a run of :meth:`step_torch` calls (they collect until checked)."""
        self._ensure_model()
        self._sync_rows()
        with wp.ScopedDevice(self.device):
            self.d.overflow.zero_()

    def check_overflow(self) -> None:
        """Raise :class:`BufferOverflow` if any world overflowed a buffer since the flags were last cleared."""
        self._check_overflow()

    def get_data(self, index: int) -> mujoco.MjData:
        """A fresh MjData of sub-env ``index``'s own object scene with its state and ``mj_forward`` run on it."""
        sim = self._sims[self._object_of[int(index)]]
        data = mujoco.MjData(sim.model)
        _load_row(data, self._host_state(), int(index))
        mujoco.mj_forward(sim.model, data)
        return data

    def load_data(self, index: int, data: mujoco.MjData) -> None:
        """Put a host ``MjData``'s state (of sub-env ``index``'s object scene) into world ``index``."""
        state = self._host_state()
        for field in STATE_FIELDS:
            state[field][int(index)] = data.time if field == "time" else getattr(data, field)
        rows = np.zeros(self.num_envs, dtype=bool)
        rows[int(index)] = True
        self._push_state(state, rows)
        self._ctrl[int(index)] = data.ctrl
        self._started[int(index)] = True

    def memory_per_world(self) -> float:
        """Bytes of device data per world (every ``Data`` array, over the world count)."""
        total = sum(getattr(v, "capacity", 0) or 0 for v in vars(self.d).values() if isinstance(v, wp.array))
        return total / self.num_envs

    def close(self) -> None:
        """Drop the device model and data."""
        self.m = self.d = None
        self._graphs.clear()
        self._scratch.clear()
        if self._pool is not None:
            self._pool.shutdown(wait=True)
            self._pool = None


def _like(sim: ObjectSim, name: str, clearance: float) -> ObjectSim:
    """``name``'s :class:`ObjectSim` with ``sim``'s collision mode and spawn clearance ``clearance``."""
    from dexbench.scene_cache import object_sim

    return object_sim(name, sim.object_model.geometry.collision, clearance)


def _expand(rows: np.ndarray, ndim: int) -> np.ndarray:
    return rows.reshape((-1,) + (1,) * (ndim - 1))


def _round_up(value: int, multiple: int) -> int:
    return -(-int(value) // multiple) * multiple


def _load_row(data: mujoco.MjData, state: dict[str, np.ndarray], row: int) -> None:
    """Put world ``row``'s state (host arrays of :data:`STATE_FIELDS`) into a host ``MjData`` of its object."""
    for field in STATE_FIELDS:
        value = state[field][row]
        if field == "time":
            data.time = float(value)
        elif np.size(value):
            getattr(data, field)[:] = value
