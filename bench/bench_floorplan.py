"""Floor-plan throughput: generate, write and read thesis XML / OIL GeoJSON, validate.

Run: .venv/bin/python bench/bench_floorplan.py [--floors 10 --rooms-per-side 25 --repeat 3]
Prints the best of ``repeat`` wall-clock and CPU timings per step (no assertions); on a loaded
machine the CPU column is the steadier one.
"""

from __future__ import annotations

import argparse
import time
from collections.abc import Callable
from typing import Any

from oil.datasets import ilc_site
from oil.floorplan.geojson import dumps_geojson, load_geojson
from oil.floorplan.io import load_floorplan
from oil.floorplan.thesis_xml import dump_thesis_xml, load_thesis_xml
from oil.floorplan.validation import validate_and_repair
from oil.sim.building import generate_office_building


def best(fn: Callable[[], Any], repeat: int) -> tuple[float, Any]:
    """Best wall-clock seconds of ``repeat`` runs (the best CPU seconds go to ``CPU``)."""
    t_best, c_best, out = float("inf"), float("inf"), None
    for _ in range(repeat):
        t, c = time.perf_counter(), time.process_time()
        out = fn()
        t_best = min(t_best, time.perf_counter() - t)
        c_best = min(c_best, time.process_time() - c)
    best.cpu = c_best  # type: ignore[attr-defined]
    return t_best, out


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__)
    ap.add_argument("--floors", type=int, default=10)
    ap.add_argument("--rooms-per-side", type=int, default=25)
    ap.add_argument("--repeat", type=int, default=3)
    a = ap.parse_args()
    t, b = best(
        lambda: generate_office_building(seed=0, floors=a.floors, rooms_per_side=a.rooms_per_side),
        a.repeat,
    )
    n_s, n_p = len(b.spaces()), len(b.portals())
    print(
        f"building: {a.floors} floors x {a.rooms_per_side} rooms/side = {n_s} spaces, {n_p} portals"
    )
    rows = [("generate_office_building", t, best.cpu)]
    t, xml = best(lambda: dump_thesis_xml(b, units="ft"), a.repeat)
    rows.append((f"dump_thesis_xml ({len(xml) / 1e6:.2f} MB)", t, best.cpu))
    rows.append(
        (
            "load_thesis_xml (+validate)",
            best(lambda: load_thesis_xml(xml, units="ft"), a.repeat)[0],
            best.cpu,
        )
    )
    t, gj = best(lambda: dumps_geojson(b), a.repeat)
    rows.append((f"dumps_geojson ({len(gj) / 1e6:.2f} MB)", t, best.cpu))
    rows.append(
        (
            "load_geojson (no validation)",
            best(lambda: load_geojson(gj, validate=False), a.repeat)[0],
            best.cpu,
        )
    )
    rows.append(
        ("validate_and_repair", best(lambda: validate_and_repair(b), a.repeat)[0], best.cpu)
    )
    rows.append(
        ("load_floorplan auto (GeoJSON)", best(lambda: load_floorplan(gj), a.repeat)[0], best.cpu)
    )
    print(f"  {'step':40s} {'wall ms':>9s} {'CPU ms':>9s}")
    for name, t, c in rows:
        print(f"  {name:40s} {t * 1e3:9.1f} {c * 1e3:9.1f}")
    mall = ilc_site() / "B1" / "geojson_map.json"
    if mall.is_file():  # a real floor plan: the ILC mall's B1
        data = mall.read_bytes()
        t, res = best(lambda: load_floorplan(data, floor_name="B1"), 1)
        c = best.cpu
        mb = res.building
        tv = best(lambda: validate_and_repair(mb), a.repeat)[0]
        cv = best.cpu
        print(
            f"ILC mall B1: {len(mb.spaces())} spaces, {len(mb.portals())} portals, "
            f"{len(res.report)} report entries"
        )
        print(f"  {'load_floorplan mall (parse + validate)':40s} {t * 1e3:9.1f} {c * 1e3:9.1f}")
        print(f"  {'validate_and_repair':40s} {tv * 1e3:9.1f} {cv * 1e3:9.1f}")
    else:
        print(f"(ILC mall B1 not found under {ilc_site()}: skipped)")


if __name__ == "__main__":
    main()
