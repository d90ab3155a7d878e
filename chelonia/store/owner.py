"""One owner per run: a lease in the ledger, taken when the run is created (or claimed atomically when
an interrupted run is resumed), kept fresh by a heartbeat thread, checked by every commit, given back
with the run's new status.

- `holding` is the command's hold on every run it will execute, queued ones included; `owning` is the
  hold of the process that executes one (a local worker, or the command itself), under the same owner,
  so a command never finds its own runs "running in process N".
- A second process that tries to run the same run is refused with one line while the owner lives (on
  the owner's host: while its process exists, stopped or not; from another host: while the heartbeat is
  fresh, chelonia.store.ledger.lease_live).
- A heartbeat that cannot renew the lease for FAIL_S (the ledger unwritable, the lease taken over) stops
  the run safely: its `on_fail` hooks run at once from the heartbeat's thread (the robot's torque goes
  off), then the main thread is interrupted as by Ctrl-C, so the run is recorded as interrupted and can
  be resumed. It never goes quiet while the run carries on.
"""

from __future__ import annotations

import _thread
import contextlib
import threading
import time
import uuid
from pathlib import Path
from typing import Callable, Iterator

from chelonia.store.ledger import LEASE_S, Ledger, host_pid

HEARTBEAT_S = LEASE_S / 6
FAIL_S = LEASE_S / 2  # a lease not renewed for this long (another host may take it at LEASE_S): the run stops


def new_owner() -> str:
    host, pid = host_pid()
    return f"{host}:{pid}:{uuid.uuid4().hex[:12]}"


class Heartbeat:
    """Refreshes `owner`'s leases on `run_ids` every `every_s` from a thread with its own connection.
    Runs given back by no one's doing but this owner's (a worker finished one) are dropped from the beat;
    a lease held by another owner, or one not renewed for `fail_s`, fails the heartbeat: `failed` says
    why, each of `on_fail` is called, and (with `interrupt`) the thread that started it is interrupted."""

    def __init__(
        self,
        home: Path,
        owner: str,
        run_ids: list[str],
        every_s: float | None = None,
        fail_s: float | None = None,
        on_fail: list[Callable[[], None]] | None = None,
        interrupt: bool = True,
    ):
        self.home = Path(home)
        self.owner = owner
        self.run_ids = list(run_ids)
        self.every_s = HEARTBEAT_S if every_s is None else every_s
        self.fail_s = FAIL_S if fail_s is None else fail_s
        self.on_fail = on_fail if on_fail is not None else []  # the caller's list: hooks added later count
        self.interrupt = interrupt and threading.current_thread() is threading.main_thread()
        self.lost: set[str] = set()
        self.failed: str | None = None
        self._stop = threading.Event()
        self._thread = threading.Thread(target=self._beat, daemon=True, name="lease-heartbeat")

    def _beat(self) -> None:
        renewed = time.monotonic()
        problem = "the ledger could not be opened"
        ledger = None
        try:
            while not self._stop.wait(self.every_s):
                try:
                    if ledger is None:
                        ledger = Ledger(self.home)
                    taken, free = ledger.heartbeat(self.run_ids, self.owner)
                    self.run_ids = [r for r in self.run_ids if r not in free]
                    if taken:
                        self.lost.update(taken)
                        self._fail(f"run {taken[0]} was taken over by another process")
                        return
                    renewed = time.monotonic()
                except Exception as e:  # busy or unwritable: tried again at the next beat, up to fail_s
                    problem = str(e) or type(e).__name__
                if time.monotonic() - renewed > self.fail_s:
                    self._fail(f"the lease could not be renewed for {self.fail_s:.0f} s ({problem})")
                    return
        finally:
            if ledger is not None:
                ledger.close()

    def _fail(self, why: str) -> None:
        self.failed = why
        for hook in self.on_fail:
            with contextlib.suppress(Exception):
                hook()
        if self.interrupt and not self._stop.is_set():
            _thread.interrupt_main()

    def __enter__(self) -> "Heartbeat":
        self._thread.start()
        return self

    def __exit__(self, *exc) -> None:
        self._stop.set()
        self._thread.join(timeout=10)


class Ownership:
    """The runs this process owns and the status each gets when it is given back."""

    def __init__(self, owner: str, run_ids: list[str], heartbeat: Heartbeat | None = None):
        self.owner = owner
        self.status = {rid: "interrupted" for rid in run_ids}
        self.heartbeat = heartbeat

    def finished(self, run_id: str) -> None:
        self.status[run_id] = "finished"


def _give_back(ledger: Ledger, run_ids: list[str], owner: str, status: dict[str, str | None]) -> None:
    for rid in run_ids:
        with contextlib.suppress(Exception):  # an unwritable ledger: the lease goes stale with this process
            ledger.release(rid, owner, status.get(rid))


@contextlib.contextmanager
def owning(
    ledger: Ledger,
    run_ids: list[str],
    owner: str | None = None,
    on_fail: list[Callable[[], None]] | None = None,
) -> Iterator[Ownership]:
    """Claim every run for execution here (all or none: RunBusy names the first one held by another live
    owner; `owner`, the command that holds them, claims its own), keep the leases alive meanwhile, and
    give them back — finished or interrupted — however the block ends. `on_fail`: what a failed
    heartbeat does first (the robot's torque off)."""
    owner = owner or new_owner()
    claimed: list[str] = []
    try:
        for rid in run_ids:
            ledger.claim(rid, owner)
            claimed.append(rid)
    except BaseException:
        _give_back(ledger, claimed, owner, {rid: "interrupted" for rid in claimed})
        raise
    own = Ownership(owner, run_ids)
    try:
        with Heartbeat(ledger.home, owner, run_ids, on_fail=on_fail) as beat:
            own.heartbeat = beat
            yield own
    finally:
        _give_back(ledger, run_ids, owner, dict(own.status))


@contextlib.contextmanager
def holding(home: Path, run_ids: list[str], owner: str) -> Iterator[Heartbeat]:
    """`owner`'s hold on every run a command will execute, queued ones included (all or none, RunBusy
    as for `owning`; runs created with `owner` are held already), renewed until the block ends; then
    what is still held is given back, its status kept (a run left running: interrupted)."""
    with Ledger(home) as ledger:
        ledger.hold(run_ids, owner)
        try:
            with Heartbeat(home, owner, run_ids) as beat:
                yield beat
        finally:
            _give_back(ledger, run_ids, owner, {})
