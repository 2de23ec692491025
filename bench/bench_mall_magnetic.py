"""The mall's magnetic-emission variants against WiFi + motion alone (docs/mall.md, fifth round).

    OIL_DATA_DIR=/work/shared/data .venv/bin/python bench/bench_mall_magnetic.py \\
        --floors F2 --folds 0,1 --cache /tmp/mall15/cache --json /tmp/mall15/f2.json

The protocol of :func:`oil.eval.mall.evaluate_mall` (folds by trace, every model from the
training folds, the floor identified among ``--floors`` by WiFi), but each fold's models are
fitted once and every variant of ``VARIANTS`` (``MallConfig`` overrides of the magnetic
emission; ``mag_calibrate`` and the fingerprint kernel refit only the magnetic
fingerprints) decodes each test walk with the same WiFi distances. ``--variants a,b``
picks some. Prints one line a variant (mean / median / p90, online mean, per floor);
``--json`` keeps them and every waypoint's error; ``--pool A.json B.json`` pools runs.
"""

from __future__ import annotations

import sys
import time
from dataclasses import replace
from pathlib import Path
from typing import Any

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from _mall_bench import (
    load_runs,
    mall_bench_parser,
    pooled_summary,
    timed_run,
    variant_line,
    write_json,
)

from oil.eval.mall import (
    MallConfig,
    fit_floor_magnetic,
    identify_floor,
    mall_folds,
    summarize,
    track,
    waypoint_errors,
)

#: name -> MallConfig overrides (``magnetic`` is set unless the name is "wifi_motion")
_VH = {"mag_features": ("vertical", "horizontal")}
VARIANTS: dict[str, dict[str, Any]] = {
    "wifi_motion": {"magnetic": False},
    "abs_vh": {**_VH},
    "abs_vh_w0.5": {**_VH, "mag_weight": 0.5},
    "abs_vh_noise3": {**_VH, "mag_noise": 3.0},
    "run_vh": {**_VH, "mag_offset": "running"},
    "run_vh_w0.5": {**_VH, "mag_offset": "running", "mag_weight": 0.5},
    "abs_vh_cal2": {**_VH, "mag_calibrate": 2},
    "run_vh_cal2": {**_VH, "mag_offset": "running", "mag_calibrate": 2},
    "abs_norm": {"mag_features": ("norm",)},
    "norm_w0.5": {"mag_features": ("norm",), "mag_weight": 0.5},
    "norm_w2": {"mag_features": ("norm",), "mag_weight": 2.0},
    "norm_noise2": {"mag_features": ("norm",), "mag_noise": 2.0},
    "norm_em": {"mag_features": ("norm",), "mag_offset": "em"},
    "norm_run": {"mag_features": ("norm",), "mag_offset": "running"},
    "norm_cal2": {"mag_features": ("norm",), "mag_calibrate": 2},
    "abs_all": {"mag_features": ("norm", "vertical", "horizontal")},
}

T0 = time.perf_counter()
_REFIT = ("mag_calibrate", "mag_bandwidth", "mag_prior_weight")


def run(
    floors: list[str], folds: list[int], cache: str | None, cfg: MallConfig, names: list[str]
) -> dict[str, Any]:
    from cli.match_mall import _network
    from oil.datasets import ilc_site

    site = ilc_site("site1")
    building, net = _network(site)
    mf = mall_folds(site, building, net, cfg, floors=floors, cache_dir=cache, run_folds=folds)
    folds = mf.folds
    vcfg = {n: replace(cfg, **{"magnetic": True, **VARIANTS[n]}) for n in names}
    errs: dict[tuple[str, str], list[np.ndarray]] = {
        (n, e): [] for n in names for e in ("fused", "fused_online")
    }
    floor_of, wifi, hits = [], [], []
    for k in folds:
        models, fcfg = mf.fit(k, replace(cfg, magnetic=True))
        train = mf.train(k)
        mags: dict[tuple[str, str], Any] = {}
        for n in names:
            c = vcfg[n]
            for f, m in zip(floors, models, strict=True):
                same = all(getattr(c, a) == getattr(cfg, a) for a in _REFIT)
                mags[(n, f)] = m.magnetic if same else fit_floor_magnetic(m.cells, train[f], c)
        for fi, f, i, (ti, tr) in mf.test_walks(k):
            dists: list[np.ndarray] = []
            g = identify_floor(models, ti, dists)
            hits.append(g == fi)
            d = dists[g] if dists[g].size else None
            for n in names:
                c = replace(vcfg[n], pdr=fcfg.pdr)
                model = replace(models[g], magnetic=mags[(n, models[g].floor)])
                e = waypoint_errors(track(model, ti, c, d), tr)
                errs[(n, "fused")].append(e["fused"])
                errs[(n, "fused_online")].append(e["fused_online"])
            floor_of.append(np.full(len(tr.way_t), f))
            print(f"fold {k} {f} walk {i}: {time.perf_counter() - T0:.0f} s", flush=True)
            wifi.append(e["wifi"])
    fl = np.concatenate(floor_of)
    out: dict[str, Any] = {"floors": floors, "folds": folds, "n_waypoints": int(len(fl))}
    out["floor_hit_trace"] = float(np.mean(hits))
    out["wifi_only"] = summarize(np.concatenate(wifi))
    out["floor_of"] = fl.tolist()
    for n in names:
        sm, on = np.concatenate(errs[(n, "fused")]), np.concatenate(errs[(n, "fused_online")])
        out[n] = {
            **summarize(sm),
            "online_mean_error_m": summarize(on)["mean_error_m"],
            "online_median_error_m": summarize(on)["median_error_m"],
            "per_floor": {f: summarize(sm[fl == f]) for f in floors},
            "per_floor_online": {f: summarize(on[fl == f]) for f in floors},
            "errors": sm.round(3).tolist(),
            "online_errors": on.round(3).tolist(),
        }
    return out


def pool(paths: list[str]) -> None:
    """Print each variant's figures over the waypoints of several ``--json`` outputs."""
    runs = load_runs(paths)
    names = [n for n in VARIANTS if all(n in r for r in runs)]
    print(f"pooled {[r['folds'] for r in runs]}: {sum(len(r['floor_of']) for r in runs)} waypoints")
    for n in names:
        print(variant_line(n, pooled_summary(runs, n), 14))


def main() -> None:
    ap = mall_bench_parser(__doc__)
    ap.add_argument("--variants", default=",".join(VARIANTS))
    a = ap.parse_args()
    if a.pool:
        pool(a.pool)
        return
    names = a.variants.split(",")
    out = timed_run(a, lambda floors, folds: run(floors, folds, a.cache, MallConfig(), names))
    print(
        f"{out['floors']} folds {out['folds']}: {out['n_waypoints']} waypoints, floor "
        f"{out['floor_hit_trace']:.4f}, WiFi only {out['wifi_only']}, {out['wall_s']} s, "
        f"load {out['load'][0]:.1f}"
    )
    for n in names:
        print(variant_line(n, out[n], 14))
    write_json(out, a.json)


if __name__ == "__main__":
    main()
