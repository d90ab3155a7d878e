"""`chelonia codesign` and `chelonia studies`: co-design studies of fin and gait, and their pages."""

from __future__ import annotations

from pathlib import Path
from typing import Optional

import typer

from chelonia.cli.common import home_to_write, JSON, compact_table, id_column, read_ledger
from chelonia.cli.output import console, err_console, print_json
from chelonia.errors import UserError
from chelonia.store.ledger import Ledger


def codesign_cmd(
    tag: Optional[str] = typer.Argument(None, help="the design to start from (tag or unique prefix)"),
    env: list[str] = typer.Option([], "--env", help="simulated medium, repeatable (default sim:poppy)"),
    objective: str = typer.Option("mean", "--objective", help="over several --env: mean | worst"),
    budget: int = typer.Option(40, "--budget", help="candidates to propose"),
    algo: str = typer.Option("groups", "--algo", help="the inner learner: groups | power | cma | random"),
    iterations: int = typer.Option(10, "--iterations", help="learning iterations per session"),
    rollouts: int = typer.Option(20, "--rollouts", help="rollouts per iteration (plus one of the mean policy)"),
    sessions: int = typer.Option(3, "--sessions", help="sessions per candidate and medium, seeds seed .. seed+N-1"),
    seed: int = typer.Option(0, "--seed", help="seeds the optimiser and the sessions"),
    vary: list[str] = typer.Option(
        [],
        "--vary",
        help="also search a number field, e.g. fin.span_ratio=0.6:1.0, or narrow a count, e.g. fin.scallops=0:4",
    ),
    pareto: Optional[str] = typer.Option(
        None, "--pareto", help="secondary objectives of the Pareto front, some of mass,laser,torque"
    ),
    workers: int = typer.Option(1, "--workers", help="local worker processes"),
    scheduler: Optional[str] = typer.Option(None, "--scheduler", help="Dask scheduler address (tcp://host:port)"),
    resume: Optional[str] = typer.Option(None, "--resume", help="continue an interrupted study"),
    storage: Optional[str] = typer.Option(
        None,
        "--storage",
        help="Optuna storage URL the study is mirrored in, for optuna.load_study and optuna-dashboard "
        "(default sqlite:///HOME/studies/optuna.sqlite)",
    ),
    json_out: bool = JSON,
) -> None:
    """Co-design fin and gait: propose fins of the smooth family, learn each one's gait, keep the best.

    Each candidate is a fin of the family with its claws and scallops (and any --vary field).

    The winner is then learned again on fresh seeds (the score to quote) beside fins A-D.

    The study's page is written into HOME/reports/STUDY."""
    from chelonia.cli.output import interactive
    from chelonia.cli.progress import run_progress
    from chelonia.jobs import codesign
    from chelonia.jobs.cluster import connect as connect_cluster
    from chelonia.jobs.loop import check_count
    from chelonia.present.study_report import score_text, text, write_report
    from chelonia.store import studies

    check_count("--workers", workers)
    home = home_to_write()
    if resume:
        if tag or env or vary or pareto is not None:
            raise UserError("--resume continues a study with its own settings; drop TAG, --env, --vary and --pareto")
        with Ledger(home) as led:
            study_id = studies.study(led, resume)["id"]
    elif not tag:
        raise UserError("codesign: name the design TAG to start from (see `chelonia design list`) or --resume STUDY")
    codesign.open_storage(storage, home)  # the storage opens before a study is recorded
    if scheduler:  # the cluster answers before a study is recorded; each candidate's runs connect again
        connect_cluster(scheduler).close()
    if not resume:
        study_id = codesign.create_study(
            home, tag, env or ["sim:poppy"], algo, objective, budget, sessions, iterations, rollouts, seed, vary, pareto
        )
    shown = interactive(json_out)
    if shown:
        err_console.print(f"study {study_id}", highlight=False)

    def announce(c) -> None:
        if shown:
            err_console.print(
                f"candidate {c.n}: {c.tag or '-'} {score_text(c.score, c.stderr)}"
                + (f" infeasible: {c.reason}" if c.reason else ""),
                highlight=False,
                soft_wrap=True,
            )

    st = codesign.Study(
        home,
        study_id,
        workers,
        display=lambda ids: run_progress(home, ids, json_out, "codesign"),
        on_candidate=announce,
        scheduler=scheduler,
        storage=storage,
    )
    if shown:
        err_console.print(f"optuna storage {st.storage_url} (study name {study_id})", highlight=False, soft_wrap=True)
    try:
        cands = st.continue_()
    except KeyboardInterrupt as e:
        err_console.print(
            f"{str(e) or 'interrupted'}; resume with: chelonia codesign --resume {study_id}", highlight=False
        )
        raise typer.Exit(getattr(e, "exit_code", 130))
    report = write_report(
        home,
        study_id,
        workers=workers,
        display=lambda ids: run_progress(home, ids, json_out, "codesign: fins A-D and fresh seeds"),
        scheduler=scheduler,
        storage=storage,
    )
    if json_out:
        print_json({**report, "storage": st.storage_url})
    else:
        console.print(
            text(st.row, cands, report["baseline"], report["fresh"]), highlight=False, markup=False, soft_wrap=True
        )
        console.print(f"page: {report['page']}", highlight=False, soft_wrap=True)


def studies_cmd(
    study: Optional[str] = typer.Argument(None, help="a study: its candidates"),
    out: Optional[Path] = typer.Option(
        None,
        "--out",
        help="with STUDY: learn fins A-D and the winner on fresh seeds (once), then write the report into this folder",
    ),
    workers: int = typer.Option(1, "--workers", help="with --out: local worker processes"),
    json_out: bool = JSON,
) -> None:
    """Co-design studies in the ledger, or one study's candidates."""
    from chelonia.cli.progress import run_progress
    from chelonia.jobs.loop import check_count
    from chelonia.present.study_report import score_text, study_json, text, write_report
    from chelonia.store import studies

    check_count("--workers", workers)
    if out is not None:
        if not study:
            raise UserError("--out: name the STUDY to write")
        home = home_to_write()
        with Ledger(home) as led:
            study_id = studies.study(led, study)["id"]
        report = write_report(
            home, study_id, out, workers, display=lambda ids: run_progress(home, ids, json_out, "report")
        )
        if json_out:
            print_json(report)
        else:
            with Ledger(home) as led:
                row, cands = studies.study(led, study_id), studies.candidates(led, study_id)
            console.print(
                text(row, cands, report["baseline"], report["fresh"]), highlight=False, markup=False, soft_wrap=True
            )
            console.print(f"report: {out}", highlight=False)
        return
    with read_ledger() as led:
        rows = [studies.study(led, study)] if study else studies.studies(led)
        cands = {r["id"]: studies.candidates(led, r["id"]) for r in rows}
    shown = [study_json(r, cands[r["id"]]) for r in rows]
    if study:
        if json_out:
            print_json(shown[0])
        else:
            console.print(text(rows[0], cands[rows[0]["id"]]), highlight=False, markup=False, soft_wrap=True)
        return
    if json_out:
        print_json([{k: s[k] for k in ("study", "spec", "done", "status", "best")} for s in shown])
        return
    t = compact_table(
        id_column("study", [s["study"] for s in shown]), "from", "media", "candidates", "status", "best cm"
    )
    for s in shown:
        b = s["best"]
        t.add_row(
            s["study"],
            s["spec"]["tag"],
            " ".join(s["spec"]["envs"]),
            f"{s['done']}/{s['spec']['budget']}",
            s["status"],
            score_text(b["score"], b["stderr"]) if b else "-",
        )
    console.print(t)
