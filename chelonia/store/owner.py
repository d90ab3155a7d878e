"""One owner per run: a lease in the ledger, claimed atomically, kept fresh by a heartbeat thread,
checked by every commit, given back with the run's new status.

A second process that tries to run the same run is refused with one line while the owner lives; a
lease whose heartbeat has gone stale (the owner's host lost, or its process gone) is taken over.
"""

from __future__ import annotations

import contextlib
import threading
import uuid
from pathlib import Path
from typing import Iterator

from chelonia.store.ledger import LEASE_S, Ledger, host_pid

HEARTBEAT_S = LEASE_S / 6


def new_owner() -> str:
    host, pid = host_pid()
    return f"{host}:{pid}:{uuid.uuid4().hex[:12]}"


class Heartbeat:
    """Refreshes `owner`'s leases on `run_ids` every `every_s` from a thread with its own connection."""

    def __init__(self, home: Path, owner: str, run_ids: list[str], every_s: float = HEARTBEAT_S):
        self.home = Path(home)
        self.owner = owner
        self.run_ids = list(run_ids)
        self.every_s = every_s
        self.lost: set[str] = set()
        self._stop = threading.Event()
        self._thread = threading.Thread(target=self._beat, daemon=True, name="lease-heartbeat")

    def _beat(self) -> None:
        with Ledger(self.home) as ledger:
            while not self._stop.wait(self.every_s):
                try:
                    self.lost.update(ledger.heartbeat(self.run_ids, self.owner))
                except Exception:  # a busy or unwritable ledger: the next beat tries again
                    continue

    def __enter__(self) -> "Heartbeat":
        self._thread.start()
        return self

    def __exit__(self, *exc) -> None:
        self._stop.set()
        self._thread.join(timeout=10)


class Ownership:
    """The runs this process owns and the status each gets when it is given back."""

    def __init__(self, owner: str, run_ids: list[str]):
        self.owner = owner
        self.status = {rid: "interrupted" for rid in run_ids}

    def finished(self, run_id: str) -> None:
        self.status[run_id] = "finished"


@contextlib.contextmanager
def owning(ledger: Ledger, run_ids: list[str], owner: str | None = None) -> Iterator[Ownership]:
    """Claim every run (all or none: RunBusy names the first one held by a live owner), keep the
    leases alive meanwhile, and give them back — finished or interrupted — however the block ends."""
    owner = owner or new_owner()
    claimed: list[str] = []
    try:
        for rid in run_ids:
            ledger.claim(rid, owner)
            claimed.append(rid)
    except BaseException:
        for rid in claimed:
            ledger.release(rid, owner, "interrupted")
        raise
    own = Ownership(owner, run_ids)
    try:
        with Heartbeat(ledger.home, owner, run_ids):
            yield own
    finally:
        for rid in run_ids:
            ledger.release(rid, owner, own.status[rid])
