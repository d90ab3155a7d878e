"""Local worker processes for independent runs, which stop when asked and never outlive their parent.

- Ctrl-C (or SIGTERM/SIGHUP to the parent) stops every worker at once: each running task is
  interrupted (its run is marked interrupted and resumable) and no queued task starts.
- A worker whose parent is gone — even by kill -9 — interrupts its task the same way and exits.
"""

from __future__ import annotations

import multiprocessing as mp
import os
import signal
import threading
import time
from concurrent.futures import Future, ProcessPoolExecutor, wait
from concurrent.futures.process import BrokenProcessPool
from typing import Any, Callable

from chelonia.errors import UserError

PARENT_POLL_S = 0.5  # how often a worker looks for its parent
GRACE_S = 10.0  # how long an interrupted worker may take to record the interruption before it is ended

_stopping = threading.Event()  # in a worker: a stop was asked; start nothing new
_running = threading.Event()  # in a worker: a task is running


def _stop_asked(signum: int, frame) -> None:
    _stopping.set()
    if _running.is_set():  # an idle worker has nothing to interrupt (and must not die in its queue)
        raise KeyboardInterrupt(f"stopped by signal {signum}")


def _watch_parent(parent_pid: int) -> None:
    while os.getppid() == parent_pid:
        time.sleep(PARENT_POLL_S)
    _stopping.set()
    if _running.is_set():
        os.kill(os.getpid(), signal.SIGINT)  # interrupt the task: its run is recorded as interrupted
        deadline = time.monotonic() + GRACE_S
        while _running.is_set() and time.monotonic() < deadline:
            time.sleep(0.05)
    os._exit(1)


def _start_worker(threads: int, parent_pid: int) -> None:
    """Worker start-up: the simulator's thread pool is sized before numba is first imported; stop
    signals and the parent's death both stop the worker."""
    os.environ["NUMBA_NUM_THREADS"] = str(threads)
    for sig in (signal.SIGINT, signal.SIGTERM, signal.SIGHUP):
        if signal.getsignal(sig) is not signal.SIG_IGN:  # ignored stays ignored (SIGHUP under nohup)
            signal.signal(sig, _stop_asked)
    threading.Thread(target=_watch_parent, args=(parent_pid,), daemon=True, name="parent-watch").start()


def _task(fn: Callable[..., Any], args: tuple) -> Any:
    if _stopping.is_set():
        raise KeyboardInterrupt("the pool is stopping")
    _running.set()
    try:
        return fn(*args)
    finally:
        _running.clear()


def _stop(pool: ProcessPoolExecutor) -> None:
    """Cancel what has not started, interrupt what runs, and wait (a little) for the workers to end."""
    procs = list(getattr(pool, "_processes", {}).values())  # the executor keeps its workers here
    pool.shutdown(wait=False, cancel_futures=True)
    for p in procs:
        if p.is_alive():
            try:
                os.kill(p.pid, signal.SIGINT)
            except ProcessLookupError:
                pass
    deadline = time.monotonic() + GRACE_S
    for p in procs:
        p.join(timeout=max(0.0, deadline - time.monotonic()))
        if p.is_alive():
            p.terminate()


def run_in_pool(
    fn: Callable[..., Any],
    calls: list[tuple],
    workers: int,
    threads: int,
    tick: Callable[[], None] | None = None,
    poll_s: float = 0.3,
) -> list[Any]:
    """fn(*args) for each args in `calls` on `workers` spawned processes; the results in order.
    `tick` is called while waiting. A stop (KeyboardInterrupt) stops the workers and is re-raised."""
    pool = ProcessPoolExecutor(
        max_workers=workers,
        mp_context=mp.get_context("spawn"),
        initializer=_start_worker,
        initargs=(threads, os.getpid()),
    )
    try:
        futures: list[Future] = [pool.submit(_task, fn, args) for args in calls]
        while True:
            _, pending = wait(futures, timeout=poll_s)
            if tick:
                tick()
            if not pending:
                break
        results = [f.result() for f in futures]
    except BrokenProcessPool as e:
        _stop(pool)
        raise UserError(
            f"a worker process died ({e}); its runs are interrupted: see `chelonia runs` and resume "
            f"them with `chelonia learn --resume RUN`"
        ) from None
    except BaseException:
        _stop(pool)
        raise
    pool.shutdown(wait=True)
    return results
