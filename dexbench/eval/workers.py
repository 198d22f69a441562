"""Worker processes of the harness: each runs one unit at a time; a lost worker or a hung policy is detected.

The parent hands unit ``k`` to an idle worker over its pipe and waits on every pipe and every worker's process
sentinel at once. A worker that ends without answering (``os._exit``, SIGKILL from the out-of-memory killer,
a segfault) loses its unit: the unit is run once more on a fresh worker, and a second loss fails the
evaluation with a message naming the unit and how its process ended. A policy call that runs longer than
the per-step time limit (:data:`DEFAULT_STEP_TIMEOUT`, ``dexbench eval --step-timeout``) gets its worker
killed and fails the evaluation naming the policy, the unit and the limit. Finished units are reported as
they come, so the caller's progress file holds every unit that finished and nothing else.
"""

from __future__ import annotations

import contextlib
import os
import pickle
import select
import signal
import threading
import time
from collections import deque
from collections.abc import Callable, Iterator
from multiprocessing import get_all_start_methods, get_context
from multiprocessing.connection import wait
from typing import Any

from dexbench.eval.policy import PolicyError

#: Seconds one policy call (``act``, ``act_batch``, ``reset``) may take by default.
DEFAULT_STEP_TIMEOUT = 60.0
#: Seconds a policy factory may take to load its model (imports, weights): this multiple of the step limit.
LOAD_TIMEOUT_FACTOR = 10.0
#: Tries of a unit whose worker process was lost (the first and one retry).
UNIT_TRIES = 2
_POLL_S = 0.2
#: Largest per-step time limit (seconds) a caller may set.
MAX_STEP_TIMEOUT = 86_400.0


class StepTimeout(BaseException):
    """Raised in a policy call that ran past the per-step time limit (in-process evaluations)."""


class StepWatch:
    """The time limit of policy calls: a clock shared with the parent (worker processes), else ``SIGALRM``."""

    def __init__(self) -> None:
        self.clock: Any = None
        self.limit: float | None = None
        self.alarm = False

    def use_clock(self, clock: Any, limit: float | None) -> None:
        """In a worker: publish each call's start and limit in ``clock`` (the parent kills an overdue worker)."""
        self.clock, self.limit = clock, limit

    @contextlib.contextmanager
    def alarms(self, limit: float | None) -> Iterator[None]:
        """In this process (main thread only): interrupt a policy call past ``limit`` seconds with ``SIGALRM``."""
        usable = limit and hasattr(signal, "setitimer") and threading.current_thread() is threading.main_thread()
        if not usable or self.clock is not None:
            yield
            return

        def expired(signum: int, frame: object) -> None:
            raise StepTimeout

        previous = signal.signal(signal.SIGALRM, expired)
        self.alarm, self.limit = True, limit
        try:
            yield
        finally:
            signal.setitimer(signal.ITIMER_REAL, 0)
            signal.signal(signal.SIGALRM, previous)
            self.alarm, self.limit = False, None

    @contextlib.contextmanager
    def call(self, factor: float = 1.0) -> Iterator[None]:
        """Time one policy call (``factor`` times the limit: model loading gets more)."""
        limit = self.limit * factor if self.limit else None
        if limit and self.clock is not None:
            self.clock[1], self.clock[0] = limit, time.monotonic()
            try:
                yield
            finally:
                self.clock[0] = 0.0
        elif limit and self.alarm:
            signal.setitimer(signal.ITIMER_REAL, limit)
            try:
                yield
            finally:
                signal.setitimer(signal.ITIMER_REAL, 0)
        else:
            yield


#: The one watch of this process.
STEP_WATCH = StepWatch()


class UnitLostError(PolicyError):
    """A unit's worker process ended without an answer twice (the policy's code ended or crashed it)."""


def describe_exit(code: int | None) -> str:
    """How a worker process ended, in words: an exit status or the signal that killed it."""
    if code is None:
        return "ended without an exit status"
    if code < 0:
        try:
            name = signal.Signals(-code).name
        except ValueError:
            name = f"signal {-code}"
        hint = " (the out-of-memory killer sends it)" if -code == signal.SIGKILL else ""
        hint = " (a crash in native code)" if -code == signal.SIGSEGV else hint
        return f"was killed by {name}{hint}"
    return f"exited with status {code} without a result"


def _portable(err: BaseException) -> BaseException:
    """``err`` if it survives pickling, else a RuntimeError with its type and first line."""
    try:
        pickle.loads(pickle.dumps(err))
        return err
    except Exception:  # noqa: BLE001 - any unpicklable exception is reported by its text
        first = (str(err).splitlines() or [""])[0][:300]
        return RuntimeError(f"{type(err).__name__}: {first}")


class _Worker:
    def __init__(self, ctx: Any, target: Callable[[Any], Any], step_timeout: float | None) -> None:
        self.conn, child = ctx.Pipe()
        self.clock = ctx.Array("d", 2, lock=False)  # [start of the running policy call (monotonic), its limit]
        self.proc = ctx.Process(
            target=_worker_main,
            args=(child, self.clock, target, os.getpid(), step_timeout),
            daemon=True,
            name="dexbench-eval-worker",
        )
        self.proc.start()
        child.close()
        self.task: tuple[Any, Any, int] | None = None

    def overdue(self) -> float | None:
        """The limit of the running policy call if it has run past it, else ``None``."""
        start, limit = self.clock[0], self.clock[1]
        return limit if start > 0 and limit > 0 and time.monotonic() - start > limit else None

    def stop(self, kill: bool = False) -> None:
        if self.proc.is_alive():
            if kill:
                self.proc.kill()
            else:
                try:
                    self.conn.send(None)
                except OSError:
                    pass
        self.proc.join(timeout=None if kill else 2)
        if self.proc.is_alive():
            self.proc.kill()
            self.proc.join()
        self.conn.close()


def run_in_workers(
    target: Callable[[Any], Any],
    tasks: list[tuple[Any, Any]],
    jobs: int,
    step_timeout: float | None,
    label: Callable[[Any], str],
) -> Iterator[tuple[Any, Any]]:
    """Yield ``(key, target(task))`` as units finish on up to ``jobs`` worker processes (see the module doc).

    ``label(key)`` names a unit in messages. An exception raised in a worker is raised here (the workers
    are stopped first); so is :class:`UnitLostError` or the :class:`PolicyError` of a hung policy.
    """
    ctx = get_context("forkserver" if "forkserver" in get_all_start_methods() else "spawn")  # no fork: threads
    pending = deque((key, task, 0) for key, task in tasks)
    workers: list[_Worker] = []
    try:
        while pending or any(w.task for w in workers):
            for worker in workers:
                if worker.task is None and pending:
                    worker.task = pending.popleft()
                    worker.conn.send((worker.task[0], worker.task[1]))
            while pending and len(workers) < jobs:
                worker = _Worker(ctx, target, step_timeout)
                workers.append(worker)
                worker.task = pending.popleft()
                worker.conn.send((worker.task[0], worker.task[1]))
            busy = [w for w in workers if w.task is not None]
            wait([w.conn for w in busy] + [w.proc.sentinel for w in busy], timeout=_POLL_S)
            for worker in busy:
                yield from _collect(worker, workers, pending, ctx, target, step_timeout, label)
    finally:
        for worker in workers:
            worker.stop(kill=True)


def _collect(
    worker: _Worker,
    workers: list[_Worker],
    pending: deque,
    ctx: Any,
    target: Callable[[Any], Any],
    step_timeout: float | None,
    label: Callable[[Any], str],
) -> Iterator[tuple[Any, Any]]:
    """What one busy worker has to say: a result, an error, its loss, or a policy past its time limit."""
    key, task, tries = worker.task
    message = None
    if worker.conn.poll():
        try:
            message = worker.conn.recv()
        except (EOFError, OSError):
            message = None
    if message is not None:
        worker.task = None
        status, value = message
        if status == "error":
            raise value
        yield key, value
        return
    if not worker.proc.is_alive() or worker.conn.closed:
        worker.proc.join(timeout=5)
        how = describe_exit(worker.proc.exitcode)
        worker.stop(kill=True)
        workers.remove(worker)
        if tries + 1 >= UNIT_TRIES:
            raise UnitLostError(
                f"unit {label(key)}: its worker process {how}, twice; the policy's code ends or "
                "crashes its process (os._exit, a fatal signal, out of memory)"
            )
        pending.appendleft((key, task, tries + 1))  # once more, on a fresh worker
        return
    limit = worker.overdue()
    if limit is not None:
        worker.stop(kill=True)
        workers.remove(worker)
        raise PolicyError(
            f"unit {label(key)}: a policy call took longer than {limit:g} s (the per-step time "
            "limit, dexbench eval --step-timeout); the policy hangs or is far too slow"
        )


def _worker_main(
    conn: Any, clock: Any, target: Callable[[Any], Any], main_pid: int, step_timeout: float | None
) -> None:
    """A worker's loop: one thread, SIGINT left to the parent, gone as soon as the parent is gone."""
    signal.signal(signal.SIGINT, signal.SIG_IGN)  # the parent handles Ctrl-C and stops the workers
    os.environ.setdefault("OMP_NUM_THREADS", "1")  # read by torch at import, if a policy imports it
    threading.Thread(target=exit_with, args=(main_pid,), daemon=True, name="dexbench-parent-watch").start()
    STEP_WATCH.use_clock(clock, step_timeout)
    while True:
        try:
            message = conn.recv()
        except (EOFError, OSError):
            return
        if message is None:
            return
        key, task = message
        try:
            reply = ("ok", target(task))
        except BaseException as err:  # noqa: BLE001 - everything goes back to the parent, which reports it
            reply = ("error", _portable(err))
        clock[0] = 0.0
        conn.send(reply)


def exit_with(pid: int) -> None:
    """Block until process ``pid`` ends, then end this process at once (even after the parent's ``kill -9``).

    Forkserver workers are children of the forkserver, not of the parent, so they must watch it themselves.
    """
    try:
        fd = os.pidfd_open(pid)
    except ProcessLookupError:
        os._exit(1)
    except (AttributeError, OSError):  # no pidfd (not Linux >= 5.3): poll
        while True:
            time.sleep(0.5)
            try:
                os.kill(pid, 0)
            except ProcessLookupError:
                os._exit(1)
            except PermissionError:
                pass
    select.select([fd], [], [])  # a pidfd turns readable when the process terminates
    os._exit(1)


__all__ = [
    "DEFAULT_STEP_TIMEOUT",
    "MAX_STEP_TIMEOUT",
    "STEP_WATCH",
    "StepTimeout",
    "StepWatch",
    "UnitLostError",
    "describe_exit",
    "exit_with",
    "run_in_workers",
]
