"""Tests that the documents (README.md, CONTRIBUTING.md, docs/*.md) say what the code does."""

from __future__ import annotations

import re
from pathlib import Path

#: ``~~struck out~~`` text, within a line: what a document said before it was corrected
#: (the audit tables quote it), which names nothing that has to exist
STRUCK = re.compile(r"~~[^\n]*?~~")


def doc_text(path: Path) -> str:
    """A document's text without its struck-out passages."""
    return STRUCK.sub("", path.read_text(encoding="utf-8"))
