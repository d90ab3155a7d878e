"""Run every benchmark and write benchmarks/results.md and benchmarks/results.json.

    python benchmarks/run.py            # the full set (several minutes)
    python benchmarks/run.py --quick    # fewer seeds and repeats
    python benchmarks/run.py sim loop   # some of them

Numbers are from one run on one machine: compare the ratios within a run, not absolute times."""
from __future__ import annotations

import json
import platform
import sys
import time
from pathlib import Path

HERE = Path(__file__).resolve().parent
sys.path.insert(0, str(HERE.parent))

from benchmarks import fabrication, learning, loop, sim  # noqa: E402

SUITES = {"fabrication": fabrication, "learning": learning, "sim": sim, "loop": loop}


def main(argv: list[str]) -> None:
    quick = "--quick" in argv
    names = [a for a in argv if not a.startswith("--")] or list(SUITES)
    unknown = set(names) - set(SUITES)
    if unknown:
        raise SystemExit(f"unknown benchmark(s) {', '.join(sorted(unknown))}: choose from {', '.join(SUITES)}")
    results, parts = {}, []
    t0 = time.perf_counter()
    for name in names:
        print(f"running {name} ...", file=sys.stderr, flush=True)
        res = SUITES[name].run(quick=quick)
        parts.append(res.pop("markdown"))
        results[name] = res
    import os

    head = (f"# chelonia benchmarks\n\nMachine: {platform.machine()}, {os.cpu_count()} cores, Python "
            f"{platform.python_version()}; {'quick' if quick else 'full'} run, {time.perf_counter() - t0:.0f} s.\n\n")
    (HERE / "results.md").write_text(head + "\n".join(parts))
    (HERE / "results.json").write_text(json.dumps(results, indent=2, default=float) + "\n")
    print(head + "\n".join(parts))


if __name__ == "__main__":
    main(sys.argv[1:])
