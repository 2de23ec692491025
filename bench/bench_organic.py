"""Throughput of the pure organic pieces: the bind filter (per bind, neighbours' bounded
re-examination included) and incremental Voronoi updates, vs a full recompute.

    .venv/bin/python bench/bench_organic.py [--binds N] [--fig36-runs 300 --fig36-grid 30]

Also Fig. 3-6 (prompts to 80 % coverage per policy, ``--fig36-runs 0`` to skip).

Uses the UJIIndoorLoc stream when the data is present (else synthetic binds).
"""

from __future__ import annotations

import argparse
import time

import numpy as np

from oil.datasets import uji_training
from oil.organic.bind_filter import BindFilter
from oil.organic.voronoi import VoronoiFloor


def bench_filter(max_binds: int | None) -> None:
    from oil.eval.organic import load_uji_binds, make_stream, run_filter_stream

    if not uji_training().exists():
        print("UJIIndoorLoc absent: filter benchmark skipped")
        return
    data = load_uji_binds(uji_training(), max_binds=max_binds)
    st = make_stream(data, 0.1, "building", np.random.default_rng(0))
    for name, f in (
        ("thesis d*=12", BindFilter(12.0)),
        ("thesis d*=15", BindFilter(15.0)),
        ("contrast m=3", BindFilter(method="contrast")),
    ):
        t = time.perf_counter()
        res = run_filter_stream(data, st, f, n_checkpoints=2)
        dt = time.perf_counter() - t
        print(
            f"filter {name:13s}: {data.n_binds} binds in {dt:.2f} s = "
            f"{data.n_binds / dt:,.0f} binds/s ({res['examined'] / data.n_binds:.1f} "
            f"space examinations per bind)"
        )


def bench_voronoi(size: int = 100, n_sites: int = 3000) -> None:
    xy = np.stack(np.meshgrid(np.arange(size), np.arange(size), indexing="ij"), -1)
    v = VoronoiFloor(xy.reshape(-1, 2).astype(float))
    order = np.random.default_rng(0).permutation(size * size)[:n_sites]
    t = time.perf_counter()
    for i in order:
        v.add_site(int(i))
    dt_add = time.perf_counter() - t
    work_add = v.work / n_sites
    v.work = 0
    rm = order[: n_sites // 3]
    t = time.perf_counter()
    for i in rm:
        v.remove_site(int(i))
    dt_rm = time.perf_counter() - t
    t = time.perf_counter()
    for _ in range(5):
        v.full_recompute()
    dt_full = (time.perf_counter() - t) / 5
    print(
        f"voronoi {size}x{size} grid: add_site {n_sites / dt_add:,.0f}/s "
        f"({1e3 * dt_add / n_sites:.2f} ms, {work_add:.0f} spaces looked at on average), "
        f"remove_site {len(rm) / dt_rm:,.0f}/s ({v.work / len(rm):.0f} spaces), "
        f"full recompute {1e3 * dt_full:.1f} ms with {int(v.bound.sum())} sites"
    )


def bench_prompting(runs: int, size: int) -> None:
    from oil.sim.organic import prompting_curves

    t = time.perf_counter()
    res = prompting_curves(runs, size)
    dt = time.perf_counter() - t
    print(
        f"Fig. 3-6 {size}x{size}, {runs} runs ({dt:.0f} s): prompts to 80 % coverage "
        + ", ".join(
            f"{k} {v:,.0f}" for k, v in res["prompts_to_80pct_coverage"].items() if v is not None
        )
    )


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--binds", type=int, default=None, help="subset of UJI binds")
    ap.add_argument("--fig36-runs", type=int, default=300)
    ap.add_argument("--fig36-grid", type=int, default=30)
    args = ap.parse_args()
    bench_voronoi()
    bench_filter(args.binds)
    if args.fig36_runs > 0:
        bench_prompting(args.fig36_runs, args.fig36_grid)


if __name__ == "__main__":
    main()
