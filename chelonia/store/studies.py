"""Co-design studies in the ledger: a study's settings, and its candidates, each added once in one
transaction when its score (or the reason it is infeasible) is known. Append-only like the rest.
A candidate's secondary objectives have their column since ledger schema 5; candidates recorded
before read with none."""

from __future__ import annotations

import json
import sqlite3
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
    ledger.add_study(study_id, spec)


def study(ledger: Ledger, study_id: str) -> dict[str, Any]:
    """A study's settings and creation time; UserError when the ledger has no such study."""
    row = ledger.study_row(study_id)
    if row is None:
        raise UserError(f"study {study_id!r} not found in {ledger.path} (see `chelonia studies`)")
    return row


def studies(ledger: Ledger) -> list[dict[str, Any]]:
    return [study(ledger, i) for i in ledger.study_ids()]


def add_candidate(ledger: Ledger, study_id: str, c: Candidate) -> None:
    values = {
        "n": c.n,
        "params": json.dumps(c.params),
        "tag": c.tag,
        "parent": c.parent,
        "score": c.score,
        "stderr": c.stderr,
        "reason": c.reason,
        "runs": json.dumps(c.runs),
        "scores": json.dumps(c.scores, sort_keys=True),
        "secondary": json.dumps(c.secondary, sort_keys=True),
    }
    try:
        ledger.add_candidate(study_id, values)
    except sqlite3.IntegrityError:
        raise UserError(
            f"study {study_id}: candidate {c.n} was recorded by another process; "
            f"is the study being continued elsewhere?"
        ) from None


def candidates(ledger: Ledger, study_id: str) -> list[Candidate]:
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
        for r in ledger.candidate_rows(study_id)
    ]


def _secondary(row: sqlite3.Row) -> dict[str, float | None]:
    """A candidate's secondary objectives; none for one recorded before schema 5 (or in a schema-4
    ledger opened read-only, which has no such column)."""
    text = row["secondary"] if "secondary" in row.keys() else None
    return json.loads(text) if text else {}
