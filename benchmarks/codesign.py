"""Co-design: a 40-candidate study (3 sessions x 10 iterations x 21 rollouts each, the paper's GrouPS
budget) on sim:poppy from the default design, timed; fins A-D learned with the same budget and seeds in
the same run, and the winner learned again on fresh seeds. Long (minutes), so it runs only when named:
`python benchmarks/run.py codesign`."""
from __future__ import annotations

import tempfile
import time
from pathlib import Path

from benchmarks.common import save

FULL = {"budget": 40, "sessions": 3, "iterations": 10, "rollouts": 20}  # 20 + 1 of the mean policy = 21
QUICK = {"budget": 8, "sessions": 2, "iterations": 4, "rollouts": 8}


def run(quick: bool = False, workers: int | None = None) -> dict:
    from chelonia.jobs import codesign
    from chelonia.store import studies
    from chelonia.design import CrawlerDesign
    from chelonia.jobs.designs import new_design
    from chelonia.store.ledger import Ledger
    from chelonia.jobs.study_baselines import baseline, winner_on_fresh_seeds
    from chelonia.present.study_report import markdown, study_json

    budget = QUICK if quick else FULL
    workers = workers or 1  # one process: a pool per candidate costs more than it gains at this size
    with tempfile.TemporaryDirectory() as tmp:
        home = Path(tmp)
        with Ledger(home) as led:
            tag = new_design(led, CrawlerDesign()).design.tag
        study_id = codesign.create_study(home, tag, ["sim:poppy"], "groups", "mean", budget["budget"],
                                           budget["sessions"], budget["iterations"], budget["rollouts"], 0, [],
                                           "mass,laser,torque")
        t0 = time.perf_counter()
        st = codesign.Study(home, study_id, workers)
        cands = st.continue_()
        study_s = time.perf_counter() - t0
        t0 = time.perf_counter()
        base = baseline(st)
        base_s = time.perf_counter() - t0
        t0 = time.perf_counter()
        fresh = winner_on_fresh_seeds(st)
        fresh_s = time.perf_counter() - t0
        with Ledger(home) as led:
            row = studies.study(led, study_id)
        md = markdown(row, cands, base, fresh)
        data = study_json(row, cands, base, fresh)
    n_rollouts = budget["budget"] * budget["sessions"] * budget["iterations"] * (budget["rollouts"] + 1)
    head = (f"### Co-design\n\n{'Reduced' if quick else 'Full'} study: {budget['budget']} candidates x "
            f"{budget['sessions']} sessions x {budget['iterations']} iterations x {budget['rollouts'] + 1} rollouts "
            f"on sim:poppy with {workers} workers: {study_s:.0f} s for the study (at most {n_rollouts} rollouts; "
            f"goal < 600 s on 2 cores), {base_s:.0f} s for fins A-D with the same budget and seeds, {fresh_s:.0f} s "
            f"for the winner on fresh seeds.\n\n")
    data.update(study_s=study_s, baseline_s=base_s, fresh_s=fresh_s, workers=workers, budget=budget)
    save("codesign", data)
    return {"markdown": head + md, **data}


if __name__ == "__main__":
    print(run()["markdown"])
