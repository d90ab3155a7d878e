"""Co-design's outer optimiser against random search at equal budget: the same study (the default design on
sim:poppy, the same candidates' budget, sessions and seeds) run with Optuna's TPE sampler, as `chelonia
codesign` runs it, and with Optuna's RandomSampler, over several study seeds. Each study's winner is also
learned again on fresh seeds (the search score of a winner is biased by selection; the fresh-seed score
is what the optimiser found). Per sampler: the mean, standard deviation and range over study seeds of
the best search score and of the winner's fresh-seed score; and TPE minus random per study seed.
Minutes (the reduced run) to an hour (the full one), so it runs only when named:
`python benchmarks/run.py codesign-samplers [--quick]`."""

from __future__ import annotations

import tempfile
import time
from pathlib import Path

import numpy as np

from benchmarks.common import save

FULL = {"budget": 20, "sessions": 2, "iterations": 5, "rollouts": 10, "seeds": 5}
QUICK = {"budget": 8, "sessions": 2, "iterations": 3, "rollouts": 6, "seeds": 5}
SAMPLERS = ("tpe", "random")


def _study(home: Path, tag: str, b: dict, seed: int, sampler: str) -> dict:
    """One study in `home` with `sampler`; its best search score and its winner's fresh-seed score."""
    import optuna

    from chelonia.jobs import codesign
    from chelonia.jobs.study_baselines import winner_on_fresh_seeds

    study_id = codesign.create_study(
        home, tag, ["sim:poppy"], "groups", "mean", b["budget"], b["sessions"], b["iterations"], b["rollouts"], seed, []
    )
    st = codesign.Study(home, study_id)
    if sampler == "random":  # the same study, its proposals drawn uniformly from the same box
        start = st._start_params()
        st.optuna = optuna.create_study(direction="maximize", sampler=optuna.samplers.RandomSampler(seed=seed))
        if start is not None:
            st.optuna.enqueue_trial(start)
    cands = st.continue_()
    won = codesign.best(cands)
    fresh = winner_on_fresh_seeds(st)
    return {
        "seed": seed,
        "sampler": sampler,
        "search": None if won is None else won.score,
        "fresh": None if fresh is None else fresh["fresh"],
        "feasible": sum(c.feasible for c in cands),
    }


def _spread(values: list[float]) -> str:
    v = np.array([x for x in values if x is not None], dtype=float)
    if not len(v):
        return "-"
    return f"{v.mean():.2f} ± {v.std(ddof=1) if len(v) > 1 else 0.0:.2f} [{v.min():.2f}, {v.max():.2f}]"


def run(quick: bool = False) -> dict:
    from chelonia.design import CrawlerDesign
    from chelonia.jobs.designs import new_design
    from chelonia.store.ledger import Ledger

    b = QUICK if quick else FULL
    rows, started = [], time.perf_counter()
    for seed in range(b["seeds"]):
        for sampler in SAMPLERS:
            with tempfile.TemporaryDirectory() as tmp:
                home = Path(tmp)
                with Ledger(home) as led:
                    tag = new_design(led, CrawlerDesign()).design.tag
                rows.append(_study(home, tag, b, seed, sampler))
    seconds = time.perf_counter() - started
    by = {s: [r for r in rows if r["sampler"] == s] for s in SAMPLERS}
    diffs = {
        k: [t[k] - r[k] for t, r in zip(by["tpe"], by["random"]) if t[k] is not None and r[k] is not None]
        for k in ("search", "fresh")
    }
    per_candidate = b["sessions"] * b["iterations"] * (b["rollouts"] + 1)
    lines = [
        "### Co-design: TPE against random search",
        "",
        f"{'Reduced' if quick else 'Full'} run: {b['seeds']} study seeds (0-{b['seeds'] - 1}), each study "
        f"{b['budget']} candidates × {b['sessions']} sessions × {b['iterations']} iterations × {b['rollouts'] + 1} "
        f"rollouts ({per_candidate} rollouts a candidate) on sim:poppy from the default design, once with "
        "Optuna's TPE sampler (as `chelonia codesign`) and once with its RandomSampler; the first candidate is "
        f"the start design's fin in both. {seconds:.0f} s in all. Scores in cm: mean ± standard deviation over "
        "study seeds [min, max]; fresh: the winner learned again on seeds the search never used.",
        "",
        "| sampler | best search score | winner's fresh-seed score | feasible candidates |",
        "|---|---:|---:|---:|",
    ]
    for s in SAMPLERS:
        feasible = f"{np.mean([r['feasible'] for r in by[s]]):.1f} of {b['budget']}"
        lines.append(
            f"| {s} | {_spread([r['search'] for r in by[s]])} | {_spread([r['fresh'] for r in by[s]])} | {feasible} |"
        )
    lines.append(
        f"| TPE − random, per seed | {_spread(diffs['search'])} | {_spread(diffs['fresh'])} | "
        f"TPE ahead on fresh seeds in {sum(d > 0 for d in diffs['fresh'])} of {len(diffs['fresh'])} |"
    )
    d = np.array(diffs["fresh"], dtype=float)
    if len(d) > 1:
        se = d.std(ddof=1) / np.sqrt(len(d))
        lines += [
            "",
            f"On fresh seeds TPE − random is {d.mean():+.2f} cm with a standard error of {se:.2f} over the "
            f"{len(d)} study seeds: "
            + (
                "more than two standard errors, so at this budget TPE finds better fins than random search."
                if d.mean() > 2 * se
                else "within two standard errors, so at this budget these seeds do not establish that TPE finds "
                "better fins than random search."
            ),
        ]
    lines += [
        "",
        "| seed | TPE search | TPE fresh | random search | random fresh |",
        "|---:|---:|---:|---:|---:|",
    ]

    def num(v: float | None) -> str:
        return "-" if v is None else f"{v:.2f}"

    for t, r in zip(by["tpe"], by["random"]):
        lines.append(f"| {t['seed']} | {num(t['search'])} | {num(t['fresh'])} | {num(r['search'])} | {num(r['fresh'])} |")
    data = {"budget": b, "seconds": seconds, "studies": rows}
    save("codesign_samplers", data)
    return {"markdown": "\n".join(lines) + "\n", **data}


if __name__ == "__main__":
    print(run(quick=True)["markdown"])
