"""A co-design study as people read it: each candidate's score (with its standard error from three
sessions) and secondary objectives, its tag and parent, or why it is infeasible; the winner, its Pareto
front when asked; and, in the written report, the winner learned again on fresh seeds (the score to
quote: the search score of the best of many noisy candidates is biased upward) against fins A-D, one
sentence saying whether it beats them, an HTML page (templates/study.html) and the winner's cut files
and BUILD.md. Three forms: study.md (markdown), the terminal's 80-column text, and index.html."""

from __future__ import annotations

import hashlib
import json
import math
import os
import textwrap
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
from chelonia.present.comparison import budget_text
from chelonia.present.page import Image, compact_png, render, table

WINNER_FOLDER = "winner"
WIDTH = 80  # columns of the terminal summary


def score_text(score: float | None, err: float | None) -> str:
    """A score in cm, with ± its standard error where there is one (three sessions or more)."""
    if score is None:
        return "-"
    return f"{score:.2f}" + ("" if err is None else f" ± {err:.2f}")


def _seeds_text(seeds: list[int]) -> str:
    return f"{seeds[0]}-{seeds[-1]}" if len(seeds) > 1 else str(seeds[0])


def verdict(cands: list[Candidate], baseline: list[dict[str, Any]] | None, fresh: dict[str, Any] | None) -> str | None:
    """One sentence: whether the winner, scored on fresh seeds, beats the best of the hand-made fins, and
    whether the difference is larger than the noise (two standard errors) or untested (no standard errors
    below three sessions). None before fins A-D and the fresh seeds are learned."""
    won = best(cands)
    if won is None:
        return "No candidate was feasible: there is no winner to set against the hand-made fins."
    if fresh is None or baseline is None:
        return None
    if fresh["fresh"] is None:
        return (
            f"The winner, candidate #{won.n} ({won.tag}), made no valid trial on fresh seeds: it has no "
            "selection-corrected score to set against the hand-made fins."
        )
    scored = [b for b in baseline if b["score"] is not None]
    if not scored:
        return f"The winner scored {fresh['fresh']:.2f} cm on fresh seeds; no hand-made fin made a valid trial."
    top = max(scored, key=lambda b: b["score"])
    diff = fresh["fresh"] - top["score"]
    beats = "beats" if diff > 0 else "does not beat"
    if fresh["fresh_stderr"] is not None and top["stderr"] is not None:
        se = math.hypot(fresh["fresh_stderr"], top["stderr"])
        if abs(diff) > 2 * se:
            how = f"by {abs(diff):.2f} cm, more than two standard errors ({2 * se:.2f} cm)"
        else:
            beats = "is ahead of" if diff > 0 else "is behind"
            how = (
                f"by {abs(diff):.2f} cm, within two standard errors ({2 * se:.2f} cm): these sessions do not "
                "establish whether it beats the hand-made fins"
            )
    else:
        how = f"by {abs(diff):.2f} cm, with too few sessions for a standard error: the difference is untested"
    return (
        f"The winner, candidate #{won.n} ({won.tag}), crawled {score_text(fresh['fresh'], fresh['fresh_stderr'])} "
        f"cm on fresh seeds (search score {score_text(fresh['search'], fresh['search_stderr'])} cm, biased by "
        f"selection) and {beats} the best hand-made fin, {top['fin']} at {score_text(top['score'], top['stderr'])} "
        f"cm, {how}."
    )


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
    said = verdict(cands, baseline, fresh)
    if said is not None and (baseline is not None or fresh is not None):
        out["verdict"] = said
    return out


def _setting_text(sp: dict[str, Any]) -> str:
    sessions = f"{sp['sessions']} session{'s' if sp['sessions'] != 1 else ''}"
    return f"{sessions} × {budget_text(sp['iterations'], sp['rollouts'] + 1)} each, seed {sp['seed']}"


def _params_text(c: Candidate) -> str:
    return ", ".join(
        f"{k.split('.')[-1]}={v:.3f}" if isinstance(v, float) else f"{k.split('.')[-1]}={v}"
        for k, v in c.params.items()
    )


def text(
    study: dict[str, Any],
    cands: list[Candidate],
    baseline: list[dict[str, Any]] | None = None,
    fresh: dict[str, Any] | None = None,
    width: int = WIDTH,
) -> str:
    """The study for a terminal of `width` columns: aligned columns, an infeasible candidate's reason on
    its own indented lines, the fresh-seed score first (the search score beside it), fins A-D, the verdict."""
    sp = study["spec"]

    def wrap(line: str, indent: str = "") -> list[str]:
        return textwrap.wrap(line, width, subsequent_indent=indent, break_on_hyphens=False) or [""]

    out = wrap(
        f"Study {study['id']}: {len(cands)}/{sp['budget']} candidates from {sp['tag']} on {', '.join(sp['envs'])} "
        f"({sp['objective']} over media), {_setting_text(sp)}."
    )
    heads = {x.name: f"{x.name} {x.unit}" if len(f"{x.name} {x.unit}") <= 9 else x.name for x in SECONDARIES.values()}
    cols = [("#", 3, ">"), ("score cm", 12, "<")]
    cols += [(h, max(6, len(h)), ">") for h in heads.values()]
    cols += [("design", 12, "<"), ("parent", 12, "<")]

    def row(cells: list[str]) -> str:
        return "  ".join(f"{c:{a}{w}}" for c, (_, w, a) in zip(cells, cols)).rstrip()

    out += ["", row([c[0] for c in cols])]
    for c in cands:
        values = [_value_text(c.secondary.get(name)) for name in SECONDARIES]
        out.append(row([str(c.n), score_text(c.score, c.stderr), *values, c.tag or "-", c.parent or "-"]))
        if c.reason:
            out += wrap(f"     infeasible: {c.reason}", "     ")
    units = [f"{x.name} in {x.unit} ({x.help})" for x in SECONDARIES.values() if heads[x.name] == x.name]
    if units:
        out += wrap("  " + "; ".join(units), "  ")
    won = best(cands)
    if won is not None:
        out += [""] + wrap(f"Winner: candidate {won.n}, {won.tag} ({_params_text(won)}).", "  ")
        if fresh is not None:
            out.append(
                f"  fresh-seed score {score_text(fresh['fresh'], fresh['fresh_stderr'])} cm "
                f"(seeds {_seeds_text(fresh['seeds'])}): the score to quote"
            )
            out.append(
                f"  search score     {score_text(fresh['search'], fresh['search_stderr'])} cm "
                f"(seeds {_seeds_text(list(range(sp['seed'], sp['seed'] + sp['sessions'])))}): biased by selection"
            )
        else:
            out.append(f"  search score {score_text(won.score, won.stderr)} cm (biased by selection)")
    if baseline:
        out += ["", "Hand-made fins on the start design, the study's seeds and budget:"]
        out += [f"  {b['fin']:<14}{score_text(b['score'], b['stderr']):<16}{b['tag']}" for b in baseline]
    said = verdict(cands, baseline, fresh)
    if said is not None and (baseline is not None or fresh is not None):
        out += [""] + wrap(said)
    front = front_of(study, cands)
    if front is not None:
        out += [""] + wrap(
            f"Pareto front over the score (higher) and {', '.join(sp['pareto'])} (lower): "
            + (", ".join(f"#{c.n}" for c in front) or "no candidate with all of them recorded")
            + "."
        )
    return "\n".join(out) + "\n"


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
        f"{', '.join(sp['envs'])} ({sp['objective']} over media), {_setting_text(sp)}.",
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
        lines += [
            "",
            f"Best: candidate {won.n}, {won.tag}, search score {score_text(won.score, won.stderr)} cm "
            f"({_params_text(won)}).",
        ]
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
        seeds = _seeds_text(fresh["seeds"])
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
    said = verdict(cands, baseline, fresh)
    if said is not None and (baseline is not None or fresh is not None):
        lines += ["", said]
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


def _png(name: str, data: bytes, alt: str) -> tuple[bytes, Image]:
    small, w, h = compact_png(data)
    return small, Image(name, alt, w, h)


def page(
    study: dict[str, Any],
    cands: list[Candidate],
    images: dict[str, Image],
    baseline: list[dict[str, Any]] | None = None,
    fresh: dict[str, Any] | None = None,
) -> str:
    """The study's HTML page: the verdict, the score history with fins A-D and the fresh-seed score as
    reference lines, the best outlines at scale, the reference table and every candidate."""
    sp = study["spec"]
    won = best(cands)
    reference = table("", ("score cm", "num"), "seeds", "design")
    search_seeds = _seeds_text(list(range(sp["seed"], sp["seed"] + sp["sessions"])))
    if won is not None and fresh is not None:
        reference.add(
            f"winner #{won.n} on fresh seeds (the score to quote)",
            score_text(fresh["fresh"], fresh["fresh_stderr"]),
            _seeds_text(fresh["seeds"]),
            won.tag,
        )
    if won is not None:
        reference.add(
            f"winner #{won.n}, search score (biased by selection)",
            score_text(won.score, won.stderr),
            search_seeds,
            won.tag,
        )
    for b in baseline or []:
        reference.add(f"fin {b['fin']}", score_text(b["score"], b["stderr"]), search_seeds, b["tag"])
    candidates = table(
        ("#", "num"),
        ("score cm", "num"),
        *((f"{x.name} ({x.unit})", "num") for x in SECONDARIES.values()),
        "design",
        "parent",
        ("parameters", "wrap"),
        ("infeasible because", "wrap"),
    )
    for c in cands:
        candidates.add(
            c.n,
            score_text(c.score, c.stderr),
            *(_value_text(c.secondary.get(name)) for name in SECONDARIES),
            c.tag or "-",
            c.parent or "-",
            _params_text(c),
            c.reason or "",
        )
    front = front_of(study, cands)
    return render(
        "study.html",
        title=f"chelonia co-design study {study['id']}",
        setting=f"{len(cands)}/{sp['budget']} candidates from {sp['tag']} on {', '.join(sp['envs'])} "
        f"({sp['objective']} over media), {_setting_text(sp)}.",
        verdict=verdict(cands, baseline, fresh),
        images=images,
        reference=reference,
        candidates=candidates,
        pareto=None
        if front is None
        else (
            f"Pareto front over the score (higher) and {', '.join(sp['pareto'])} (lower): "
            + (", ".join(f"#{c.n}" for c in front) or "no candidate with all of them recorded")
            + "."
        ),
    )


def _umask() -> int:
    mask = os.umask(0)
    os.umask(mask)
    return mask


def write_study(
    ledger: Ledger,
    study: dict[str, Any],
    cands: list[Candidate],
    folder: Path,
    baseline: list[dict[str, Any]] | None = None,
    fresh: dict[str, Any] | None = None,
) -> list[Path]:
    """index.html, study.md, study.json, scores.png and best_fins.png (and pareto.png when the study asks
    for a front, and the winner's rendered files, cut files and BUILD.md, in winner/) in `folder`: all
    written into a temporary folder beside it, which then takes the folder's place, with the permissions
    a new folder gets (the umask's, not the temporary folder's 0700)."""
    outlines = {c.tag: load_design(ledger, c.tag).fin_outline() for c in cands if c.feasible}
    images: dict[str, Image] = {}
    files: dict[str, bytes] = {
        "study.md": markdown(study, cands, baseline, fresh).encode(),
        "study.json": (json.dumps(study_json(study, cands, baseline, fresh), indent=2) + "\n").encode(),
    }
    pictures = {
        "scores.png": (plot_scores(cands, baseline, fresh), "score history"),
        "best_fins.png": (plot_best_fins(cands, outlines), "best fins"),
    }
    front = front_of(study, cands)
    if front is not None:
        pictures["pareto.png"] = (plot_pareto(cands, front, study["spec"]["pareto"]), "Pareto front")
    for name, (data, alt) in pictures.items():
        files[name], images[name] = _png(name, data, alt)
    files["index.html"] = page(study, cands, images, baseline, fresh).encode("utf-8")
    won = best(cands)
    if won is not None:
        files.update({f"{WINNER_FOLDER}/{p}": data for p, data in design_files(ledger, won.tag).items()})
    folder = Path(folder)
    check_out(folder)
    replace_folder(folder, files)
    folder.chmod(0o777 & ~_umask())
    return [folder / name for name in files if "/" not in name] + ([folder / WINNER_FOLDER] if won else [])


def check_out(folder: Path) -> None:
    """A report replaces its folder whole: only a new or empty folder, or an earlier report, is taken."""
    if folder.exists() and (not folder.is_dir() or (any(folder.iterdir()) and not (folder / "study.json").is_file())):
        raise UserError(f"--out {folder}: exists and is not a study report; name a new or empty folder")


def study_folder(home: Path, study_id: str) -> Path:
    """Where every study's page is written when it ends, beside compare's pages."""
    return Path(home) / "reports" / study_id


def write_report(
    home: Path,
    study_id: str,
    folder: Path | None = None,
    workers: int = 1,
    display: Callable[[list[str]], Any] | None = None,
    scheduler: str | None = None,
    storage: str | None = None,
) -> dict[str, Any]:
    """The study's written report (into `folder`, by default study_folder): fins A-D and the winner on
    fresh seeds learned first (or found from an earlier report), then the files. The study as study.json
    has it, the paths written and the page. `storage`: the Optuna storage the study is mirrored in."""
    folder = Path(folder) if folder is not None else study_folder(home, study_id)
    check_out(folder)
    st = Study(home, study_id, workers, display=display, scheduler=scheduler, storage=storage)
    base = baseline(st)
    fresh = winner_on_fresh_seeds(st)
    with Ledger(home) as led:
        cands = studies.candidates(led, study_id)
        paths = write_study(led, st.row, cands, folder, base, fresh)
    return {
        **study_json(st.row, cands, base, fresh),
        "files": [str(p) for p in paths],
        "page": str(folder / "index.html"),
    }
