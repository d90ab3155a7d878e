"""Citations a reader can follow: the code names no document outside the repository, every `docs/...` file it
names exists, and every `docs/references.md#section` it points at is a heading of docs/references.md."""

from __future__ import annotations

import re
import subprocess
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent
# the stems of notes that were never part of the repository (Markdown files): a comment citing one sends
# the reader nowhere
OUTSIDE = tuple(
    f"{stem}.md" for stem in ("granular-rft", "groups", "laminate", "hardware", "mechanics", "DESIGN", "STYLE")
)


def tracked() -> list[Path]:
    """The repository's code and build files, and its docs."""
    names = subprocess.run(
        ["git", "ls-files", "*.py", "Makefile", "docs", ".ci"], cwd=ROOT, capture_output=True, text=True, check=True
    ).stdout.split()
    return [ROOT / n for n in names if (ROOT / n).is_file() and not n.endswith(".png")]


def slug(heading: str) -> str:
    """GitHub's anchor of a Markdown heading."""
    return re.sub(r"\s+", "-", re.sub(r"[^\w\s-]", "", heading.strip().lower()))


def test_no_file_cites_a_document_outside_the_repository():
    pattern = re.compile(r"(?<![\w-])(" + "|".join(re.escape(n) for n in OUTSIDE) + r")\b|\.\./shared/")
    me = Path(__file__).resolve()
    hits = [
        f"{p.relative_to(ROOT)}:{i}: {line.strip()}"
        for p in tracked()
        if p.resolve() != me
        for i, line in enumerate(p.read_text(errors="replace").splitlines(), 1)
        if pattern.search(line)
    ]
    assert hits == []


def test_every_docs_file_and_references_section_named_exists():
    anchors = {
        slug(line.lstrip("#"))
        for line in (ROOT / "docs" / "references.md").read_text().splitlines()
        if line.startswith("#")
    }
    missing = []
    me = Path(__file__).resolve()
    for p in (p for p in tracked() if p.resolve() != me):
        text = p.read_text(errors="replace")
        for name in re.findall(r"\bdocs/[\w./-]*\w", text):
            if not (ROOT / name).exists():
                missing.append(f"{p.relative_to(ROOT)}: {name}")
        for anchor in re.findall(r"references\.md#([\w-]+)", text):
            if anchor not in anchors:
                missing.append(f"{p.relative_to(ROOT)}: references.md#{anchor}")
    assert missing == []
