"""`chelonia demo`: the whole study in the simulator, end to end (after Luck et al., RSS 2017).

Four fins A-D on one body; five GrouPS sessions of each on poppy seeds (10 iterations x 21
rollouts); two desert learning sessions each for fins A and C; every lab session's mean policies
executed in the desert and every desert session's on the lab bed (the transfer matrix); the comparison
report with the outcome tables: the fins ranked on each medium and the transfer matrix.
"""

from __future__ import annotations

import time
from contextlib import nullcontext
from pathlib import Path
from typing import Callable

from chelonia.cli.progress import RunProgress
from chelonia.jobs.designs import new_design
from chelonia.jobs.evaluations import evaluate
from chelonia.jobs.loop import create_runs, learn
from chelonia.store.owner import new_owner
from chelonia.model.spec import CrawlerDesign
from chelonia.present import outcomes
from chelonia.present.comparison import resolve
from chelonia.present.report import markdown, write_report
from chelonia.store.ledger import Ledger
from fins.library import LETTERS, LIBRARY

SESSIONS = 5
DESERT_SESSIONS = 2
DESERT_FINS = ("caretta", "natator")  # A and C


def run_demo(
    home: Path,
    workers: int = 2,
    sessions: int = SESSIONS,
    iterations: int = 10,
    rollouts: int = 20,
    desert_sessions: int = DESERT_SESSIONS,
    say: Callable[[str], None] = print,
    watch: Callable[[list[str]], RunProgress | None] | None = None,
) -> dict:
    """The study; `watch(run_ids)` may return a progress display to follow the learning and transfer."""
    t0 = time.perf_counter()
    timings = {}
    tags: dict[str, str] = {}
    owner = new_owner()  # holds every session from its creation until it is learned
    with Ledger(home) as ledger:
        parent = None
        for fin in LIBRARY:
            d = CrawlerDesign().with_fin(fin).with_label(f"fin {LETTERS[fin]} {fin}", parent)
            made = new_design(ledger, d)
            tags[fin] = made.rendered.tag
            parent = parent or made.rendered.tag
            say(
                f"design {made.rendered.tag}: fin {LETTERS[fin]} ({fin})"
                + (" — only the fin sheet differs" if made.body_unchanged_from else "")
            )
        timings["designs_s"] = time.perf_counter() - t0
        poppy = {
            fin: create_runs(ledger, tag, "sim:poppy", "groups", 0, sessions, iterations, rollouts, owner=owner)
            for fin, tag in tags.items()
        }
        desert = {
            fin: create_runs(
                ledger, tags[fin], "sim:desert", "groups", 100, desert_sessions, iterations, rollouts, owner=owner
            )
            for fin in DESERT_FINS
        }
    t1 = time.perf_counter()
    all_runs = [r for ids in poppy.values() for r in ids] + [r for ids in desert.values() for r in ids]
    say(f"learning: {len(all_runs)} sessions x {iterations} iterations x {rollouts + 1} rollouts, {workers} worker(s)")
    display = watch(all_runs) if watch else None
    with display if display is not None else nullcontext():
        learn(home, all_runs, workers=workers, tick=display.tick if display is not None else None, owner=owner)
        timings["learning_s"] = time.perf_counter() - t1
        t2 = time.perf_counter()
        # every lab session executed in the desert, every desert session on the lab bed: the transfer matrix
        transfers = [(rid, "sim:desert") for ids in poppy.values() for rid in ids]
        transfers += [(rid, "sim:poppy") for ids in desert.values() for rid in ids]
        if display is not None:
            display.phase("demo: transfer", len(transfers))
        with Ledger(home) as ledger:
            for rid, env in transfers:
                evaluate(ledger, rid, env)
                if display is not None:
                    display.advance()
    timings["transfer_s"] = time.perf_counter() - t2
    with Ledger(home) as ledger:
        t3 = time.perf_counter()
        comparison = resolve(ledger, list(tags.values()))
    out = home / "reports" / "demo" / "index.html"
    paths = write_report(comparison, out, title="chelonia demo — four fins, lab and desert")
    timings["report_s"] = time.perf_counter() - t3
    timings["total_s"] = time.perf_counter() - t0
    summary = markdown(comparison)
    return {
        "report": str(paths["index.html"]),
        "tags": tags,
        "runs": all_runs,
        "summary": summary,
        "outcomes": outcomes.as_dict(comparison),
        "timings": {k: round(v, 2) for k, v in timings.items()},
    }
