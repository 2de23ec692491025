"""The mall's point-estimate variants from one decode per walk (docs/mall.md, fourth round).

    OIL_DATA_DIR=/work/shared/data .venv/bin/python bench/bench_mall_points.py \\
        --floors F2 --folds 0,1 --cache /tmp/mall/cache --json /tmp/mall/f2.json

The protocol of :func:`oil.eval.mall.evaluate_mall` (folds by trace, every model from the
training folds, the floor identified among ``--floors``), but each test walk's HMM is
decoded once (:func:`oil.eval.mall.walk_posteriors`) and every variant's estimate is taken
from the same posteriors: the point estimate (``MallConfig.point``) and the handling of
the walk's ends (``MallConfig.ends_pdr``). Errors are also split by the waypoint's place in
its walk (first, last, in between). Prints one line a variant; ``--json`` keeps them all
and each test walk's mean errors and training-scan density near its waypoints (``walks``:
the worst walks are the tails to look at) and every waypoint's error;
``--pool A.json B.json ...`` prints the variants over several runs' waypoints (folds run
in separate processes).
"""

from __future__ import annotations

import sys
from dataclasses import replace
from pathlib import Path
from typing import Any

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from _mall_bench import load_runs, mall_bench_parser, pooled_errors, timed_run, write_json

from oil.eval.mall import (
    MallConfig,
    TrackEstimate,
    identify_floor,
    mall_folds,
    point_estimates,
    summarize,
    walk_posteriors,
    waypoint_errors,
)
from oil.motion.pdr import step_vectors

#: (name, point, ends_pdr)
VARIANTS = [
    ("local_mean", "local_mean", False),
    ("local_mean+ends", "local_mean", True),
    ("median", "median", False),
    ("median+ends", "median", True),
    ("map+ends", "map", True),
]


def _estimate(wp, model, ti, cfg, how: str, ends: bool) -> TrackEstimate:  # type: ignore[no-untyped-def]
    xy = model.cells.xy
    smooth, mass = point_estimates(wp.post, xy, cfg.local_radius, how)
    online, _ = point_estimates(wp.alphas, xy, cfg.local_radius, how)
    vec = step_vectors(ti.steps, cfg.pdr)
    return TrackEstimate(
        model.floor, wp.times, smooth, online, wp.wifi_t, wp.wifi_xy, wp.post.argmax(axis=1),
        ti.steps.t, np.cumsum(vec, axis=0), mass, wp.first_fix, ends,
    )  # fmt: skip


def run(floors: list[str], folds: list[int], cache: str | None, cfg: MallConfig) -> dict[str, Any]:
    from cli.match_mall import _network
    from oil.datasets import ilc_site

    site = ilc_site("site1")
    building, net = _network(site)
    mf = mall_folds(site, building, net, cfg, floors=floors, cache_dir=cache, run_folds=folds)
    folds = mf.folds
    keys = [(v, e) for v, _, _ in VARIANTS for e in ("fused", "fused_online")]
    errs: dict[tuple[str, str], list[np.ndarray]] = {k: [] for k in keys}
    place: list[np.ndarray] = []  # 0 first, 1 in between, 2 last waypoint
    floor_of: list[np.ndarray] = []
    wifi: list[np.ndarray] = []
    hits = []
    walks: list[dict[str, Any]] = []  # per test walk: its floor, the found floor, mean errors
    for k in folds:
        models, fcfg = mf.fit(k, cfg)
        dens = {f: _train_density(mf.pairs[f], mf.fold_of[f], k) for f in floors}
        for fi, f, _i, (ti, tr) in mf.test_walks(k):
            dists: list[np.ndarray] = []
            g = identify_floor(models, ti, dists, dedup=fcfg.dedup)
            hits.append(g == fi)
            wp = walk_posteriors(models[g], ti, fcfg, dists[g] if dists[g].size else None)
            for name, how, ends in VARIANTS:
                e = waypoint_errors(_estimate(wp, models[g], ti, fcfg, how, ends), tr)
                errs[(name, "fused")].append(e["fused"])
                errs[(name, "fused_online")].append(e["fused_online"])
            n = len(tr.way_t)
            p = np.ones(n, int)
            p[0], p[-1] = 0, 2
            place.append(p)
            floor_of.append(np.full(n, f))
            wifi.append(e["wifi"])
            walks.append({
                "name": tr.name, "floor": f, "found": models[g].floor, "n_way": n,
                "duration_s": round(float(ti.duration), 1),
                "wifi_mean": round(float(np.nanmean(e["wifi"])), 2),
                "train_scans_5m": round(float(np.mean(dens[f](tr.way_xy))), 1),
                **{v: round(float(errs[(v, "fused")][-1].mean()), 2) for v, _, _ in VARIANTS},
            })  # fmt: skip
    pl, fl = np.concatenate(place), np.concatenate(floor_of)
    out: dict[str, Any] = {"floors": floors, "folds": folds, "n_waypoints": int(len(pl))}
    out["floor_hit_trace"] = float(np.mean(hits))
    out["wifi_only"] = summarize(np.concatenate(wifi))
    for name, _, _ in VARIANTS:
        sm, on = np.concatenate(errs[(name, "fused")]), np.concatenate(errs[(name, "fused_online")])
        out[name] = {
            **summarize(sm),
            "online_mean_error_m": summarize(on)["mean_error_m"],
            "first_mean": summarize(sm[pl == 0])["mean_error_m"],
            "middle_mean": summarize(sm[pl == 1])["mean_error_m"],
            "last_mean": summarize(sm[pl == 2])["mean_error_m"],
            "per_floor": {f: summarize(sm[fl == f]) for f in floors},
            "errors": sm.round(3).tolist(),  # every waypoint, for --pool
            "online_errors": on.round(3).tolist(),
        }
    out["walks"] = walks
    f_err = np.array([w["local_mean"] for w in walks])
    dens_w = np.log1p([w["train_scans_5m"] for w in walks])
    out["corr_error_log_density"] = round(float(np.corrcoef(f_err, dens_w)[0, 1]), 2)
    return out


def _train_density(pairs: list[Any], fold: np.ndarray, k: int) -> Any:
    """A function of (W, 2) points: how many training scans (of the folds other than
    ``k``, at their waypoint-interpolated positions) lie within 5 m of each."""
    from scipy.spatial import cKDTree

    from oil.fingerprint.cells import positions_at

    pts = []
    for (ti, tr), g in zip(pairs, fold, strict=True):
        if g == k:
            continue
        t = np.array([s[2] for s in ti.scans])
        ok = (t >= tr.way_t[0]) & (t <= tr.way_t[-1])
        pts.append(positions_at(t[ok], tr.way_t, tr.way_xy))
    tree = cKDTree(np.concatenate(pts))
    return lambda xy: np.asarray(tree.query_ball_point(xy, 5.0, return_length=True))


def pool(paths: list[str]) -> None:
    """Print each variant's figures over the waypoints of several ``--json`` outputs
    (e.g. folds run in separate processes)."""
    runs = load_runs(paths)
    n = sum(r["n_waypoints"] for r in runs)
    print(f"pooled {[r['folds'] for r in runs]}: {n} waypoints")
    for name, _, _ in VARIANTS:
        e, on = pooled_errors(runs, name)
        s, o = summarize(e), summarize(on)
        print(f"  {name:16s} {s['mean_error_m']:.2f} / {s['median_error_m']:.2f} / "
              f"{s['p90_error_m']:.2f}  online {o['mean_error_m']:.2f}")  # fmt: skip


def main() -> None:
    ap = mall_bench_parser(__doc__)
    ap.add_argument("--dedup", action="store_true")
    a = ap.parse_args()
    if a.pool:
        pool(a.pool)
        return
    cfg = replace(MallConfig(), dedup=a.dedup)
    out = timed_run(a, lambda floors, folds: run(floors, folds, a.cache, cfg))
    print(f"{out['floors']} folds {out['folds']}: {out['n_waypoints']} waypoints, "
          f"floor {out['floor_hit_trace']:.4f}, WiFi only {out['wifi_only']}, "
          f"{out['wall_s']} s, load {out['load'][0]:.1f}; corr(walk error, log training "
          f"scans within 5 m) {out['corr_error_log_density']}")  # fmt: skip
    for name, _, _ in VARIANTS:
        r = out[name]
        print(f"  {name:16s} {r['mean_error_m']:.2f} / {r['median_error_m']:.2f} / "
              f"{r['p90_error_m']:.2f}  online {r['online_mean_error_m']:.2f}  first "
              f"{r['first_mean']:.2f} mid {r['middle_mean']:.2f} last {r['last_mean']:.2f}  "
              + " ".join(f"{f} {v['mean_error_m']:.2f}/{v['median_error_m']:.2f}"
                         for f, v in r["per_floor"].items()))  # fmt: skip
    write_json(out, a.json, indent=1)


if __name__ == "__main__":
    main()
