"""The SQLite ledger: designs, artifacts, runs, iterations, rollouts and evaluations.

One database, $CHELONIA_HOME/chelonia.sqlite, in WAL mode so several processes can read while one writes.
Transactions are short: every rollout is its own commit. Results are append-only: a rollout, an
iteration or an evaluation result is added once and never replaced.

Contracts:
- One owner per run: a lease row with a heartbeat. A run is leased from the moment it is created by the
  command that will execute it (`add_run(owner=...)`); every rollout the owner commits checks, in the
  same transaction, that the lease is still its own. On the owner's host a lease lives as long as its
  process (a stopped process is not dead); from another host, while its heartbeat is fresh (`lease_live`).
- One writer at a time among chelonia processes, and who it is: each write transaction holds an flock on
  `chelonia.sqlite.writer`, which names the holder (pid, host, command). A writer that has to wait says
  whom it waits for on stderr, and waits; it never fails with a guess.
- A home travels: design folders are stored relative to the home and read relative to wherever the
  home is now.
- The schema changes only when asked: a read-only connection never writes (an older schema is read
  through temporary views and tables in memory); a writing connection to an older ledger says so on
  stderr and keeps a copy of it, `chelonia.sqlite.schema-N.bak`, before it migrates.
"""

from __future__ import annotations

import fcntl
import json
import os
import socket
import sqlite3
import sys
import time
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Callable, TypeVar

from chelonia.errors import UserError

SCHEMA = 6
DB_NAME = "chelonia.sqlite"
WRITER_SUFFIX = ".writer"  # chelonia.sqlite.writer: the flock of the one writer, and who holds it
RECORD_BYTES = 2048  # the holder's record in that file: pid, host, command (cut short), since
LEASE_S = 30.0  # a lease from another host whose heartbeat is older than this is stale and may be taken over
OPEN_RETRY_S = 30.0  # how long a busy SQLite lock (a writer that is not chelonia) is retried
WAIT_NOTICE_S = 2.0  # a writer waiting this long for another says whom it waits for
WAIT_REPEAT_S = 60.0  # ... and says it again this often

DDL = """
CREATE TABLE IF NOT EXISTS meta (key TEXT PRIMARY KEY, value TEXT NOT NULL);
CREATE TABLE IF NOT EXISTS designs (
    tag TEXT PRIMARY KEY, body_tag TEXT NOT NULL, label TEXT NOT NULL, parent TEXT,
    spec TEXT NOT NULL, fin TEXT NOT NULL, folder TEXT NOT NULL, created REAL NOT NULL);
CREATE TABLE IF NOT EXISTS artifacts (
    tag TEXT NOT NULL, path TEXT NOT NULL, sha256 TEXT NOT NULL, PRIMARY KEY (tag, path));
CREATE TABLE IF NOT EXISTS runs (
    id TEXT PRIMARY KEY, tag TEXT NOT NULL, env TEXT NOT NULL, algo TEXT NOT NULL, config TEXT NOT NULL,
    seed INTEGER NOT NULL, status TEXT NOT NULL, iterations INTEGER NOT NULL, rollouts INTEGER NOT NULL,
    pid INTEGER, host TEXT, created REAL NOT NULL, updated REAL NOT NULL);
CREATE TABLE IF NOT EXISTS iterations (
    run TEXT NOT NULL, k INTEGER NOT NULL, mean_theta TEXT NOT NULL, mean_reward REAL,
    mean_valid INTEGER NOT NULL, best_reward REAL, state TEXT NOT NULL, rng TEXT NOT NULL,
    created REAL NOT NULL, PRIMARY KEY (run, k));
CREATE TABLE IF NOT EXISTS rollouts (
    run TEXT NOT NULL, k INTEGER NOT NULL, n INTEGER NOT NULL, attempt INTEGER NOT NULL, kind TEXT NOT NULL,
    theta TEXT NOT NULL, q_digest TEXT NOT NULL, reward REAL, valid INTEGER NOT NULL, reason TEXT, info TEXT,
    created REAL NOT NULL, PRIMARY KEY (run, k, n, attempt));
CREATE TABLE IF NOT EXISTS evaluations (
    id TEXT PRIMARY KEY, run TEXT NOT NULL, env TEXT NOT NULL, repeats INTEGER NOT NULL,
    status TEXT NOT NULL, created REAL NOT NULL);
CREATE TABLE IF NOT EXISTS eval_results (
    eval TEXT NOT NULL, k INTEGER NOT NULL, r INTEGER NOT NULL, reward REAL, valid INTEGER NOT NULL,
    reason TEXT, info TEXT, PRIMARY KEY (eval, k, r));
CREATE TABLE IF NOT EXISTS leases (
    run TEXT PRIMARY KEY, owner TEXT NOT NULL, host TEXT NOT NULL, pid INTEGER NOT NULL,
    heartbeat REAL NOT NULL, acquired REAL NOT NULL);
CREATE TABLE IF NOT EXISTS studies (
    id TEXT PRIMARY KEY, spec TEXT NOT NULL, created REAL NOT NULL);
CREATE TABLE IF NOT EXISTS candidates (
    study TEXT NOT NULL, n INTEGER NOT NULL, params TEXT NOT NULL, tag TEXT, parent TEXT, score REAL,
    stderr REAL, reason TEXT, runs TEXT NOT NULL, scores TEXT NOT NULL, created REAL NOT NULL,
    PRIMARY KEY (study, n));
CREATE INDEX IF NOT EXISTS runs_tag ON runs (tag);
"""
# The schemas: 1 the tables of DDL up to eval_results; 2 the leases table and each run's and evaluation's
# options; 3 sim_version, the simulator model; 4 the tables of co-design studies and their candidates
# (chelonia.store.studies); 5 each candidate's secondary objectives (NULL for candidates recorded before);
# 6 design folders relative to the home (`designs/<tag>`; older rows held absolute paths).
ADDED_COLUMNS = (
    ("runs", "options", "TEXT"),
    ("evaluations", "options", "TEXT"),
    ("runs", "sim_version", "TEXT"),
    ("evaluations", "sim_version", "TEXT"),
    ("candidates", "secondary", "TEXT"),
)

T = TypeVar("T")


def announce(text: str) -> None:
    """A line for the user on stderr: a migration, a wait for another writer."""
    print(text, file=sys.stderr, flush=True)


class RunBusy(UserError):
    """The run is owned by another live process."""


class LeaseLost(UserError):
    """This process no longer owns the run it is writing (another took over a stale lease)."""


@dataclass(frozen=True)
class DesignRow:
    tag: str
    body_tag: str
    label: str
    parent: str | None
    spec: dict[str, Any]
    fin: str
    folder: str  # absolute: the design's folder in this home, wherever the home is now
    created: float


def _locked(e: sqlite3.OperationalError) -> bool:
    text = str(e).lower()
    return "locked" in text or "busy" in text


def _retry_busy(step: Callable[[], T]) -> T:
    """Run `step`, retrying while a process that is not chelonia holds the database's own lock."""
    deadline = time.monotonic() + OPEN_RETRY_S
    delay = 0.01
    while True:
        try:
            return step()
        except sqlite3.OperationalError as e:
            if not _locked(e) or time.monotonic() > deadline:
                raise
            time.sleep(delay)
            delay = min(delay * 2, 0.5)


def this_command() -> str:
    """This process's command line, short, as the writer's lock names it."""
    args = list(sys.argv)
    if args and Path(args[0]).name in ("__main__.py", "chelonia"):
        args[0] = "chelonia"
    text = " ".join(args) or "python"
    return text if len(text) <= 160 else text[:157] + "..."


def schema_of(db: sqlite3.Connection) -> int | None:
    """The schema of an open ledger: None for an empty database (a new ledger)."""
    tables = {r[0] for r in db.execute("SELECT name FROM sqlite_master WHERE type='table'")}
    if not tables:
        return None
    if "meta" not in tables:
        return 1
    row = db.execute("SELECT value FROM meta WHERE key='schema'").fetchone()
    return int(row[0]) if row else 1


class WriterLock:
    """One writer at a time among chelonia processes, and who it is: an flock on `path`, whose content
    is the holder's pid, host, command and since when. The kernel drops the flock of a process that
    dies (kill -9 included), so a waiter waits only for a live holder — and says whom it waits for."""

    def __init__(self, path: Path):
        self.path = Path(path)
        self.fd: int | None = None
        self.depth = 0
        self.who: tuple[int, str] | None = None

    def __enter__(self) -> "WriterLock":
        if self.depth == 0:
            if self.fd is None:
                self.fd = os.open(self.path, os.O_RDWR | os.O_CREAT, 0o644)
            self._acquire(self.fd)
            # one fixed-size record written in place: the file never changes size (no metadata to journal)
            record = f'{self._who()[:-1]}, "since": {time.time():.3f}}}'.encode()
            os.pwrite(self.fd, record.ljust(RECORD_BYTES)[: RECORD_BYTES - 1] + b"\n", 0)
        self.depth += 1
        return self

    def __exit__(self, *exc) -> None:
        self.depth -= 1
        if self.depth == 0 and self.fd is not None:
            fcntl.flock(self.fd, fcntl.LOCK_UN)

    def close(self) -> None:
        if self.fd is not None:
            os.close(self.fd)
            self.fd = None
            self.depth = 0

    def _who(self) -> str:
        if self.who is None or self.who[0] != os.getpid():  # a forked process is another writer
            holder = {"pid": os.getpid(), "host": socket.gethostname(), "command": this_command()}
            self.who = (os.getpid(), json.dumps(holder))
        return self.who[1]

    def _acquire(self, fd: int) -> None:
        t0 = time.monotonic()
        told = None
        delay = 0.0005
        while True:
            try:
                fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
                return
            except BlockingIOError:
                pass
            now = time.monotonic()
            if now - t0 >= WAIT_NOTICE_S and (told is None or now - told >= WAIT_REPEAT_S):
                announce(self.waiting_for(now - t0))
                told = now
            time.sleep(delay)
            delay = min(delay * 2, 0.05 if now - t0 < WAIT_NOTICE_S else 0.2)

    def holder(self) -> dict[str, Any] | None:
        """Who holds (or last held) the lock, as it wrote itself down."""
        try:
            return json.loads(self.path.read_text().strip() or "null")
        except (OSError, ValueError):
            return None

    def waiting_for(self, waited_s: float) -> str:
        db = self.path.with_name(self.path.name.removesuffix(WRITER_SUFFIX))
        h = self.holder()
        if not h:
            return f"ledger {db} is being written by another process; waiting ({waited_s:.0f} s so far)"
        pid, host = h.get("pid"), h.get("host")
        held = time.time() - float(h.get("since") or time.time())
        text = f"ledger {db} is held by process {pid} ({h.get('command')}) on {host} for {held:.0f} s"
        if host == socket.gethostname() and process_state(pid) == "T":
            text += f"; that process is stopped (Ctrl-Z or SIGSTOP): `kill -CONT {pid}` lets it go on"
        return text + f"; waiting ({waited_s:.0f} s so far)"


class Ledger:
    """A connection to the ledger of one home folder. `read_only` opens an existing ledger without
    writing anything — not even a migration: an older schema is read through temporary views (a missing
    ledger reads as an empty one, in memory); `durable` makes every commit reach the disk before it
    returns (synchronous = FULL: a power cut loses no committed robot trial)."""

    def __init__(self, home: Path, read_only: bool = False, durable: bool = False):
        self.home = Path(home)
        self.path = self.home / DB_NAME
        self.read_only = read_only
        self.writer = WriterLock(self.home / (DB_NAME + WRITER_SUFFIX))
        self.schema: int = SCHEMA  # the schema of the file (older when read read-only)
        try:
            if read_only:
                self.db = self._open_read_only()
            else:
                self.home.mkdir(parents=True, exist_ok=True)
                self.db = sqlite3.connect(self.path, timeout=30.0, isolation_level=None)
                self.db.execute("PRAGMA busy_timeout = 30000")
                self.set_durable(durable)
                with self.writer:
                    _retry_busy(self._open_for_writing)
        except sqlite3.DatabaseError as e:
            self.writer.close()
            damaged = "not a database" in str(e) or "malformed" in str(e)
            locked = isinstance(e, sqlite3.OperationalError) and _locked(e)
            raise UserError(
                f"ledger {self.path}: cannot open ({e})"
                + (
                    "; the file is damaged: restore it from a backup or choose another --home"
                    if damaged
                    else f"; a program that is not this chelonia (an sqlite3 shell, an older chelonia?) has held "
                    f"it for over {OPEN_RETRY_S:.0f} s: close it and try again"
                    if locked
                    else "; is the disk full or the folder not writable?"
                )
            ) from None
        self.db.row_factory = sqlite3.Row
        self.has_leases = True  # every table is there (an older one read-only: as an empty temporary table)

    def _open_read_only(self) -> sqlite3.Connection:
        if not self.path.exists():  # nothing recorded yet: an empty ledger in memory
            db = sqlite3.connect(":memory:", isolation_level=None)
            db.executescript(DDL)
            return db
        for mode in ("mode=ro", "immutable=1"):  # immutable when the -shm file cannot be made
            db = None
            try:
                db = sqlite3.connect(
                    f"{self.path.resolve().as_uri()}?{mode}", uri=True, timeout=30.0, isolation_level=None
                )
                self.schema = self._check_schema(db)
                self._adapt(db)
                return db
            except sqlite3.OperationalError:
                if db is not None:
                    db.close()
                if mode == "immutable=1":
                    raise
        raise AssertionError("unreachable")

    def _check_schema(self, db: sqlite3.Connection) -> int:
        version = schema_of(db)
        if version is not None and version > SCHEMA:
            raise UserError(
                f"ledger {self.path} has schema {version}, newer than this chelonia reads ({SCHEMA}); upgrade chelonia"
            )
        return SCHEMA if version is None else version

    @staticmethod
    def _adapt(db: sqlite3.Connection) -> None:
        """An older ledger, read-only, as if it had this schema: its missing tables as empty temporary
        tables and its tables that lack a column as temporary views with that column NULL. Temporary
        objects live in memory; the file is not touched."""
        have = {r[0] for r in db.execute("SELECT name FROM main.sqlite_master WHERE type='table'")}
        for stmt in DDL.strip().split(";"):
            words = stmt.split()
            if words[:2] == ["CREATE", "TABLE"] and words[5].split("(")[0] not in have:
                db.execute(stmt.replace("CREATE TABLE IF NOT EXISTS", "CREATE TEMP TABLE", 1))
        missing: dict[str, list[str]] = {}
        for table, column, _ in ADDED_COLUMNS:
            if table in have and column not in {r[1] for r in db.execute(f"PRAGMA main.table_info({table})")}:
                missing.setdefault(table, []).append(column)
        for table, columns in missing.items():
            extra = ", ".join(f"NULL AS {c}" for c in columns)
            db.execute(f"CREATE TEMP VIEW {table} AS SELECT *, {extra} FROM main.{table}")

    def _open_for_writing(self) -> None:
        """A new ledger gets this schema; an older one is migrated after saying so, a copy kept."""
        version = schema_of(self.db)
        if version is None:
            self.db.execute("PRAGMA journal_mode = WAL")
            self._migrate(None)
            return
        self.schema = self._check_schema(self.db)
        if version < SCHEMA:
            backup = self.path.with_name(f"{DB_NAME}.schema-{version}.bak")
            announce(
                f"ledger {self.path}: migrating schema {version} -> {SCHEMA}, as this command writes to it "
                f"(older chelonia versions will not open it again); the old ledger is kept as {backup}"
            )
            if not backup.exists():
                tmp = backup.with_name(backup.name + ".tmp")
                target = sqlite3.connect(tmp)
                try:
                    self.db.backup(target)
                finally:
                    target.close()
                os.replace(tmp, backup)
            self._migrate(version)
            self.schema = SCHEMA

    def _migrate(self, version: int | None) -> None:
        with self.transaction():
            for stmt in DDL.strip().split(";"):
                if stmt.strip():
                    self.db.execute(stmt)
            for table, column, decl in ADDED_COLUMNS:
                have = {r[1] for r in self.db.execute(f"PRAGMA table_info({table})")}
                if column not in have:
                    self.db.execute(f"ALTER TABLE {table} ADD COLUMN {column} {decl}")
            if version is not None and version < 6:  # design folders relative to the home
                for tag, folder in self.db.execute("SELECT tag, folder FROM designs").fetchall():
                    relative = _relative_folder(self.home, tag, folder)
                    if relative != folder:
                        self.db.execute("UPDATE designs SET folder=? WHERE tag=?", (relative, tag))
            self.db.execute("INSERT OR REPLACE INTO meta VALUES ('schema', ?)", (str(SCHEMA),))
            self.db.execute(f"PRAGMA user_version = {SCHEMA}")

    def set_durable(self, durable: bool) -> None:
        self.db.execute(f"PRAGMA synchronous = {'FULL' if durable else 'NORMAL'}")

    @property
    def synchronous(self) -> int:
        """SQLite's synchronous level of this connection (1 NORMAL, 2 FULL)."""
        return int(self.db.execute("PRAGMA synchronous").fetchone()[0])

    def close(self) -> None:
        self.db.close()
        self.writer.close()

    def __enter__(self) -> "Ledger":
        return self

    def __exit__(self, *exc) -> None:
        self.close()

    class _Tx:
        def __init__(self, db: sqlite3.Connection, writer: WriterLock):
            self.db = db
            self.writer = writer

        def __enter__(self):
            self.writer.__enter__()
            try:
                _retry_busy(lambda: self.db.execute("BEGIN IMMEDIATE"))
            except BaseException:
                self.writer.__exit__()
                raise
            return self.db

        def __exit__(self, kind, value, tb):
            try:
                self.db.execute("COMMIT" if kind is None else "ROLLBACK")
            finally:
                self.writer.__exit__()

    def transaction(self) -> "_Tx":
        """A short write transaction (BEGIN IMMEDIATE ... COMMIT) under the writer's lock."""
        if self.read_only:
            raise UserError(f"ledger {self.path}: opened read-only; this command needs to write to it")
        return Ledger._Tx(self.db, self.writer)

    # designs --------------------------------------------------------------------------------------
    def add_design(
        self,
        tag: str,
        body_tag: str,
        label: str,
        parent: str | None,
        spec: dict,
        fin: str,
        folder: str,
        artifacts: dict[str, str],
    ) -> None:
        """Register a design; a tag seen before keeps its first label, parent and creation time (lineage
        changes only through `set_lineage`). A folder inside the home is stored relative to it."""
        stored = _relative_folder(self.home, tag, folder)
        with self.transaction() as db:
            db.execute(
                "INSERT INTO designs VALUES (?,?,?,?,?,?,?,?) ON CONFLICT (tag) DO UPDATE SET "
                "body_tag=excluded.body_tag, spec=excluded.spec, fin=excluded.fin, folder=excluded.folder",
                (tag, body_tag, label, parent, json.dumps(spec, sort_keys=True), fin, stored, time.time()),
            )
            db.execute("DELETE FROM artifacts WHERE tag=?", (tag,))
            db.executemany("INSERT INTO artifacts VALUES (?,?,?)", [(tag, p, h) for p, h in artifacts.items()])

    def set_lineage(self, tag: str, label: str | None = None, parent: str | None = None) -> DesignRow:
        """Change a registered design's label and/or parent (the one place they change)."""
        with self.transaction() as db:
            if label is not None:
                db.execute("UPDATE designs SET label=? WHERE tag=?", (label, tag))
            if parent is not None:
                db.execute("UPDATE designs SET parent=? WHERE tag=?", (parent or None, tag))
        return self.design(tag)

    def ancestors(self, tag: str) -> list[str]:
        """The parent chain of a design, nearest first."""
        chain: list[str] = []
        row = self.db.execute("SELECT parent FROM designs WHERE tag=?", (tag,)).fetchone()
        while row is not None and row["parent"] and row["parent"] not in chain:
            chain.append(row["parent"])
            row = self.db.execute("SELECT parent FROM designs WHERE tag=?", (chain[-1],)).fetchone()
        return chain

    def _design(self, row: sqlite3.Row) -> DesignRow:
        return DesignRow(
            row["tag"],
            row["body_tag"],
            row["label"],
            row["parent"],
            json.loads(row["spec"]),
            row["fin"],
            self.folder_of(row["tag"], row["folder"]),
            row["created"],
        )

    def folder_of(self, tag: str, stored: str) -> str:
        """A design's folder in this home, as an absolute path: a relative one (schema 6) is in the home
        wherever it is now; an absolute one of an older ledger that names some home's `designs/<tag>` is
        this home's own (the home was moved or copied); any other is taken as it is."""
        p = Path(stored)
        if not p.is_absolute() or p.parts[-2:] == ("designs", tag):
            p = self.home / (p if not p.is_absolute() else Path("designs", tag))
        return os.path.abspath(p)

    def designs(self) -> list[DesignRow]:
        return [self._design(r) for r in self.db.execute("SELECT * FROM designs ORDER BY created, tag")]

    def find_design(self, tag: str) -> DesignRow | None:
        """The design with exactly this tag, or None."""
        row = self.db.execute("SELECT * FROM designs WHERE tag=?", (tag,)).fetchone()
        return self._design(row) if row else None

    def design(self, tag: str) -> DesignRow:
        """The design with this tag or unique tag prefix (>= 4 characters); UserError otherwise."""
        rows = (
            self.db.execute(
                "SELECT * FROM designs WHERE substr(tag, 1, ?) = ? ORDER BY tag", (len(tag), tag)
            ).fetchall()
            if len(tag) >= 4
            else []
        )
        exact = [r for r in rows if r["tag"] == tag]
        if exact:
            return self._design(exact[0])
        if len(rows) == 1:
            return self._design(rows[0])
        if len(rows) > 1:
            raise UserError(f"design {tag!r} is ambiguous: {', '.join(r['tag'] for r in rows[:5])}")
        raise UserError(f"design {tag!r} not found in {self.path} (see `chelonia design list`)")

    def artifacts(self, tag: str) -> dict[str, str]:
        return {
            r["path"]: r["sha256"]
            for r in self.db.execute("SELECT path, sha256 FROM artifacts WHERE tag=? ORDER BY path", (tag,))
        }

    def same_body(self, body_tag: str, exclude: str) -> str | None:
        row = self.db.execute(
            "SELECT tag FROM designs WHERE body_tag=? AND tag<>? ORDER BY created DESC LIMIT 1", (body_tag, exclude)
        ).fetchone()
        return row["tag"] if row else None

    # runs -------------------------------------------------------------------------------------------
    def add_run(
        self,
        run_id: str,
        tag: str,
        env: str,
        algo: str,
        config: dict,
        seed: int,
        iterations: int,
        rollouts: int,
        options: dict | None = None,
        sim_version: str | None = None,
        owner: str | None = None,
    ) -> None:
        """Register a run; `options` are the environment's (the robot's port, camera, ...), kept for resume;
        `sim_version` is the simulator model that runs it (None for the robot); `owner`, the command that
        will execute it, holds its lease from this moment (in the same transaction)."""
        now = time.time()
        host, pid = host_pid()
        with self.transaction() as db:
            if owner is not None:
                db.execute("INSERT INTO leases VALUES (?,?,?,?,?,?)", (run_id, owner, host, pid, now, now))
            db.execute(
                "INSERT INTO runs (id, tag, env, algo, config, seed, status, iterations, rollouts, pid, host, "
                "created, updated, options, sim_version) VALUES (?,?,?,?,?,?,?,?,?,?,?,?,?,?,?)",
                (
                    run_id,
                    tag,
                    env,
                    algo,
                    json.dumps(config, sort_keys=True),
                    seed,
                    "created",
                    iterations,
                    rollouts,
                    None,
                    None,
                    now,
                    now,
                    json.dumps(options or {}, sort_keys=True),
                    sim_version,
                ),
            )

    def _run_dict(self, row: sqlite3.Row) -> dict[str, Any]:
        out = dict(row)
        out["config"] = json.loads(out["config"])
        out["options"] = json.loads(out["options"]) if out.get("options") else {}
        out["lease"] = self.lease(out["id"])
        return out

    def run(self, run_id: str) -> dict[str, Any]:
        """The run with this id or any unique prefix of it (>= 4 characters); UserError otherwise."""
        row = self.db.execute("SELECT * FROM runs WHERE id=?", (run_id,)).fetchone()
        if row is None:
            rows_ = (
                self.db.execute(
                    "SELECT * FROM runs WHERE substr(id, 1, ?) = ? ORDER BY id LIMIT 6", (len(run_id), run_id)
                ).fetchall()
                if len(run_id) >= 4
                else []
            )
            if len(rows_) != 1:
                raise UserError(
                    f"run {run_id!r} not found in {self.path} (see `chelonia runs`)"
                    if not rows_
                    else f"run {run_id!r} is ambiguous: {', '.join(r['id'] for r in rows_[:5])}"
                )
            row = rows_[0]
        return self._run_dict(row)

    def runs(self, tag: str | None = None) -> list[dict[str, Any]]:
        q = "SELECT * FROM runs" + (" WHERE tag=?" if tag else "") + " ORDER BY created, id"
        return [self._run_dict(row) for row in self.db.execute(q, (tag,) if tag else ()).fetchall()]

    def set_options(self, run_id: str, options: dict) -> None:
        with self.transaction() as db:
            db.execute(
                "UPDATE runs SET options=?, updated=? WHERE id=?",
                (json.dumps(options, sort_keys=True), time.time(), run_id),
            )

    # the lease: one owner per run -----------------------------------------------------------------
    def lease(self, run_id: str) -> dict[str, Any] | None:
        if not self.has_leases:  # an older ledger opened read-only
            return None
        row = self.db.execute("SELECT * FROM leases WHERE run=?", (run_id,)).fetchone()
        return dict(row) if row else None

    def _take(self, db: sqlite3.Connection, run_id: str, owner: str, now: float) -> None:
        """Make `owner` the run's lease holder (this process, now); RunBusy if another live owner holds it,
        UserError if the run is finished."""
        held = db.execute("SELECT * FROM leases WHERE run=?", (run_id,)).fetchone()
        status = db.execute("SELECT status FROM runs WHERE id=?", (run_id,)).fetchone()
        if held is not None and held["owner"] != owner and lease_live(dict(held), now):
            raise RunBusy(busy_text(run_id, dict(held), status is not None and status["status"] == "running", now))
        if status is not None and status["status"] == "finished":
            raise UserError(f"run {run_id} is already finished")
        host, pid = host_pid()  # `acquired`: when this process took it (a pid reused since is not this process)
        db.execute("INSERT OR REPLACE INTO leases VALUES (?,?,?,?,?,?)", (run_id, owner, host, pid, now, now))

    def claim(self, run_id: str, owner: str) -> None:
        """Make `owner` the run's one owner and executor (this process), atomically; RunBusy if another
        live owner holds it. The owner that created the run (or holds it queued) claims it as its own."""
        host, pid = host_pid()
        now = time.time()
        with self.transaction() as db:
            self._take(db, run_id, owner, now)
            db.execute(
                "UPDATE runs SET status='running', pid=?, host=?, updated=? WHERE id=?", (pid, host, now, run_id)
            )

    def hold(self, run_ids: list[str], owner: str) -> None:
        """Make `owner` the holder of every run, all or none (RunBusy names the first one held by a live
        owner), without changing their status: the runs a command will execute, queued ones included."""
        now = time.time()
        with self.transaction() as db:
            for rid in run_ids:
                held = db.execute("SELECT owner FROM leases WHERE run=?", (rid,)).fetchone()
                if held is None or held["owner"] != owner:
                    self._take(db, rid, owner, now)

    def heartbeat(self, run_ids: list[str], owner: str) -> tuple[list[str], list[str]]:
        """Refresh the owner's leases: (the run ids now held by another owner, those held by no one — given
        back, e.g. finished by a worker of this owner)."""
        taken, free = [], []
        now = time.time()
        with self.transaction() as db:
            for rid in run_ids:
                cur = db.execute("UPDATE leases SET heartbeat=? WHERE run=? AND owner=?", (now, rid, owner))
                if cur.rowcount == 0:
                    other = db.execute("SELECT 1 FROM leases WHERE run=?", (rid,)).fetchone()
                    (taken if other is not None else free).append(rid)
        return taken, free

    def release(self, run_id: str, owner: str, status: str | None) -> None:
        """Give the run up, if `owner` still holds it, with its new status (finished or interrupted); None
        keeps the status, except that a run left running is interrupted."""
        with self.transaction() as db:
            cur = db.execute("DELETE FROM leases WHERE run=? AND owner=?", (run_id, owner))
            if cur.rowcount:
                if status is None:
                    db.execute(
                        "UPDATE runs SET status='interrupted', updated=? WHERE id=? AND status='running'",
                        (time.time(), run_id),
                    )
                else:
                    db.execute("UPDATE runs SET status=?, updated=? WHERE id=?", (status, time.time(), run_id))

    def _owned(self, db: sqlite3.Connection, run_id: str, owner: str | None) -> None:
        if owner is None:
            return
        held = db.execute("SELECT owner, pid, host FROM leases WHERE run=?", (run_id,)).fetchone()
        if held is None or held["owner"] != owner:
            by = f" by process {held['pid']} on {held['host']}" if held is not None else ""
            raise LeaseLost(f"run {run_id} was taken over{by}; this process stops writing to it")

    # results (append-only) --------------------------------------------------------------------------
    def add_rollout(
        self,
        run_id: str,
        k: int,
        n: int,
        attempt: int,
        kind: str,
        theta: list,
        q_digest: str,
        reward: float | None,
        valid: bool,
        reason: str | None,
        info: dict,
        owner: str | None = None,
    ) -> None:
        with self.transaction() as db:
            self._owned(db, run_id, owner)
            db.execute(
                "INSERT INTO rollouts VALUES (?,?,?,?,?,?,?,?,?,?,?,?)",
                (
                    run_id,
                    k,
                    n,
                    attempt,
                    kind,
                    json.dumps(theta),
                    q_digest,
                    reward,
                    int(valid),
                    reason,
                    json.dumps(info, sort_keys=True),
                    time.time(),
                ),
            )

    def add_iteration(
        self,
        run_id: str,
        k: int,
        mean_theta: list,
        mean_reward: float | None,
        mean_valid: bool,
        best_reward: float | None,
        state: dict,
        rng: dict,
        owner: str | None = None,
    ) -> None:
        with self.transaction() as db:
            self._owned(db, run_id, owner)
            db.execute(
                "INSERT INTO iterations VALUES (?,?,?,?,?,?,?,?,?)",
                (
                    run_id,
                    k,
                    json.dumps(mean_theta),
                    mean_reward,
                    int(mean_valid),
                    best_reward,
                    json.dumps(state),
                    json.dumps(rng),
                    time.time(),
                ),
            )
            db.execute("UPDATE runs SET updated=? WHERE id=?", (time.time(), run_id))

    def iterations(self, run_id: str) -> list[dict[str, Any]]:
        out = []
        for row in self.db.execute("SELECT * FROM iterations WHERE run=? ORDER BY k", (run_id,)):
            d = dict(row)
            for key in ("mean_theta", "state", "rng"):
                d[key] = json.loads(d[key])
            out.append(d)
        return out

    def progress(self, run_ids: list[str]) -> dict[str, tuple[int, float | None, str]]:
        """(iterations done, last mean-policy reward, status) of each run."""
        out = {}
        for rid in run_ids:
            done = self.db.execute("SELECT COUNT(*) FROM iterations WHERE run=?", (rid,)).fetchone()[0]
            last = self.db.execute(
                "SELECT mean_reward FROM iterations WHERE run=? ORDER BY k DESC LIMIT 1", (rid,)
            ).fetchone()
            status = self.db.execute("SELECT status FROM runs WHERE id=?", (rid,)).fetchone()
            out[rid] = (done, last[0] if last else None, status[0] if status else "?")
        return out

    def rollouts_done(self, run_ids: list[str]) -> dict[str, int]:
        """Rollouts with a final result so far (retries of one trial count once), per run."""
        return {
            rid: self.db.execute(
                "SELECT COUNT(*) FROM (SELECT DISTINCT k, n FROM rollouts WHERE run=?)", (rid,)
            ).fetchone()[0]
            for rid in run_ids
        }

    def rollouts(self, run_id: str, k: int | None = None) -> list[dict[str, Any]]:
        q = "SELECT * FROM rollouts WHERE run=?" + (" AND k=?" if k is not None else "") + " ORDER BY k, n, attempt"
        out = []
        for row in self.db.execute(q, (run_id, k) if k is not None else (run_id,)):
            d = dict(row)
            d["theta"] = json.loads(d["theta"])
            d["info"] = json.loads(d["info"]) if d["info"] else {}
            out.append(d)
        return out

    # evaluations ------------------------------------------------------------------------------------
    def add_evaluation(
        self,
        eval_id: str,
        run_id: str,
        env: str,
        repeats: int,
        options: dict | None = None,
        sim_version: str | None = None,
    ) -> None:
        with self.transaction() as db:
            db.execute(
                "INSERT INTO evaluations (id, run, env, repeats, status, created, options, sim_version) "
                "VALUES (?,?,?,?,?,?,?,?)",
                (
                    eval_id,
                    run_id,
                    env,
                    repeats,
                    "running",
                    time.time(),
                    json.dumps(options or {}, sort_keys=True),
                    sim_version,
                ),
            )

    def add_eval_result(
        self, eval_id: str, k: int, r: int, reward: float | None, valid: bool, reason: str | None, info: dict
    ) -> None:
        with self.transaction() as db:
            db.execute(
                "INSERT INTO eval_results VALUES (?,?,?,?,?,?,?)",
                (eval_id, k, r, reward, int(valid), reason, json.dumps(info, sort_keys=True)),
            )

    def finish_evaluation(self, eval_id: str, status: str = "finished") -> None:
        with self.transaction() as db:
            db.execute("UPDATE evaluations SET status=? WHERE id=?", (status, eval_id))

    def evaluations(self, run_id: str | None = None) -> list[dict[str, Any]]:
        q = "SELECT * FROM evaluations" + (" WHERE run=?" if run_id else "") + " ORDER BY created"
        out = []
        for row in self.db.execute(q, (run_id,) if run_id else ()).fetchall():
            d = dict(row)
            d["options"] = json.loads(d["options"]) if d.get("options") else {}
            d["results"] = [
                dict(r)
                for r in self.db.execute(
                    "SELECT k, r, reward, valid, reason FROM eval_results WHERE eval=? ORDER BY k, r", (d["id"],)
                )
            ]
            out.append(d)
        return out

    # co-design studies: appended, never changed ------------------------------------------------------
    def has_table(self, name: str) -> bool:
        """Whether the ledger has table `name` (an old ledger opened read-only may not)."""
        q = "SELECT 1 FROM sqlite_master WHERE type='table' AND name=?"
        return self.db.execute(q, (name,)).fetchone() is not None

    def add_study(self, study_id: str, spec: dict[str, Any]) -> None:
        with self.transaction() as db:
            db.execute("INSERT INTO studies VALUES (?,?,?)", (study_id, json.dumps(spec, sort_keys=True), time.time()))

    def study_row(self, study_id: str) -> dict[str, Any] | None:
        """A study's id, settings and creation time, or None."""
        if not self.has_table("studies"):
            return None
        row = self.db.execute("SELECT * FROM studies WHERE id=?", (study_id,)).fetchone()
        return None if row is None else {"id": row["id"], "spec": json.loads(row["spec"]), "created": row["created"]}

    def study_ids(self) -> list[str]:
        if not self.has_table("studies"):
            return []
        return [r["id"] for r in self.db.execute("SELECT id FROM studies ORDER BY created, id")]

    def add_candidate(self, study_id: str, values: dict[str, Any]) -> None:
        """Append a candidate row (its columns as values, JSON already encoded); sqlite3.IntegrityError
        when the study already has this candidate number."""
        cols = ["study", *values, "created"]
        with self.transaction() as db:
            db.execute(
                f"INSERT INTO candidates ({', '.join(cols)}) VALUES ({', '.join('?' * len(cols))})",
                (study_id, *values.values(), time.time()),
            )

    def candidate_rows(self, study_id: str) -> list[sqlite3.Row]:
        return self.db.execute("SELECT * FROM candidates WHERE study=? ORDER BY n", (study_id,)).fetchall()


def recorded_version(row: dict[str, Any]) -> str | None:
    """The simulator model a run or evaluation was recorded with (None for the robot); rows from
    before the model was recorded are model 1."""
    return row.get("sim_version") or ("1" if row["env"].startswith("sim:") else None)


def host_pid() -> tuple[str, int]:
    return socket.gethostname(), os.getpid()


def process_state(pid: int | None) -> str | None:
    """The state letter of process `pid` on this host (R, S, T stopped, Z zombie, ...), None if there is none."""
    if not pid:
        return None
    try:
        with open(f"/proc/{pid}/stat") as f:
            return f.read().rsplit(") ", 1)[-1][:1]
    except OSError:
        return None


def process_started(pid: int) -> float | None:
    """When process `pid` on this host started (epoch seconds), if /proc says."""
    try:
        with open(f"/proc/{pid}/stat") as f:
            ticks = int(f.read().rsplit(") ", 1)[-1].split()[19])
        with open("/proc/stat") as f:
            boot = next(int(line.split()[1]) for line in f if line.startswith("btime "))
        return boot + ticks / os.sysconf("SC_CLK_TCK")
    except (OSError, ValueError, IndexError, StopIteration):
        return None


def pid_alive(pid: int | None, since: float | None = None) -> bool:
    """Whether process `pid` on this host is alive: it exists, is not a zombie (finished but not yet
    reaped) and — given `since`, when it took its lease — started before then (not a new process that
    was given a dead one's pid). A stopped process (Ctrl-Z, SIGSTOP) is alive."""
    if not pid:
        return False
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return False
    except PermissionError:
        pass
    if process_state(pid) == "Z":
        return False
    started = process_started(pid) if since is not None else None
    return started is None or since is None or started <= since + 2.0


def lease_live(lease: dict[str, Any] | None, now: float | None = None) -> bool:
    """Whether a lease's owner lives. On this host: while its process does, however old the heartbeat
    (a stopped process is not dead, a dead one is dead at once). From another host, which this one
    cannot look into: while its heartbeat is fresher than LEASE_S."""
    if lease is None:
        return False
    if lease["host"] == socket.gethostname():
        return pid_alive(lease["pid"], lease.get("acquired"))
    return (now or time.time()) - lease["heartbeat"] <= LEASE_S


def busy_text(run_id: str, held: dict[str, Any], running: bool = True, now: float | None = None) -> str:
    """The one line that refuses to run a run another live owner holds (`running`: executing already;
    else queued by a command that holds it and will execute it)."""
    now = now or time.time()
    pid = held["pid"]
    doing = "running in" if running else "queued in"
    text = f"run {run_id} is {doing} process {pid} on {held['host']}"
    if not running:
        text += ", which holds it and will execute it"
    if held["host"] == socket.gethostname() and process_state(pid) == "T":
        text += f"; that process is stopped (`kill -CONT {pid}` lets it go on)"
    return text + f"; heartbeat {now - held['heartbeat']:.0f} s ago; wait for it or stop it first"


def _relative_folder(home: Path, tag: str, folder: str) -> str:
    """A design folder as the ledger stores it: relative to the home when it is inside it, or when it is
    some home's `designs/<tag>` (an absolute path of an older ledger, written before the home moved)."""
    p = Path(folder)
    if not p.is_absolute():
        return folder
    try:
        return p.relative_to(Path(os.path.abspath(home))).as_posix()
    except ValueError:
        pass
    try:
        return p.relative_to(Path(home).resolve()).as_posix()
    except ValueError:
        pass
    return f"designs/{tag}" if p.parts[-2:] == ("designs", tag) else folder
