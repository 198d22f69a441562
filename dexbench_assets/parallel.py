"""``prepare_many``: prepare several objects, in order, in worker processes that die with their parent."""

from __future__ import annotations

import concurrent.futures as cf
import ctypes
import multiprocessing as mp
import os
import signal
import sys
import threading
import time
from collections.abc import Sequence
from typing import Any

from .cache import DEFAULT_PARAMS, cached_asset, prepare
from .errors import AssetError
from .fsops import ENV_HOME, cache_root
from .params import PipelineParams
from .records import MeshRequest, PreparedAsset
from .source import ENV_ALLOW_UNVERIFIED, ENV_SOURCE, asset_source

_ENV_PASSED = (ENV_HOME, ENV_SOURCE, ENV_ALLOW_UNVERIFIED)
_PR_SET_PDEATHSIG = 1
#: Seconds between the worker watchdog's checks that the parent is alive.
WATCHDOG_PERIOD_S = 0.5
#: The prepare bar without tqdm's own rate and remaining time (its rate swings with parallel completions); the
#: postfix carries the objects in flight and the ETA from the measured per-object cost.
BAR_FORMAT = "{desc}: {percentage:3.0f}%|{bar}| {n_fmt}/{total_fmt} [{elapsed}{postfix}]"


def _die_with_parent(parent_pid: int) -> None:
    """Make this worker exit when ``parent_pid`` (the caller of ``prepare_many``) dies.

    Linux: ``PR_SET_PDEATHSIG`` kills it with the forkserver, which exits when the caller dies; it works while
    a C extension (CoACD) holds the GIL. Everywhere: a daemon thread polls the parent (and our ppid).
    """
    if sys.platform.startswith("linux"):
        try:
            libc = ctypes.CDLL(None, use_errno=True)
            libc.prctl(_PR_SET_PDEATHSIG, signal.SIGKILL, 0, 0, 0)
        except (OSError, AttributeError):
            pass
    ppid = os.getppid()

    def watch() -> None:
        while True:
            if os.getppid() != ppid or not process_alive(parent_pid):
                os._exit(1)
            time.sleep(WATCHDOG_PERIOD_S)

    threading.Thread(target=watch, name="dexbench-parent-watchdog", daemon=True).start()


def process_alive(pid: int) -> bool:
    """Whether process ``pid`` exists (one of another user counts as alive)."""
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return False
    except PermissionError:
        return True
    return True


def _worker_init(parent_pid: int, env: dict[str, str | None]) -> None:
    _die_with_parent(parent_pid)
    for k, v in env.items():  # forkserver children inherit the server's environment, not the caller's
        if v is None:
            os.environ.pop(k, None)
        else:
            os.environ[k] = v


def _worker(request: MeshRequest, params: PipelineParams) -> PreparedAsset:
    return prepare(request, params, progress=False)


def _mp_context() -> mp.context.BaseContext:
    methods = mp.get_all_start_methods()
    return mp.get_context("forkserver" if "forkserver" in methods else "spawn")


class PrepareProgress:
    """The ``prepare`` bar's state: the objects in flight and an ETA from the measured per-object cost.

    Every change (objects finished and their successors started) redraws the bar exactly once. The ETA is the
    work left (queued objects at the mean measured cost, plus what the mean leaves of each object in flight) over
    the workers; it changes only when an object starts or finishes, never from tqdm's smoothed rate.
    """

    #: At most this many names of objects in flight are shown (then "+N").
    SHOWN = 3

    def __init__(self, bar: Any, todo: int, jobs: int, clock: Any = time.monotonic) -> None:
        self.bar, self.queued, self.jobs, self.clock = bar, todo, max(1, jobs), clock
        self.running: dict[str, float] = {}
        self.costs: list[float] = []

    def start(self, name: str) -> None:
        """``name`` is in flight (shown at the next :meth:`draw`)."""
        self.queued -= 1
        self.running[name] = self.clock()

    def finish(self, name: str) -> None:
        """``name`` finished, successfully or not (counted at the next :meth:`draw`)."""
        self.costs.append(self.clock() - self.running.pop(name))

    def draw(self, finished: int = 0) -> None:
        """Redraw the bar once, advanced by ``finished`` objects (the last state is drawn by ``close``)."""
        self.bar.set_postfix_str(self.postfix(), refresh=False)
        if self.bar.n + finished >= self.bar.total:
            self.bar.n += finished  # bar.close() draws the final state: drawing it here too would print it twice
            return
        if finished:
            self.bar.update(finished)
        else:
            self.bar.refresh()

    def eta(self) -> float | None:
        """Seconds left, or None before the first object finished (no measured cost yet)."""
        if not self.costs:
            return None
        mean, now = sum(self.costs) / len(self.costs), self.clock()
        left = self.queued * mean + sum(max(mean - (now - t), 0.0) for t in self.running.values())
        return left / min(self.jobs, max(1, self.queued + len(self.running)))

    def postfix(self) -> str:
        """``in flight: mug, cube | ETA 1:02 (17.3 s/object)``."""
        names = list(self.running)
        shown = ", ".join(names[: self.SHOWN]) + (f" +{len(names) - self.SHOWN}" if len(names) > self.SHOWN else "")
        parts = [f"in flight: {shown}"] if names else []
        eta = self.eta()
        if not names and not self.queued and self.costs:
            parts.append(f"{sum(self.costs) / len(self.costs):.1f} s/object")
        elif eta is None:
            parts.append("ETA after the first object")
        else:
            minutes, seconds = divmod(round(eta), 60)
            parts.append(f"ETA {minutes}:{seconds:02d} ({sum(self.costs) / len(self.costs):.1f} s/object)")
        return " | ".join(parts)


def _run_serial(
    requests: list[MeshRequest], todo: list[int], params: PipelineParams, show: PrepareProgress, out: dict
) -> None:
    finished = 0
    for i in todo:
        show.start(requests[i].name)
        show.draw(finished)  # one redraw: the previous object counted, this one in flight
        try:
            out[i] = prepare(requests[i], params, progress=False)
        except Exception as exc:
            out[i] = exc
        show.finish(requests[i].name)
        finished = 1
    show.draw(finished)


def _run_pool(
    requests: list[MeshRequest], todo: list[int], params: PipelineParams, jobs: int, show: PrepareProgress, out: dict
) -> None:
    env = {k: os.environ.get(k) for k in _ENV_PASSED}
    env[ENV_HOME] = str(cache_root())
    env[ENV_SOURCE] = asset_source()
    workers = min(jobs, len(todo))
    pool = cf.ProcessPoolExecutor(
        max_workers=workers,
        mp_context=_mp_context(),
        initializer=_worker_init,
        initargs=(os.getpid(), env),
    )
    queue = list(todo)
    running: dict[cf.Future, int] = {}

    def submit() -> None:  # one object per free worker, so the objects in flight are the ones shown
        while queue and len(running) < workers:
            i = queue.pop(0)
            running[pool.submit(_worker, requests[i], params)] = i
            show.start(requests[i].name)

    try:
        submit()
        show.draw()
        while running:
            done, _ = cf.wait(running, return_when=cf.FIRST_COMPLETED)
            for fut in done:
                i = running.pop(fut)
                try:
                    out[i] = fut.result()
                except Exception as exc:
                    out[i] = exc
                show.finish(requests[i].name)
            submit()
            show.draw(len(done))  # one redraw per change: the finished counted, their successors in flight
    except BaseException:
        pool.shutdown(wait=False, cancel_futures=True)
        raise
    pool.shutdown(wait=True)


def prepare_many(
    requests: Sequence[MeshRequest],
    params: PipelineParams = DEFAULT_PARAMS,
    *,
    jobs: int = 1,
    progress: bool = True,
) -> list[PreparedAsset]:
    """Prepare several requests (in ``jobs`` worker processes); results are in input order.

    Raises:
        AssetError: after every other request has finished, if any failed; names each failure and why.
    """
    from tqdm.auto import tqdm

    requests = list(requests)
    out: dict[int, PreparedAsset | BaseException] = {}
    for i, req in enumerate(requests):
        asset = cached_asset(req, params)
        if asset is not None:
            out[i] = asset
    todo = [i for i in range(len(requests)) if i not in out]
    bar = tqdm(
        total=len(requests),
        initial=len(requests) - len(todo),
        desc="dexbench: preparing objects",
        unit="obj",
        disable=not progress or not todo,
        file=sys.stderr,
        mininterval=0,
        bar_format=BAR_FORMAT,
    )
    serial = jobs <= 1 or len(todo) <= 1
    show = PrepareProgress(bar, len(todo), 1 if serial else min(jobs, len(todo)))
    try:
        if serial:
            _run_serial(requests, todo, params, show, out)
        else:
            _run_pool(requests, todo, params, jobs, show, out)
    finally:
        bar.close()
    failures = {i: e for i, e in sorted(out.items()) if isinstance(e, BaseException)}
    if failures:
        lines = [f"  {requests[i].name}: {type(e).__name__}: {e}" for i, e in failures.items()]
        head = f"failed to prepare {len(failures)} of {len(requests)} objects:\n"
        raise AssetError(head + "\n".join(lines))
    return [out[i] for i in range(len(requests))]  # type: ignore[misc]
