"""The loop: the demo's wall time and peak memory; the ledger's write rate with one commit per
rollout, beside one transaction for a whole batch."""
from __future__ import annotations

import json
import os
import tempfile
import time
from pathlib import Path

import numpy as np

from benchmarks.common import child_peak_mb, save, table


def ledger_rates(n: int = 2000) -> list[dict]:
    from chelonia.store.ledger import Ledger

    theta = np.zeros((4, 10)).tolist()
    out = []
    with tempfile.TemporaryDirectory() as tmp:
        with Ledger(Path(tmp)) as led:
            led.add_run("r", "t", "sim:poppy", "groups", {}, 0, 1, 20)
            t0 = time.perf_counter()
            for i in range(n):
                led.add_rollout("r", 0, i, 0, "sample", theta, "d", 1.0, True, None, {"distance_cm": 1.0})
            per = time.perf_counter() - t0
            t0 = time.perf_counter()
            with led.transaction() as db:
                for i in range(n):
                    db.execute("INSERT OR REPLACE INTO rollouts VALUES (?,?,?,?,?,?,?,?,?,?,?,?)",
                               ("r", 1, i, 0, "sample", json.dumps(theta), "d", 1.0, 1, None, "{}", 0.0))
            batch = time.perf_counter() - t0
    out.append({"commit": "one per rollout (what chelonia does)", "rollouts_per_s": n / per})
    out.append({"commit": "one per batch (for comparison)", "rollouts_per_s": n / batch})
    return out


def demo(workers: int = 2) -> dict:
    code = ("import sys\nfrom chelonia.cli import main\n"
            f"sys.argv = ['chelonia', 'demo', '--json', '--workers', '{workers}']\n"
            "try:\n    main()\nexcept SystemExit:\n    pass\n")
    with tempfile.TemporaryDirectory() as home:
        t0 = time.perf_counter()
        peak, stdout = child_peak_mb(code, env={**os.environ, "CHELONIA_HOME": home})
        wall = time.perf_counter() - t0
        res = json.loads(stdout)
    return {"wall_s": wall, "peak_mb_largest_process": peak, "timings": res["timings"], "runs": len(res["runs"])}


def run(quick: bool = False) -> dict:
    rates = ledger_rates(500 if quick else 2000)
    d = demo()
    md = ("### Loop\n\n" + table(rates)
          + f"\nPer-rollout commits cost {rates[1]['rollouts_per_s'] / rates[0]['rollouts_per_s']:.1f}x the time of "
            f"one batch transaction.\n\n"
          + f"`chelonia demo`: {d['runs']} learning sessions, wall time {d['wall_s']:.1f} s (goal < 120 s), peak "
            f"memory {d['peak_mb_largest_process']:.0f} MB (largest process); phases: {d['timings']}\n")
    data = {"ledger": rates, "demo": d}
    save("loop", data)
    return {"markdown": md, **data}


if __name__ == "__main__":
    print(run()["markdown"])
