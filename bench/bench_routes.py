"""Benchmark: route networks of the ILC mall (5 floors, ~1,300 units) and the generated
office building, default pipeline vs the thesis-only variant. Prints figures; no asserts.

    .venv/bin/python bench/bench_routes.py [--repeat 3] [--site PATH]

Single core: set OMP/MKL threads to 1 before numpy loads (GEOS is single-threaded).
"""

from __future__ import annotations

import os

os.environ.setdefault("OMP_NUM_THREADS", "1")
os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")
os.environ.setdefault("MKL_NUM_THREADS", "1")

import argparse
import sys
import time
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from oil.datasets import ilc_site
from oil.floorplan.mall import load_mall_site
from oil.routes.build import RouteParams, build_route_network
from oil.sim.building import generate_office_building

VARIANTS = {
    "default": RouteParams(),
    "thesis": RouteParams(densify=None, smooth=None, prune=False, link="nearest"),
}


def run(name: str, load, repeat: int) -> None:  # type: ignore[no-untyped-def]
    t0, c0 = time.perf_counter(), time.process_time()
    building = load()
    load_s, load_cpu = time.perf_counter() - t0, time.process_time() - c0
    n_spaces = sum(len(f.spaces) for f in building.floors)
    print(
        f"\n{name}: {len(building.floors)} floors, {n_spaces} spaces, "
        f"parse {load_s:.2f} s wall, {load_cpu:.2f} s CPU"
    )
    acc = [s.name for f in building.floors for s in f.spaces if s.category.accessible]
    for vname, params in VARIANTS.items():
        times, cpus = [], []
        for _ in range(repeat):
            t0, c0 = time.perf_counter(), time.process_time()
            net = build_route_network(building, params)
            times.append(time.perf_counter() - t0)
            cpus.append(time.process_time() - c0)
        best, best_cpu = min(times), min(cpus)
        comps = net.components_per_floor()
        ft = net.metadata["floor_timings"]
        unreachable = net.unreachable_spaces(acc)
        print(
            f"  {vname:8s} build best {best:6.2f} s wall / {best_cpu:6.2f} s CPU (of "
            f"{repeat}); parse+build {load_s + best:6.2f} s wall / "
            f"{load_cpu + best_cpu:6.2f} s CPU; {net.n_nodes} nodes, {net.n_edges} edges, "
            f"unreachable {len(unreachable)}"
        )
        for f in building.floors:
            st = net.metadata["stats"][f.name]
            print(
                f"    {f.name:>6}: {ft[f.name]:5.2f} s  raw {st['raw_nodes']:6d} -> "
                f"{st['nodes']:6d} interior nodes, {int((net.floor == f.name).sum()):6d} "
                f"nodes, components {comps[f.name]}"
            )
        print(f"    link+merge (building): {net.metadata['link_merge_s']:.2f} s")


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--repeat", type=int, default=3)
    ap.add_argument("--site", type=Path, default=ilc_site("site1"))
    a = ap.parse_args()
    print(f"python {sys.version.split()[0]}, single-thread env")
    if (a.site / "F1" / "geojson_map.json").is_file():
        run(f"mall {a.site.name}", lambda: load_mall_site(a.site).building, a.repeat)
    else:
        print(f"mall data not found in {a.site}: skipped")
    run("office (seed 0, 5 floors)", lambda: generate_office_building(seed=0, floors=5), a.repeat)


if __name__ == "__main__":
    main()
