"""The ledger's rollouts as a table for a lab's own analysis (pandas, R, a spreadsheet): one row per
rollout attempt, CSV or Parquet.

Columns, in this order: the run's (run, design, label, fin, env, algo, config as JSON, seed, run_status,
sim_version, and the co-design study and candidate it learned for, empty when none), the rollout's
(iteration, rollout, attempt, final: whether it is the attempt that counted, kind: sample or mean,
reward in cm, valid, reason, created as UTC ISO 8601), then every number, flag or text the environment
reported for it (distance_cm, energy_j, stall_share, ...; lists such as the trajectories are left out,
`chelonia policy export` writes a policy's). A retried trial has one row per attempt; `final` marks the
one its learner was told. Files are written whole (to a temporary file beside the target, then renamed)
or not at all.
"""

from __future__ import annotations

import csv
import datetime
import json
import os
import tempfile
from pathlib import Path
from typing import Any, Callable

from chelonia.errors import UserError
from chelonia.jobs.loop import status_of
from chelonia.store import studies
from chelonia.store.ledger import Ledger

RUN_COLUMNS = ("run", "design", "label", "fin", "env", "algo", "config", "seed", "run_status", "sim_version")
STUDY_COLUMNS = ("study", "candidate")
ROLLOUT_COLUMNS = ("iteration", "rollout", "attempt", "final", "kind", "reward", "valid", "reason", "created")
COLUMNS = RUN_COLUMNS + STUDY_COLUMNS + ROLLOUT_COLUMNS
TYPES = {
    "seed": "int",
    "candidate": "int",
    "iteration": "int",
    "rollout": "int",
    "attempt": "int",
    "final": "bool",
    "valid": "bool",
    "reward": "float",
}


def _study_of(led: Ledger) -> dict[str, tuple[str, int]]:
    """run id -> (study, candidate n) for every run a co-design candidate learned."""
    out: dict[str, tuple[str, int]] = {}
    for row in studies.studies(led):
        for c in studies.candidates(led, row["id"]):
            for rid in c.runs:
                out.setdefault(rid, (row["id"], c.n))
    return out


def rollout_rows(
    led: Ledger, run_ids: list[str] | None = None
) -> tuple[list[dict[str, Any]], list[str], dict[str, str]]:
    """(rows, columns, column types): a row per rollout attempt of the runs `run_ids` (ids or unique prefixes;
    all runs when None), in run, iteration, rollout, attempt order; the columns those rows have (the module's
    docstring) and each one's type (int, float, bool or str)."""
    runs = [led.run(r) for r in run_ids] if run_ids else led.runs()
    runs = list({r["id"]: r for r in runs}.values())
    of_study = _study_of(led)
    designs: dict[str, Any] = {}
    rows: list[dict[str, Any]] = []
    extra: dict[str, str] = {}  # environment-reported column -> its type
    for run in runs:
        if run["tag"] not in designs:
            designs[run["tag"]] = led.find_design(run["tag"])
        d = designs[run["tag"]]
        study, cand = of_study.get(run["id"], (None, None))
        base = {
            "run": run["id"],
            "design": run["tag"],
            "label": d.label if d else None,
            "fin": d.fin if d else None,
            "env": run["env"],
            "algo": run["algo"],
            "config": json.dumps(run["config"], sort_keys=True),
            "seed": run["seed"],
            "run_status": status_of(run),
            "sim_version": run.get("sim_version"),
            "study": study,
            "candidate": cand,
        }
        trials = led.rollouts(run["id"])
        last = {(t["k"], t["n"]): t["attempt"] for t in trials}
        for t in trials:
            row = {
                **base,
                "iteration": t["k"],
                "rollout": t["n"],
                "attempt": t["attempt"],
                "final": last[(t["k"], t["n"])] == t["attempt"],
                "kind": t["kind"],
                "reward": t["reward"],
                "valid": bool(t["valid"]),
                "reason": t["reason"],
                "created": datetime.datetime.fromtimestamp(t["created"], datetime.UTC).isoformat(),
            }
            for key, value in sorted(t["info"].items()):
                kind = _kind(value)
                if kind is None:
                    continue
                name = key if key not in COLUMNS else f"info_{key}"
                extra[name] = kind if extra.get(name, kind) == kind else "str"
                row[name] = value
            rows.append(row)
    columns = list(COLUMNS) + sorted(extra)
    return rows, columns, {**{c: TYPES.get(c, "str") for c in COLUMNS}, **extra}


def _kind(value: Any) -> str | None:
    if isinstance(value, bool):
        return "bool"
    if isinstance(value, (int, float)):
        return "float"
    if isinstance(value, str):
        return "str"
    return None  # lists and tables: not a column


def _write_whole(path: Path, write: Callable[[Path], None]) -> None:
    """`write(tmp)` to a temporary file beside `path`, then renamed to `path`; nothing left on failure."""
    path = Path(path)
    if not path.parent.is_dir():
        raise UserError(f"{path}: its folder {path.parent} does not exist")
    fd, tmp = tempfile.mkstemp(prefix=f".{path.name}-", dir=path.parent)
    os.close(fd)
    try:
        write(Path(tmp))
        os.replace(tmp, path)
    finally:
        if os.path.exists(tmp):
            os.unlink(tmp)


def write_csv(rows: list[dict[str, Any]], columns: list[str], path: Path) -> None:
    """The rows as CSV (UTF-8, a header row; an empty cell for a missing value)."""

    def write(tmp: Path) -> None:
        with open(tmp, "w", newline="", encoding="utf-8") as f:
            w = csv.DictWriter(f, fieldnames=columns, restval="", extrasaction="raise")
            w.writeheader()
            for r in rows:
                w.writerow(r)  # floats as repr: they read back exactly

    _write_whole(path, write)


def write_parquet(rows: list[dict[str, Any]], columns: list[str], types: dict[str, str], path: Path) -> None:
    """The rows as Parquet (pyarrow): int64, float64, bool and string columns, nulls for missing values."""
    try:
        import pyarrow as pa
        import pyarrow.parquet as pq
    except ImportError:
        raise UserError("--parquet needs pyarrow: pip install 'chelonia[export]' (or use --csv)") from None
    arrow = {"int": pa.int64(), "float": pa.float64(), "bool": pa.bool_(), "str": pa.string()}
    schema = pa.schema([(c, arrow[types.get(c, "str")]) for c in columns])
    cells = {c: [_cell(r.get(c), types.get(c, "str")) for r in rows] for c in columns}
    table = pa.table(cells, schema=schema)
    _write_whole(path, lambda tmp: pq.write_table(table, tmp))


def _cell(value: Any, kind: str) -> Any:
    if value is None:
        return None
    if kind == "float":
        return float(value)
    if kind == "str" and not isinstance(value, str):
        return json.dumps(value)
    return value
