"""CI runs hypothesis derandomised (the same examples every run), also for property tests
with their own ``@settings``; a local run draws new examples (tests/conftest.py)."""

from __future__ import annotations

import os
import subprocess
import sys
from pathlib import Path

import pytest

PROBE = (
    "import tests.conftest\n"
    "from hypothesis import settings\n"
    "own = settings(max_examples=5, deadline=None)\n"  # as a test's decorator builds it
    "print(settings.default.derandomize, own.derandomize)\n"
)


@pytest.mark.parametrize(
    ("env", "want"),
    [
        ({"CI": "true"}, "True True"),
        ({"HYPOTHESIS_PROFILE": "ci"}, "True True"),
        ({}, "False False"),
    ],
)
def test_ci_profile_is_derandomised(env, want):
    base = {k: v for k, v in os.environ.items() if k not in ("CI", "HYPOTHESIS_PROFILE")}
    out = subprocess.run(
        [sys.executable, "-c", PROBE],
        env={**base, **env},
        cwd=Path(__file__).resolve().parents[1],
        capture_output=True,
        text=True,
        check=True,
    )
    assert out.stdout.split() == want.split()
