"""Run every benchmark and write benchmarks/results.md and benchmarks/results.json.

    python benchmarks/run.py            # the full set (several minutes)
    python benchmarks/run.py --quick    # fewer seeds and repeats
    python benchmarks/run.py sim loop   # some of them
    python benchmarks/run.py body       # the planar body beside the six-degree-of-freedom one
    python benchmarks/run.py dem        # the DEM reference (LIGGGHTS; hours, so only when named)
    python benchmarks/run.py dem-crawler [--quick]   # the whole robot free in the DEM (quick < 15 min; full: hours)
    python benchmarks/run.py codesign   # a 40-candidate co-design study (minutes; only when named)
    python benchmarks/run.py codesign-samplers [--quick]   # TPE against random search, 5 study seeds

Numbers are from one run on one machine: compare the ratios within a run, not absolute times."""
from __future__ import annotations

import json
import os
import platform
import sys
import time
from pathlib import Path

HERE = Path(__file__).resolve().parent
sys.path.insert(0, str(HERE.parent))

from benchmarks import (  # noqa: E402
    body, codesign, codesign_samplers, common, dem, dem_crawler, fabrication, learning, loop, sim)

SUITES = {"fabrication": fabrication, "learning": learning, "sim": sim, "body": body, "loop": loop, "dem": dem,
          "codesign": codesign, "dem-crawler": dem_crawler, "codesign-samplers": codesign_samplers}
DEFAULT = ["fabrication", "learning", "sim", "body", "loop"]
HEAD = (f"# chelonia benchmarks\n\nMachine: {platform.machine()}, {os.cpu_count()} cores, Python "
        f"{platform.python_version()}. Each section is one suite's latest run (`python benchmarks/run.py NAME`); "
        "compare ratios within a section, not absolute times across sections.\n\n")


def main(argv: list[str]) -> None:
    quick = "--quick" in argv
    names = [a for a in argv if not a.startswith("--")] or DEFAULT
    unknown = set(names) - set(SUITES)
    if unknown:
        raise SystemExit(f"unknown benchmark(s) {', '.join(sorted(unknown))}: choose from {', '.join(SUITES)}")
    if "dem-crawler" in names:
        dem_crawler.check_options(argv)
    md_path, json_path = HERE / "results.md", HERE / "results.json"
    t0 = time.perf_counter()
    for name in names:
        print(f"running {name} ...", file=sys.stderr, flush=True)
        started = time.perf_counter()
        res = SUITES[name].run(quick=quick)
        if name == "dem-crawler":  # the whole robot in the DEM: its own sections, images and keys
            print(dem_crawler.publish(res))
            continue
        if name == "dem":  # it writes its section, images and key itself
            section = res.pop("markdown")
            dem.publish(section, res.pop("images"), res, md_path, json_path)
            print(section)
            continue
        # each suite has its own section of results.md and key of results.json: a suite run alone
        # replaces only its own
        section = res.pop("markdown").rstrip() + (
            f"\n\n_{'quick' if quick else 'full'} run, {time.perf_counter() - started:.0f} s, "
            f"{time.strftime('%Y-%m-%d')}_\n")
        md = md_path.read_text() if md_path.exists() else ""
        if not md.startswith("# chelonia benchmarks"):
            md = HEAD + md
        common.write_atomic(md_path, common.with_section(md, section, name))
        data = json.loads(json_path.read_text()) if json_path.exists() else {}
        data[name] = res
        common.write_atomic(json_path, json.dumps(data, indent=2, default=float) + "\n")
        print(section)
    print(f"{time.perf_counter() - t0:.0f} s", file=sys.stderr)


if __name__ == "__main__":
    main(sys.argv[1:])
