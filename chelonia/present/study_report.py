"""A co-design study as a table: each candidate's score with its standard error and secondary objectives,
its tag and parent, or why it is infeasible; the winner, its Pareto front when asked, and, in the
written report, the winner against fins A-D and on fresh seeds, with its cut files and BUILD.md."""

from __future__ import annotations

import hashlib
import json
from pathlib import Path
from typing import Any, Callable

from chelonia.store import studies
from chelonia.jobs.designs import load_design, new_design
from chelonia.errors import UserError
from chelonia.jobs.codesign import Study, best
from chelonia.store.folders import replace_folder
from chelonia.store.ledger import Ledger
from chelonia.jobs.secondaries import SECONDARIES, pareto_front
from chelonia.jobs.study_baselines import baseline, winner_on_fresh_seeds
from chelonia.present.study_plots import plot_best_fins, plot_pareto, plot_scores
from chelonia.store.studies import Candidate

WINNER_FOLDER = "winner"


def score_text(score: float | None, err: float | None) -> str:
    return "-" if score is None else f"{score:.2f} ± {err:.2f}"


def _value_text(v: float | None) -> str:
    return "-" if v is None else f"{v:.3g}"


def front_of(study: dict[str, Any], cands: list[Candidate]) -> list[Candidate] | None:
    names = study["spec"].get("pareto", [])
    return pareto_front(cands, names) if names else None


def study_json(
    study: dict[str, Any],
    cands: list[Candidate],
    baseline: list[dict[str, Any]] | None = None,
    fresh: dict[str, Any] | None = None,
) -> dict[str, Any]:
    won = best(cands)
    out = {
        "study": study["id"],
        "spec": study["spec"],
        "done": len(cands),
        "status": "finished" if len(cands) >= study["spec"]["budget"] else "interrupted",
        "candidates": [c.to_json() for c in cands],
        "best": won.to_json() if won else None,
    }
    front = front_of(study, cands)
    if front is not None:
        out["pareto"] = {"objectives": ["score", *study["spec"]["pareto"]], "front": [c.n for c in front]}
    if baseline is not None:
        out["baseline"] = baseline
    if fresh is not None:
        out["fresh"] = fresh
    return out


def markdown(
    study: dict[str, Any],
    cands: list[Candidate],
    baseline: list[dict[str, Any]] | None = None,
    fresh: dict[str, Any] | None = None,
) -> str:
    """The study's table in markdown (reward in cm: the distance the learned gait crawls)."""
    sp = study["spec"]
    units = " | ".join(f"{s.name} {s.unit}" for s in SECONDARIES.values())
    lines = [
        f"Study {study['id']}: {len(cands)}/{sp['budget']} candidates from {sp['tag']} on "
        f"{', '.join(sp['envs'])} ({sp['objective']} over media), {sp['sessions']} sessions x "
        f"{sp['iterations']} iterations x {sp['rollouts'] + 1} rollouts each, seed {sp['seed']}.",
        "",
        f"| # | score cm | {units} | design | parent | infeasible because |",
        "|---|---|" + "---|" * len(SECONDARIES) + "---|---|---|",
    ]
    for c in cands:
        values = " | ".join(_value_text(c.secondary.get(name)) for name in SECONDARIES)
        lines.append(
            f"| {c.n} | {score_text(c.score, c.stderr)} | {values} | {c.tag or '-'} | {c.parent or '-'} | "
            f"{(c.reason or '').replace('|', '/')} |"
        )
    won = best(cands)
    if won is not None:
        params = ", ".join(
            f"{k.split('.')[-1]}={v:.3f}" if isinstance(v, float) else f"{k.split('.')[-1]}={v}"
            for k, v in won.params.items()
        )
        lines += ["", f"Best: candidate {won.n}, {won.tag}, {score_text(won.score, won.stderr)} cm ({params})."]
    front = front_of(study, cands)
    if front is not None:
        lines += [
            "",
            f"Pareto front over the score (higher) and {', '.join(sp['pareto'])} (lower): "
            + (", ".join(f"#{c.n}" for c in front) or "no candidate with all of them recorded")
            + ".",
        ]
    if baseline:
        lines += ["", "| fin | score cm | design |", "|---|---|---|"]
        if won is not None:
            lines.append(f"| codesign #{won.n} | {score_text(won.score, won.stderr)} | {won.tag} |")
        lines += [f"| {b['fin']} | {score_text(b['score'], b['stderr'])} | {b['tag']} |" for b in baseline]
    if fresh:
        seeds = f"{fresh['seeds'][0]}-{fresh['seeds'][-1]}" if len(fresh["seeds"]) > 1 else str(fresh["seeds"][0])
        lines += [
            "",
            "The winner is the best of many noisy scores (the winner's curse); learned again on seeds the "
            "search never used:",
            "",
            f"| winner | search score cm (seeds {sp['seed']}-{sp['seed'] + sp['sessions'] - 1}) | "
            f"fresh-seed score cm (seeds {seeds}) |",
            "|---|---|---|",
            f"| #{fresh['n']} {fresh['tag']} | {score_text(fresh['search'], fresh['search_stderr'])} | "
            f"{score_text(fresh['fresh'], fresh['fresh_stderr'])} |",
        ]
    return "\n".join(lines) + "\n"


def _recorded_files(ledger: Ledger, tag: str) -> dict[str, bytes] | None:
    """A design's rendered files, None when one is missing or differs from the ledger's digest (design.json,
    which a label change rewrites, as it is)."""
    folder = Path(ledger.design(tag).folder)
    files: dict[str, bytes] = {}
    for path, sha in ledger.artifacts(tag).items():
        if not (folder / path).is_file():
            return None
        files[path] = (folder / path).read_bytes()
        if path != "design.json" and hashlib.sha256(files[path]).hexdigest() != sha:
            return None
    return files


def design_files(ledger: Ledger, tag: str) -> dict[str, bytes]:
    """A design's rendered files as the ledger recorded them, rendered again first when they are not."""
    files = _recorded_files(ledger, tag)
    if files is None:
        new_design(ledger, load_design(ledger, tag))
        files = _recorded_files(ledger, tag)
    if files is None:
        raise AssertionError(f"design {tag}: its files differ from the ledger right after rendering")
    return files


def write_study(
    ledger: Ledger,
    study: dict[str, Any],
    cands: list[Candidate],
    folder: Path,
    baseline: list[dict[str, Any]] | None = None,
    fresh: dict[str, Any] | None = None,
) -> list[Path]:
    """study.md, study.json, scores.png and best_fins.png (and pareto.png when the study asks for a front,
    and the winner's rendered files, cut files and BUILD.md, in winner/) in `folder`: all written into a
    temporary folder beside it, which then takes the folder's place."""
    outlines = {c.tag: load_design(ledger, c.tag).fin_outline() for c in cands if c.feasible}
    files = {
        "study.md": markdown(study, cands, baseline, fresh).encode(),
        "study.json": (json.dumps(study_json(study, cands, baseline, fresh), indent=2) + "\n").encode(),
        "scores.png": plot_scores(cands),
        "best_fins.png": plot_best_fins(cands, outlines),
    }
    front = front_of(study, cands)
    if front is not None:
        files["pareto.png"] = plot_pareto(cands, front, study["spec"]["pareto"])
    won = best(cands)
    if won is not None:
        files.update({f"{WINNER_FOLDER}/{p}": data for p, data in design_files(ledger, won.tag).items()})
    folder = Path(folder)
    check_out(folder)
    replace_folder(folder, files)
    return [folder / name for name in files if "/" not in name] + ([folder / WINNER_FOLDER] if won else [])


def check_out(folder: Path) -> None:
    """A report replaces its folder whole: only a new or empty folder, or an earlier report, is taken."""
    if folder.exists() and (not folder.is_dir() or (any(folder.iterdir()) and not (folder / "study.json").is_file())):
        raise UserError(f"--out {folder}: exists and is not a study report; name a new or empty folder")


def write_report(
    home: Path, study_id: str, folder: Path, workers: int = 1, display: Callable[[list[str]], Any] | None = None
) -> dict[str, Any]:
    """The study's written report: fins A-D and the winner on fresh seeds learned first (or found from
    an earlier report), then the files. The study as study.json has it, and the paths written."""
    check_out(Path(folder))
    st = Study(home, study_id, workers, display=display)
    base = baseline(st)
    fresh = winner_on_fresh_seeds(st)
    with Ledger(home) as led:
        cands = studies.candidates(led, study_id)
        paths = write_study(led, st.row, cands, folder, base, fresh)
    return {**study_json(st.row, cands, base, fresh), "files": [str(p) for p in paths]}
