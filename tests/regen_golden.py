"""Rewrite tests/golden/default.json from the current default design."""
import json

from chelonia.design import CrawlerDesign
from chelonia.render import render_files
from tests.test_golden import GOLDEN, digests

if __name__ == "__main__":
    d = CrawlerDesign()
    files, _ = render_files(d)
    GOLDEN.write_text(json.dumps({"tag": d.tag, "files": digests(files)}, indent=2, sort_keys=True) + "\n")
    print(f"wrote {GOLDEN} for {d.tag}")
