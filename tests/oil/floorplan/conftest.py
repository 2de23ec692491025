"""Make ``floorplan_strategies`` (hypothesis strategies next to this file) importable by the
tests here whatever pytest's import mode (prepend, append, importlib, packages)."""

from __future__ import annotations

import sys
from pathlib import Path

_HERE = str(Path(__file__).resolve().parent)
if _HERE not in sys.path:
    sys.path.insert(0, _HERE)
