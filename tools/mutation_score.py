"""Mutation score per module from mutmut's results in ``mutants/`` (``make mutation``).

score = (killed + timeout) / (mutants checked - skipped); a mutant no test executes
("no tests") counts as a survivor. Prints one line per module and per file, then the
surviving mutants (``mutmut show NAME`` prints the diff of one). With ``--survivor-globs``
prints instead one mutmut name pattern per function that has survivors, for
``make mutation-recheck`` (re-runs those functions' mutants after new tests). With
``--sample N [--seed S]`` prints N mutant names drawn uniformly at random (seeded) from
the modules' not yet checked mutants, for ``make mutation-sample`` when a whole module
does not fit the time; a module checked only in part gets its score with a 95 % Wilson
interval, which holds for a uniform sample.
"""

from __future__ import annotations

import json
import math
import random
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
    line = (
        f"{label:<34} {score:6.1f} %  killed {killed:5d} / {tested:5d}"
        f"  survived {c['survived']:4d}  no tests {c['no tests']:4d}"
        f"  not checked {c['not checked']:4d}"
    )
    if c["not checked"] and tested:
        lo, hi = _wilson(killed, tested)
        line += f"  (95 % {100 * lo:.1f}-{100 * hi:.1f} %)"
    return line


def _wilson(k: int, n: int, z: float = 1.96) -> tuple[float, float]:
    """95 % Wilson score interval of a proportion k / n."""
    p = k / n
    mid = (p + z * z / (2 * n)) / (1 + z * z / n)
    half = z * math.sqrt(p * (1 - p) / n + z * z / (4 * n * n)) / (1 + z * z / n)
    return max(0.0, mid - half), min(1.0, mid + half)


def _sample(modules: list[str], n: int, seed: int) -> list[str]:
    """n not-yet-checked mutant names drawn uniformly (seeded) from the modules."""
    todo = sorted(
        k
        for m in modules
        for res in _results(m).values()
        for k, s in res.items()
        if s == "not checked"
    )
    return sorted(random.Random(seed).sample(todo, min(n, len(todo))))


def _survivor_globs(modules: list[str]) -> list[str]:
    names = {
        k.rsplit("__mutmut_", 1)[0] + "__mutmut_*"
        for m in modules
        for res in _results(m).values()
        for k, s in res.items()
        if s in ("survived", "no tests")
    }
    return sorted(names)


def _option(argv: list[str], name: str, default: int) -> int:
    if name not in argv:
        return default
    i = argv.index(name)
    value = int(argv[i + 1])
    del argv[i : i + 2]
    return value


def main(argv: list[str]) -> int:
    argv = list(argv)
    n_sample = _option(argv, "--sample", 0)
    seed = _option(argv, "--seed", 17)
    globs = "--survivor-globs" in argv
    modules = [a.rstrip("/") for a in argv if a != "--survivor-globs"] or list(MODULES)
    if globs:
        print(" ".join(_survivor_globs(modules)))
        return 0
    if n_sample:
        print(" ".join(_sample(modules, n_sample, seed)))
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
