"""Golden files: the default design's cut files are byte-stable (same tag -> same bytes).

Regenerate after a deliberate change with:  python -m tests.regen_golden
"""
import hashlib
import json
from pathlib import Path

from chelonia.design import CrawlerDesign
from chelonia.render import render_files

GOLDEN = Path(__file__).parent / "golden" / "default.json"


def digests(files):
    return {name: hashlib.sha256(data).hexdigest() for name, data in sorted(files.items())
            if name.endswith((".dxf", ".svg"))}


def test_default_design_matches_the_golden_digests(default_files):
    files, _ = default_files
    golden = json.loads(GOLDEN.read_text())
    assert golden["tag"] == CrawlerDesign().tag
    assert digests(files) == golden["files"]


def test_rendering_twice_gives_identical_bytes(default_files):
    files, _ = default_files
    again, _ = render_files(CrawlerDesign())
    assert {k: v for k, v in again.items()} == files


def test_bytes_do_not_depend_on_the_hash_seed():
    import os
    import subprocess
    import sys

    code = ("import hashlib; from chelonia.design import CrawlerDesign; from chelonia.render import render_files; "
            "f, _ = render_files(CrawlerDesign()); "
            "print(hashlib.sha256(b''.join(v for _, v in sorted(f.items()))).hexdigest())")
    outs = {subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True,
                           env={**os.environ, "PYTHONHASHSEED": seed}).stdout for seed in ("0", "4")}
    assert len(outs) == 1
