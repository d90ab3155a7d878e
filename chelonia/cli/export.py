"""`chelonia export runs`: the ledger's rollouts as CSV or Parquet, one row per rollout attempt."""

from __future__ import annotations

from pathlib import Path
from typing import Optional

import typer

from chelonia.cli.common import JSON, read_ledger
from chelonia.cli.output import console, print_json
from chelonia.errors import UserError


def export_runs(
    runs: Optional[list[str]] = typer.Argument(None, help="run ids (or unique prefixes); default every run"),
    csv_path: Optional[Path] = typer.Option(None, "--csv", help="write the table as CSV to this file"),
    parquet_path: Optional[Path] = typer.Option(
        None, "--parquet", help="write the table as Parquet to this file (needs pyarrow: chelonia\\[export])"
    ),
    design: Optional[str] = typer.Option(None, "--design", help="only the runs of this design (tag or prefix)"),
    json_out: bool = JSON,
) -> None:
    """Every rollout of the runs as a table (CSV or Parquet): run, design, env, algo, iteration, reward, valid.

    A row per rollout attempt, with its run's settings and what the environment reported (README, "Tables")."""
    from chelonia.jobs.exports import rollout_rows, write_csv, write_parquet

    if csv_path is None and parquet_path is None:
        raise UserError("export runs: name a file with --csv PATH and/or --parquet PATH")
    if csv_path is not None and parquet_path is not None and csv_path.resolve() == parquet_path.resolve():
        raise UserError(f"--csv and --parquet name the same file {csv_path}")
    with read_ledger() as led:
        ids = list(runs or [])
        if design:
            tag = led.design(design).tag
            ids = [r["id"] for r in led.runs(tag) if not ids or r["id"] in {led.run(i)["id"] for i in ids}]
            if not ids:
                raise UserError(f"--design {design}: design {tag} has no runs")
        rows, columns, types = rollout_rows(led, ids or None)
    if parquet_path is not None:  # the one that may lack its library goes first: then nothing is written
        write_parquet(rows, columns, types, parquet_path)
    if csv_path is not None:
        write_csv(rows, columns, csv_path)
    written = [str(p) for p in (csv_path, parquet_path) if p is not None]
    n_runs = len({r["run"] for r in rows})
    if json_out:
        print_json({"rows": len(rows), "runs": n_runs, "columns": columns, "files": written})
    else:
        console.print(
            f"{len(rows)} rollouts of {n_runs} runs, {len(columns)} columns: {' '.join(written)}", highlight=False
        )
