"""Runs on a Dask cluster, with the ledger staying with the client: no shared disk.

The client drives each run one iteration at a time: it sends a worker the run's job and the last
committed iteration, the worker runs exactly one iteration and sends back its rollouts and the
iteration record, and the client commits them before it sends the next. A task is a pure function
of what it is sent, so a task lost with its worker is simply computed again on another one (Dask
reschedules it); a lost worker costs at most one iteration of one run.
"""

from __future__ import annotations

from typing import Any, Callable, Hashable

from chelonia.errors import UserError

EXTRA_HINT = "pip install 'chelonia[distributed]'"
DONE = object()  # what `commit` returns for a key that needs no further step
SCHEMES = ("tcp", "tls", "ws", "wss")


def connect(address: str, timeout_s: float = 10.0):
    """A Dask client of the scheduler at `address` (tcp://host:port); UserError if it is not one."""
    try:
        from dask.distributed import Client
        from distributed.comm.addressing import parse_address, parse_host_port
    except ImportError:
        raise UserError(f"--scheduler needs the distributed extra: {EXTRA_HINT}") from None
    try:
        scheme, location = parse_address(address)
        host, port = parse_host_port(location)
        if scheme not in SCHEMES or not host or not 0 < int(port) < 65536:
            raise ValueError(f"scheme must be one of {', '.join(SCHEMES)} and the port in 1..65535")
    except (ValueError, TypeError) as e:
        raise UserError(f"--scheduler {address!r}: not a scheduler address like tcp://10.0.0.5:8786 ({e})") from None
    try:
        return Client(address, timeout=timeout_s)
    except (OSError, TimeoutError, ValueError) as e:
        raise UserError(f"--scheduler {address}: cannot connect ({e})") from None


def drive(
    client,
    starts: dict[Hashable, tuple[Any, Any]],
    step: Callable[[Any, Any], Any],
    commit: Callable[[Hashable, Any], Any],
    tick: Callable[[], None] | None = None,
) -> None:
    """For each key with (job, state) in `starts`, compute `step(job, state)` on the cluster, hand the
    result to `commit(key, result)` here, which returns the next state (DONE when the key is done),
    and go on until every key is done. Outstanding tasks are cancelled however this ends."""
    from dask.distributed import as_completed

    jobs = {key: job for key, (job, _) in starts.items()}
    keys: dict[Any, Hashable] = {}

    def submit(key: Hashable, state: Any):
        fut = client.submit(step, jobs[key], state, pure=False)
        keys[fut] = key
        return fut

    running = as_completed([submit(key, state) for key, (_, state) in starts.items()])
    try:
        for fut in running:
            key = keys.pop(fut)
            try:
                result = fut.result()
            except Exception as e:  # the task failed on every worker it was given to (KilledWorker, ...)
                raise UserError(
                    f"run {key}: the cluster could not run it ({type(e).__name__}: {e}); resume it "
                    f"with `chelonia learn --resume {key}`"
                ) from None
            nxt = commit(key, result)
            if tick:
                tick()
            if nxt is not DONE:
                running.add(submit(key, nxt))
    finally:
        if keys:
            client.cancel(list(keys))
