"""User text (a design's label, a note naming it) inside generated Markdown, shown as written.

A label such as `fin *A* | $x$ <b>` must not turn into emphasis, a new table column, math or HTML
in BUILD.md or in the comparison summary: every character Markdown (CommonMark, GitHub's tables and
math) gives a meaning inline is escaped with a backslash, and line breaks become spaces.
"""

from __future__ import annotations

import re

INLINE_SPECIAL = re.compile(r"([\\`*_\[\]<>|~$&])")


def escape(text: object) -> str:
    """`text` on one line, every inline Markdown metacharacter backslash-escaped."""
    return INLINE_SPECIAL.sub(r"\\\1", " ".join(str(text).split()))
