"""Mutation score per module from mutmut's results in ``mutants/`` (``make mutation``).

score = (killed + timeout) / (mutants checked - skipped); a mutant no test executes
("no tests") counts as a survivor. Prints one line per module and per file, then the
surviving mutants (``mutmut show NAME`` prints the diff of one). With ``--survivor-globs``
prints instead one mutmut name pattern per function that has survivors, for
``make mutation-recheck`` (re-runs those functions' mutants after new tests).
"""

from __future__ import annotations

import json
import sys
from collections import Counter
from pathlib import Path

from mutmut.stats import status_by_exit_code

MODULES = ("oil/organic", "oil/localize", "oil/routes", "oil/motion", "oil/matching")
KILLED = ("killed", "timeout", "caught by type check")


def _results(module: str) -> dict[str, dict[str, str]]:
    """``{file: {mutant: status}}`` for the module's files that have results."""
    out: dict[str, dict[str, str]] = {}
    for meta in sorted(Path("mutants", module).glob("*.py.meta")):
        codes = json.loads(meta.read_text()).get("exit_code_by_key", {})
        if codes:
            out[str(meta.relative_to("mutants"))[: -len(".meta")]] = {
                k: status_by_exit_code[v] for k, v in codes.items()
            }
    return out


def _line(label: str, statuses: list[str]) -> str:
    c = Counter(statuses)
    tested = len(statuses) - c["skipped"] - c["not checked"]
    killed = sum(c[k] for k in KILLED)
    score = 100.0 * killed / tested if tested else float("nan")
    return (
        f"{label:<34} {score:6.1f} %  killed {killed:5d} / {tested:5d}"
        f"  survived {c['survived']:4d}  no tests {c['no tests']:4d}"
        f"  not checked {c['not checked']:4d}"
    )


def _survivor_globs(modules: list[str]) -> list[str]:
    names = {
        k.rsplit("__mutmut_", 1)[0] + "__mutmut_*"
        for m in modules
        for res in _results(m).values()
        for k, s in res.items()
        if s in ("survived", "no tests")
    }
    return sorted(names)


def main(argv: list[str]) -> int:
    globs = "--survivor-globs" in argv
    modules = [a.rstrip("/") for a in argv if a != "--survivor-globs"] or list(MODULES)
    if globs:
        print(" ".join(_survivor_globs(modules)))
        return 0
    survivors: list[str] = []
    for module in modules:
        files = _results(module)
        if not files:
            print(f"{module:<34} no results (run `make mutation MODULE={module}`)")
            continue
        every = [s for f in files.values() for s in f.values()]
        print(_line(module, every))
        for path, res in files.items():
            print(_line("  " + Path(path).name, list(res.values())))
            survivors += [f"{k}: {s}" for k, s in res.items() if s in ("survived", "no tests")]
    if survivors:
        print(f"\nsurvivors ({len(survivors)}; `mutmut show NAME` prints one):")
        print("\n".join("  " + s for s in survivors))
    return 0


if __name__ == "__main__":
    sys.exit(main(sys.argv[1:]))
