"""Device budgets of the thin client: install size, cold import, memory, CPU, download bytes.

1. Install: a fresh venv with ``pip install .`` (no extras) against one with ``httpx numpy
   scipy`` alone (pip from this interpreter, wheels from its cache). Target: the client
   environment at most 15 MB larger.
2. Cold import of ``client`` in the client venv (a new process per run, median of runs);
   also with the modules the first client and the first localizer fit load (httpx,
   ``oil.localize``). Target: ``import client`` <= 0.3 s.
3. UJIIndoorLoc-size deployment (the real training set: 3 buildings, 13 floors, 905 spaces,
   520 APs) in an :class:`client.OilDevice` cache, one scope per floor: memory held by the
   fitted model after the first localize (tracemalloc), CPU per localize, and the bytes of
   the fingerprint downloads (JSON and gzip, as the server's GZipMiddleware sends them) for
   the whole deployment and for a prefetch of the 3 floors a scan hears. Target: <= 50 MB.
4. Route networks: the mall (ILC site1, five floors, built with ``oil.routes``) and a
   synthetic UJI-size office (3 buildings, ~905 spaces): memory held by the parsed
   :class:`oil.routes.network.RouteNetwork`, and the download bytes (JSON, gzip).

Run: ``.venv/bin/python bench/bench_device.py [--skip-install] [--runs 7] [--json OUT]``
(with ``OIL_DATA_DIR`` set; sections 3-4 skip when the data set is absent).
"""

from __future__ import annotations

import argparse
import dataclasses
import gc
import gzip
import json
import os
import statistics
import subprocess
import sys
import tempfile
import time
import tracemalloc
from pathlib import Path

for _v in ("OMP_NUM_THREADS", "OPENBLAS_NUM_THREADS", "MKL_NUM_THREADS"):
    os.environ.setdefault(_v, "1")

import numpy as np  # noqa: E402 - after the thread pins

REPO = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(REPO))

MB = 1e6
GZIP_LEVEL = 9  # starlette's GZipMiddleware default


# -- 1. install size -------------------------------------------------------------------------
def _du(path: Path) -> int:
    return sum(p.stat().st_size for p in path.rglob("*") if p.is_file() and not p.is_symlink())


def make_venv(root: Path, *requirements: str) -> Path:
    """A venv without pip of its own; pip runs from this interpreter (and its cache)."""
    subprocess.run([sys.executable, "-m", "venv", "--without-pip", str(root)], check=True)
    py = root / "bin" / "python"
    subprocess.run(
        [sys.executable, "-m", "pip", "--python", str(py), "install", "-q", *requirements],
        cwd=REPO,
        check=True,
    )
    return py


def site_packages(py: Path) -> Path:
    out = subprocess.run(
        [str(py), "-c", "import sysconfig; print(sysconfig.get_paths()['purelib'])"],
        capture_output=True,
        text=True,
        check=True,
    )
    return Path(out.stdout.strip())


def install_sizes(tmp: Path) -> tuple[dict[str, object], Path]:
    base_py = make_venv(tmp / "base", "httpx", "numpy", "scipy")
    client_py = make_venv(tmp / "client", ".")
    base_sp, client_sp = site_packages(base_py), site_packages(client_py)
    base, client = _du(base_sp), _du(client_sp)
    extra = {
        p.name: _du(p) if p.is_dir() else p.stat().st_size
        for p in client_sp.iterdir()
        if not (base_sp / p.name).exists()
    }
    res: dict[str, object] = {
        "httpx_numpy_scipy_mb": round(base / MB, 1),
        "client_env_mb": round(client / MB, 1),
        "delta_mb": round((client - base) / MB, 1),
        "extra_entries_mb": {
            k: round(v / MB, 2) for k, v in sorted(extra.items(), key=lambda kv: -kv[1]) if v > 1e4
        },
    }
    return res, client_py


# -- 2. cold import --------------------------------------------------------------------------
IMPORT = (
    "import time; t, c = time.perf_counter(), time.process_time(); {stmt}; "
    "print(time.perf_counter() - t, time.process_time() - c)"
)


def cold_import(py: Path, stmt: str, runs: int) -> dict[str, float]:
    times, cpus = [], []
    for _ in range(runs):
        out = subprocess.run(
            [str(py), "-c", IMPORT.format(stmt=stmt)],
            capture_output=True,
            text=True,
            check=True,
            cwd=tempfile.gettempdir(),  # not the repository: the installed packages
        )
        wall, cpu = (float(v) for v in out.stdout.split())
        times.append(wall)
        cpus.append(cpu)
    return {
        "median_s": round(statistics.median(times), 3),
        "min_s": round(min(times), 3),
        "median_cpu_s": round(statistics.median(cpus), 3),
        "load_average_1min": round(os.getloadavg()[0], 1),
    }


# -- 3. UJIIndoorLoc-size fingerprints -------------------------------------------------------
def _gz(text: str) -> int:
    return len(gzip.compress(text.encode(), compresslevel=GZIP_LEVEL))


def uji_device(tmp: Path, runs: int) -> dict[str, object]:
    from client import DeviceCache, OilClient, OilDevice
    from oil.datasets import uji_training
    from oil.eval.uji import build_db, load_uji
    from oil.fingerprint.wire import to_wire

    data = load_uji(uji_training())
    # BSSIDs travel lower-case (the server stores them so; the device lower-cases scans).
    data = dataclasses.replace(data, ap_ids=tuple(a.lower() for a in data.ap_ids))
    db = build_db(data)
    cache = DeviceCache(tmp / "uji-cache", max_bytes=10**10)
    floors: dict[tuple[str, str], list[str]] = {}
    for sid in db.space_ids:
        fp = db.space(sid)
        floors.setdefault((f"UJI-{fp.building}", str(fp.floor)), []).append(sid)
    sizes: dict[tuple[str, str], tuple[int, int]] = {}
    for (b, f), ids in sorted(floors.items()):
        text = json.dumps(to_wire(db, spaces=ids), separators=(",", ":"))
        sizes[(b, f)] = (len(text), _gz(text))
        cache.put("fingerprints", b, f, text, version=db.version)
    whole = json.dumps(to_wire(db), separators=(",", ":"))
    n_aps = len({a for sid in db.space_ids for a in db.space(sid).counts})

    offline = OilClient(base_url="http://127.0.0.1:9", token="t", max_retries=0, timeout=1)
    # Warm-up on a one-floor cache: the lazily imported modules load outside the measurement.
    warm = DeviceCache(tmp / "warm")
    b0, f0 = next(iter(sorted(floors)))
    warm.put("fingerprints", b0, f0, cache.get("fingerprints", b0, f0).text, version=1)  # type: ignore[union-attr]
    OilDevice(offline, cache=warm).localize({"x": -50.0})

    rng = np.random.default_rng(0)
    rows = rng.choice(len(data.rssi), size=300, replace=False)
    scans = [
        {data.ap_ids[j]: float(v) for j, v in enumerate(data.rssi[i]) if np.isfinite(v)}
        for i in rows
    ]
    device = OilDevice(offline, cache=cache)
    gc.collect()
    tracemalloc.start()
    t0, c0 = time.perf_counter(), time.process_time()
    device.localize(scans[0])  # the first localize fits the model from the cache
    fit_s, fit_cpu = time.perf_counter() - t0, time.process_time() - c0
    gc.collect()
    held, peak = tracemalloc.get_traced_memory()
    tracemalloc.stop()
    cpu = []
    for _ in range(runs):
        c0 = time.process_time()
        for s in scans:
            device.localize(s)
        cpu.append((time.process_time() - c0) / len(scans))
    found = [device.localize(s) for s in scans]
    hit_bf = sum(
        (r.building, r.floor) == (f"UJI-{data.building[i]}", str(data.floor[i]))
        for r, i in zip(found, rows, strict=True)
    )
    top3 = sorted(sizes.values(), key=lambda s: -s[0])[:3]
    return {
        "buildings": len({b for b, _ in floors}),
        "floors": len(floors),
        "spaces": len(db.space_ids),
        "ap_columns": len(data.ap_ids),
        "aps_heard": n_aps,
        "model_held_mb": round(held / MB, 1),
        "fit_peak_mb": round(peak / MB, 1),
        "first_localize_fit_s": round(fit_s, 2),
        "first_localize_fit_cpu_s": round(fit_cpu, 2),
        "cpu_ms_per_localize": round(1000 * statistics.median(cpu), 3),
        "building_floor_hit_rate": round(hit_bf / len(scans), 3),  # training scans: a check
        "download_all_json_mb": round(len(whole) / MB, 2),
        "download_all_gzip_mb": round(_gz(whole) / MB, 2),
        "download_per_floor_json_mb": round(sum(s[0] for s in sizes.values()) / MB, 2),
        "download_per_floor_gzip_mb": round(sum(s[1] for s in sizes.values()) / MB, 2),
        "prefetch_3_largest_floors_json_mb": round(sum(s[0] for s in top3) / MB, 2),
        "prefetch_3_largest_floors_gzip_mb": round(sum(s[1] for s in top3) / MB, 2),
    }


# -- 4. route networks -----------------------------------------------------------------------
def route_network_budget(net_doc: dict[str, object]) -> dict[str, object]:
    from oil.routes.network import RouteNetwork

    text = json.dumps(net_doc, separators=(",", ":"))
    doc = json.loads(text)
    gc.collect()
    tracemalloc.start()
    net = RouteNetwork.from_geojson(doc)
    del doc
    gc.collect()
    held, _ = tracemalloc.get_traced_memory()
    tracemalloc.stop()
    return {
        "nodes": net.n_nodes,
        "edges": net.n_edges,
        "floors": len(set(net.floor.tolist())),
        "held_mb": round(held / MB, 2),
        "download_json_mb": round(len(text) / MB, 2),
        "download_gzip_mb": round(_gz(text) / MB, 2),
    }


def mall_routes() -> dict[str, object]:
    from oil.datasets import ilc_site
    from oil.floorplan.mall import load_mall_site
    from oil.routes.build import build_route_network

    net = build_route_network(load_mall_site(ilc_site("site1")).building)
    return route_network_budget(net.to_geojson())


def uji_size_routes() -> dict[str, object]:
    """Three synthetic office buildings of 4, 4 and 5 floors, ~905 spaces in all."""
    from oil.routes.build import build_route_network
    from oil.sim.building import generate_office_building

    out: dict[str, object] = {"spaces": 0, "nodes": 0, "edges": 0, "held_mb": 0.0}
    out.update(download_json_mb=0.0, download_gzip_mb=0.0)
    for k, floors in enumerate((4, 4, 5)):
        b = generate_office_building(k, floors=floors, rooms_per_side=25, name=f"U{k}")
        out["spaces"] = int(out["spaces"]) + sum(len(f.spaces) for f in b.floors)  # type: ignore[call-overload]
        r = route_network_budget(build_route_network(b).to_geojson())
        for key in ("nodes", "edges", "held_mb", "download_json_mb", "download_gzip_mb"):
            out[key] = round(out[key] + r[key], 2)  # type: ignore[operator]
    return out


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--skip-install", action="store_true", help="skip sections 1-2 (venvs)")
    ap.add_argument("--runs", type=int, default=7, help="cold imports / localize repeats")
    ap.add_argument("--json", type=Path, help="write the figures here")
    a = ap.parse_args()
    res: dict[str, object] = {}
    with tempfile.TemporaryDirectory(prefix="oil-bench-device-") as tmp_s:
        tmp = Path(tmp_s)
        if not a.skip_install:
            res["install"], py = install_sizes(tmp)
            print(f"install: {res['install']}", flush=True)
            res["import"] = {
                "client": cold_import(py, "import client", a.runs),
                "client+httpx": cold_import(py, "import client, httpx", a.runs),
                "client+httpx+oil.localize": cold_import(
                    py, "import client, httpx, oil.localize", a.runs
                ),
            }
            print(f"import: {res['import']}", flush=True)
        from oil.datasets import data_dir

        if not (data_dir() / "ujiindoorloc").exists():
            print(f"no data set under {data_dir()}: sections 3-4 skipped")
        else:
            res["uji_fingerprints"] = uji_device(tmp, a.runs)
            print(f"UJI fingerprints: {res['uji_fingerprints']}", flush=True)
            res["uji_size_routes"] = uji_size_routes()
            print(f"UJI-size routes: {res['uji_size_routes']}", flush=True)
            res["mall_routes"] = mall_routes()
            print(f"mall routes: {res['mall_routes']}", flush=True)
    if a.json:
        a.json.write_text(json.dumps(res, indent=2))


if __name__ == "__main__":
    main()
