"""The command line, pooling and output shared by the mall benchmarks (``bench_mall_*.py``).

Each of those scripts decodes the test walks of some folds once and reads several variants
off them; folds may run in separate processes and be pooled afterwards (``--pool``).
"""

from __future__ import annotations

import argparse
import json
import os
import time
from collections.abc import Callable, Sequence
from pathlib import Path
from typing import Any

import numpy as np

from oil.eval.mall import summarize


def mall_bench_parser(doc: str) -> argparse.ArgumentParser:
    """The options every mall benchmark takes: floors, folds, cache, JSON out, pooling."""
    ap = argparse.ArgumentParser(description=doc.splitlines()[0])
    ap.add_argument("--pool", nargs="+", default=None, help="pool these --json outputs")
    ap.add_argument("--floors", default="F2")
    ap.add_argument("--folds", default="0,1")
    ap.add_argument("--cache", default=None)
    ap.add_argument("--json", default=None)
    return ap


def timed_run(
    a: argparse.Namespace, run: Callable[[list[str], list[int]], dict[str, Any]]
) -> dict[str, Any]:
    """``run(floors, folds)`` for the parsed options, with its wall time and the load."""
    t0 = time.perf_counter()
    out = run(a.floors.split(","), [int(k) for k in a.folds.split(",")])
    out["wall_s"] = round(time.perf_counter() - t0, 1)
    out["load"] = os.getloadavg()
    return out


def write_json(out: dict[str, Any], path: str | None, indent: int | None = None) -> None:
    """Keep a run's output (``--json``), if asked."""
    if path:
        Path(path).parent.mkdir(parents=True, exist_ok=True)
        Path(path).write_text(json.dumps(out, indent=indent))


def load_runs(paths: Sequence[str]) -> list[dict[str, Any]]:
    """The ``--json`` outputs to pool."""
    return [json.loads(Path(p).read_text()) for p in paths]


def pooled_errors(runs: Sequence[dict[str, Any]], name: str) -> tuple[np.ndarray, np.ndarray]:
    """A variant's smoothed and online errors over the waypoints of several runs."""
    e = np.concatenate([r[name]["errors"] for r in runs])
    on = np.concatenate([r[name]["online_errors"] for r in runs])
    return e, on


def pooled_summary(runs: Sequence[dict[str, Any]], name: str) -> dict[str, Any]:
    """A variant's figures over several runs: overall, online mean and per floor."""
    e, on = pooled_errors(runs, name)
    fl = np.concatenate([r["floor_of"] for r in runs])
    r = {**summarize(e), "online_mean_error_m": summarize(on)["mean_error_m"]}
    r["per_floor"] = {f: summarize(e[fl == f]) for f in sorted(set(fl.tolist()))}
    r["online_per_floor"] = {
        f: summarize(on[fl == f])["mean_error_m"] for f in sorted(set(fl.tolist()))
    }
    return r


def variant_line(name: str, r: dict[str, Any], width: int = 16) -> str:
    """One printed line: mean / median / p90, online mean, then each floor's three."""
    return (
        f"  {name:{width}s} {r['mean_error_m']:.2f} / {r['median_error_m']:.2f} / "
        f"{r['p90_error_m']:.2f}  online {r['online_mean_error_m']:.2f}  "
        + " ".join(
            f"{f} {v['mean_error_m']:.2f}/{v['median_error_m']:.2f}/{v['p90_error_m']:.2f}"
            for f, v in r["per_floor"].items()
        )
    )
