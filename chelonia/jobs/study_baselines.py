"""What a study's winner is measured against: fins A-D on the start design, learned with the study's
simulator, budget, seeds and objective; and the winner itself learned again on fresh seeds.

The winner is the best of many noisy scores, so its search score is biased upward (the winner's
curse); the same design learned on sessions the search never used gives an unbiased score. Both are
ordinary runs in the ledger, made the first time they are asked for and found again (by design,
medium, seed and budget) the next.
"""

from __future__ import annotations

from typing import Any

from chelonia.store import studies
from chelonia.jobs.designs import load_design, new_design
from chelonia.jobs.codesign import Study, best, score_of
from chelonia.store.ledger import Ledger
from chelonia.jobs.loop import check_count
from fins.library import LETTERS, LIBRARY


def _scored(st: Study, tag: str, seeds: range | None = None) -> dict[str, Any]:
    with Ledger(st.home) as led:
        run_ids = st.runs_of(led, tag, studies.candidates(led, st.id), seeds)
    per_env, invalid = st.learn_and_score(run_ids)
    score, err = score_of(per_env, st.spec["objective"]) if not invalid else (None, None)
    return {"tag": tag, "score": score, "stderr": err, "runs": run_ids}


def baseline(st: Study, fins: tuple[str, ...] = LIBRARY) -> list[dict[str, Any]]:
    """The library fins on the start design, learned and scored with the study's budget, seeds and objective."""
    out = []
    for fin in fins:
        with Ledger(st.home) as led:
            start = load_design(led, st.spec["tag"])
            d = start.with_fin(fin).with_label(f"fin {fin}", start.tag)
            tag = led.find_design(d.tag).tag if led.find_design(d.tag) else new_design(led, d).design.tag
        out.append({"fin": f"{LETTERS[fin]} {fin}", **_scored(st, tag)})
    return out


def fresh_seeds(spec: dict[str, Any]) -> range:
    """As many sessions as the search used, on the seeds right after the search's."""
    first = spec["seed"] + spec["sessions"]
    check_count("--seed", first + spec["sessions"] - 1)
    return range(first, first + spec["sessions"])


def winner_on_fresh_seeds(st: Study) -> dict[str, Any] | None:
    """The winner's search score beside its score learned again on fresh seeds (None without a winner)."""
    with Ledger(st.home) as led:
        won = best(studies.candidates(led, st.id))
    if won is None:
        return None
    seeds = fresh_seeds(st.spec)
    again = _scored(st, won.tag, seeds)
    return {
        "n": won.n,
        "tag": won.tag,
        "search": won.score,
        "search_stderr": won.stderr,
        "fresh": again["score"],
        "fresh_stderr": again["stderr"],
        "seeds": list(seeds),
        "runs": again["runs"],
    }
