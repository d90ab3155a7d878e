"""The SQLite ledger: designs, artifacts, runs, iterations, rollouts and evaluations.

One database, $CHELONIA_HOME/chelonia.sqlite, in WAL mode with a busy timeout so several
processes can write at once. Transactions are short: every rollout is its own commit. Results are
append-only: a rollout, an iteration or an evaluation result is added once and never replaced.
A run has one owner at a time: a lease row with a heartbeat; every rollout the owner commits
checks, in the same transaction, that the lease is still its own.
"""

from __future__ import annotations

import json
import os
import socket
import sqlite3
import time
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Callable, TypeVar

from chelonia.errors import UserError

SCHEMA = 5
DB_NAME = "chelonia.sqlite"
LEASE_S = 30.0  # a lease whose heartbeat is older than this is stale and may be taken over
OPEN_RETRY_S = 30.0  # how long opening a busy new ledger is retried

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
# columns added since schema 1: (table, column, declaration); sim_version (schema 3): the simulator model;
# schema 4 added the tables of co-design studies and their candidates (chelonia.store.studies); schema 5 each
# candidate's secondary objectives (NULL for candidates recorded before)
ADDED_COLUMNS = (
    ("runs", "options", "TEXT"),
    ("evaluations", "options", "TEXT"),
    ("runs", "sim_version", "TEXT"),
    ("evaluations", "sim_version", "TEXT"),
    ("candidates", "secondary", "TEXT"),
)

T = TypeVar("T")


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
    folder: str
    created: float


def _locked(e: sqlite3.OperationalError) -> bool:
    text = str(e).lower()
    return "locked" in text or "busy" in text


def _retry_busy(step: Callable[[], T]) -> T:
    """Run `step`, retrying while another process holds the database (a new home opened at once)."""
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


class Ledger:
    """A connection to the ledger of one home folder. `read_only` opens an existing ledger without
    writing anything (a read-only home still lists and shows); `durable` makes every commit reach the
    disk before it returns (synchronous = FULL: a power cut loses no committed robot trial)."""

    def __init__(self, home: Path, read_only: bool = False, durable: bool = False):
        self.home = Path(home)
        self.path = self.home / DB_NAME
        self.read_only = read_only
        try:
            if read_only:
                self.db = self._open_read_only()
            else:
                self.home.mkdir(parents=True, exist_ok=True)
                self.db = sqlite3.connect(self.path, timeout=30.0, isolation_level=None)
                self.db.execute("PRAGMA busy_timeout = 30000")
                _retry_busy(lambda: self.db.execute("PRAGMA journal_mode = WAL"))
                self.set_durable(durable)
                _retry_busy(self._migrate)
        except sqlite3.DatabaseError as e:
            damaged = "not a database" in str(e) or "malformed" in str(e)
            raise UserError(
                f"ledger {self.path}: cannot open ({e})"
                + (
                    "; the file is damaged: restore it from a backup or choose another --home"
                    if damaged
                    else "; is the disk full or the folder not writable?"
                )
            ) from None
        self.db.row_factory = sqlite3.Row
        self.has_leases = (
            self.db.execute("SELECT 1 FROM sqlite_master WHERE type='table' AND name='leases'").fetchone() is not None
        )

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
                self._check_schema(db)
                return db
            except sqlite3.OperationalError:
                if db is not None:
                    db.close()
                if mode == "immutable=1":
                    raise
        raise AssertionError("unreachable")

    def _check_schema(self, db: sqlite3.Connection) -> None:
        have = db.execute("SELECT name FROM sqlite_master WHERE type='table' AND name='meta'").fetchone()
        if have:
            row = db.execute("SELECT value FROM meta WHERE key='schema'").fetchone()
            version = int(row[0]) if row else SCHEMA
            if version > SCHEMA:
                raise UserError(
                    f"ledger {self.path} has schema {version}, newer than this chelonia reads "
                    f"({SCHEMA}); upgrade chelonia"
                )

    def _migrate(self) -> None:
        self._check_schema(self.db)
        with self.transaction():
            for stmt in DDL.strip().split(";"):
                if stmt.strip():
                    self.db.execute(stmt)
            for table, column, decl in ADDED_COLUMNS:
                have = {r[1] for r in self.db.execute(f"PRAGMA table_info({table})")}
                if column not in have:
                    self.db.execute(f"ALTER TABLE {table} ADD COLUMN {column} {decl}")
            self.db.execute("INSERT OR REPLACE INTO meta VALUES ('schema', ?)", (str(SCHEMA),))

    def set_durable(self, durable: bool) -> None:
        self.db.execute(f"PRAGMA synchronous = {'FULL' if durable else 'NORMAL'}")

    @property
    def synchronous(self) -> int:
        """SQLite's synchronous level of this connection (1 NORMAL, 2 FULL)."""
        return int(self.db.execute("PRAGMA synchronous").fetchone()[0])

    def close(self) -> None:
        self.db.close()

    def __enter__(self) -> "Ledger":
        return self

    def __exit__(self, *exc) -> None:
        self.close()

    class _Tx:
        def __init__(self, db: sqlite3.Connection):
            self.db = db

        def __enter__(self):
            self.db.execute("BEGIN IMMEDIATE")
            return self.db

        def __exit__(self, kind, value, tb):
            self.db.execute("COMMIT" if kind is None else "ROLLBACK")

    def transaction(self) -> "_Tx":
        """A short write transaction (BEGIN IMMEDIATE ... COMMIT)."""
        if self.read_only:
            raise UserError(f"ledger {self.path}: opened read-only; this command needs to write to it")
        return Ledger._Tx(self.db)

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
        changes only through `set_lineage`)."""
        with self.transaction() as db:
            db.execute(
                "INSERT INTO designs VALUES (?,?,?,?,?,?,?,?) ON CONFLICT (tag) DO UPDATE SET "
                "body_tag=excluded.body_tag, spec=excluded.spec, fin=excluded.fin, folder=excluded.folder",
                (tag, body_tag, label, parent, json.dumps(spec, sort_keys=True), fin, folder, time.time()),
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
            row["folder"],
            row["created"],
        )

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
    ) -> None:
        """Register a run; `options` are the environment's (the robot's port, camera, ...), kept for resume;
        `sim_version` is the simulator model that runs it (None for the robot)."""
        now = time.time()
        with self.transaction() as db:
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

    def claim(self, run_id: str, owner: str) -> None:
        """Make `owner` the run's one owner, atomically; RunBusy if another live owner holds it."""
        host, pid = host_pid()
        now = time.time()
        with self.transaction() as db:
            held = db.execute("SELECT * FROM leases WHERE run=?", (run_id,)).fetchone()
            if held is not None and held["owner"] != owner and lease_live(dict(held), now):
                raise RunBusy(
                    f"run {run_id} is running in process {held['pid']} on {held['host']} "
                    f"(heartbeat {now - held['heartbeat']:.0f} s ago); wait for it or stop it first"
                )
            status = db.execute("SELECT status FROM runs WHERE id=?", (run_id,)).fetchone()
            if status is not None and status["status"] == "finished":
                raise UserError(f"run {run_id} is already finished")
            db.execute("INSERT OR REPLACE INTO leases VALUES (?,?,?,?,?,?)", (run_id, owner, host, pid, now, now))
            db.execute(
                "UPDATE runs SET status='running', pid=?, host=?, updated=? WHERE id=?", (pid, host, now, run_id)
            )

    def heartbeat(self, run_ids: list[str], owner: str) -> list[str]:
        """Refresh the owner's leases; the run ids whose lease it no longer holds."""
        lost = []
        with self.transaction() as db:
            for rid in run_ids:
                cur = db.execute("UPDATE leases SET heartbeat=? WHERE run=? AND owner=?", (time.time(), rid, owner))
                if cur.rowcount == 0:
                    lost.append(rid)
        return lost

    def release(self, run_id: str, owner: str, status: str) -> None:
        """Give the run up with its new status (finished or interrupted), if `owner` still holds it."""
        with self.transaction() as db:
            cur = db.execute("DELETE FROM leases WHERE run=? AND owner=?", (run_id, owner))
            if cur.rowcount:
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


def pid_alive(pid: int | None) -> bool:
    """Whether process `pid` on this host is alive (a zombie, finished but not yet reaped, is not)."""
    if not pid:
        return False
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return False
    except PermissionError:
        return True
    try:
        with open(f"/proc/{pid}/stat") as f:
            return f.read().split(") ")[-1][:1] != "Z"
    except OSError:
        return True


def lease_live(lease: dict[str, Any] | None, now: float | None = None) -> bool:
    """A lease is live while its heartbeat is fresh and, on this host, its process exists."""
    if lease is None:
        return False
    if (now or time.time()) - lease["heartbeat"] > LEASE_S:
        return False
    return lease["host"] != socket.gethostname() or pid_alive(lease["pid"])
