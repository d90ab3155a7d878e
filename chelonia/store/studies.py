"""Co-design studies in the ledger: a study's settings, and its candidates, each added once in one
transaction when its score (or the reason it is infeasible) is known. Append-only like the rest.
A candidate's secondary objectives have their column since ledger schema 5; candidates recorded
before read with none."""

from __future__ import annotations

import json
import sqlite3
import time
from dataclasses import dataclass, field
from typing import Any

from chelonia.errors import UserError
from chelonia.store.ledger import Ledger


@dataclass(frozen=True)
class Candidate:
    n: int  # 0, 1, ... in the order the optimiser proposed them
    params: dict[str, float]
    tag: str | None  # None when the design could not be made
    parent: str | None
    score: float | None  # None when infeasible
    stderr: float | None
    reason: str | None  # why the candidate is infeasible (None when scored)
    runs: list[str]
    scores: dict[str, list[float]]  # per environment: the final mean-policy reward of each session
    secondary: dict[str, float | None] = field(default_factory=dict)  # chelonia.jobs.secondaries, by name

    @property
    def feasible(self) -> bool:
        return self.score is not None

    def to_json(self) -> dict[str, Any]:
        return {
            "n": self.n,
            "params": self.params,
            "tag": self.tag,
            "parent": self.parent,
            "score": self.score,
            "stderr": self.stderr,
            "reason": self.reason,
            "runs": self.runs,
            "scores": self.scores,
            "secondary": self.secondary,
        }


def add_study(ledger: Ledger, study_id: str, spec: dict[str, Any]) -> None:
    with ledger.transaction() as db:
        db.execute("INSERT INTO studies VALUES (?,?,?)", (study_id, json.dumps(spec, sort_keys=True), time.time()))


def _recorded(ledger: Ledger) -> bool:
    """Whether the ledger has the studies table (a ledger of schema < 4 opened read-only has not)."""
    return ledger.db.execute("SELECT 1 FROM sqlite_master WHERE type='table' AND name='studies'").fetchone() is not None


def study(ledger: Ledger, study_id: str) -> dict[str, Any]:
    """A study's settings and creation time; UserError when the ledger has no such study."""
    row = ledger.db.execute("SELECT * FROM studies WHERE id=?", (study_id,)).fetchone() if _recorded(ledger) else None
    if row is None:
        raise UserError(f"study {study_id!r} not found in {ledger.path} (see `chelonia studies`)")
    return {"id": row["id"], "spec": json.loads(row["spec"]), "created": row["created"]}


def studies(ledger: Ledger) -> list[dict[str, Any]]:
    if not _recorded(ledger):
        return []
    return [study(ledger, r["id"]) for r in ledger.db.execute("SELECT id FROM studies ORDER BY created, id")]


def add_candidate(ledger: Ledger, study_id: str, c: Candidate) -> None:
    try:
        with ledger.transaction() as db:
            db.execute(
                "INSERT INTO candidates (study, n, params, tag, parent, score, stderr, reason, runs, scores, "
                "created, secondary) VALUES (?,?,?,?,?,?,?,?,?,?,?,?)",
                (
                    study_id,
                    c.n,
                    json.dumps(c.params),
                    c.tag,
                    c.parent,
                    c.score,
                    c.stderr,
                    c.reason,
                    json.dumps(c.runs),
                    json.dumps(c.scores, sort_keys=True),
                    time.time(),
                    json.dumps(c.secondary, sort_keys=True),
                ),
            )
    except sqlite3.IntegrityError:
        raise UserError(
            f"study {study_id}: candidate {c.n} was recorded by another process; "
            f"is the study being continued elsewhere?"
        ) from None


def candidates(ledger: Ledger, study_id: str) -> list[Candidate]:
    rows = ledger.db.execute("SELECT * FROM candidates WHERE study=? ORDER BY n", (study_id,)).fetchall()
    return [
        Candidate(
            r["n"],
            json.loads(r["params"]),
            r["tag"],
            r["parent"],
            r["score"],
            r["stderr"],
            r["reason"],
            json.loads(r["runs"]),
            json.loads(r["scores"]),
            _secondary(r),
        )
        for r in rows
    ]


def _secondary(row: sqlite3.Row) -> dict[str, float | None]:
    """A candidate's secondary objectives; none for one recorded before schema 5 (or in a schema-4
    ledger opened read-only, which has no such column)."""
    text = row["secondary"] if "secondary" in row.keys() else None
    return json.loads(text) if text else {}
