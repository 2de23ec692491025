"""The mall's per-walk PDR calibration, learned magnetic weight and WiFi emission variants.

    OIL_DATA_DIR=/work/shared/data .venv/bin/python bench/bench_mall_calib.py \\
        --floors B1,F1,F2,F3,F4 --folds 4 --cache /tmp/mall17/cache --json /tmp/mall17/f4.json

The protocol of :func:`oil.eval.mall.evaluate_mall` (:func:`oil.eval.mall.mall_folds`:
folds by trace, every model from the training folds, the floor identified among
``--floors`` by WiFi), each fold's models fitted once (with the magnetic fingerprints and,
if a variant asks for it, each floor's learned magnetic weight) and every variant of
``VARIANTS`` (``MallConfig`` overrides: ``walk_pdr``, ``magnetic``, ``mag_weight_fit``)
decoding each test walk with the same WiFi distances (docs/mall.md, sixth and seventh
rounds). A variant with ``wifi_support`` (the seventh round's support variance of the WiFi
emission) decodes with models fitted with it; each fold is then fitted twice, with and
without (the same fingerprints and distances). ``--variants a,b`` picks some (the
learned weights are fitted once a fold: ``mag_fit`` and ``mag_fit_swap`` belong in
separate runs, since with both every ``mag_fit*`` variant takes the swapped weights).
Prints one line a variant (mean / median / p90, online mean, per floor), the learned
weights and the walks' fitted PDR gains; ``--json`` keeps them and every waypoint's
error; ``--pool A.json B.json`` pools runs (e.g. folds in separate processes).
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
    identify_floor,
    mall_folds,
    point_estimates,
    summarize,
    walk_posteriors,
    waypoint_errors,
)
from oil.motion.pdr import fit_pdr, step_vectors

_FIT = {"magnetic": True, "mag_weight_fit": True}
VARIANTS: dict[str, dict[str, Any]] = {
    "wifi_motion": {},
    "em": {"walk_pdr": "em"},
    "soft_em": {"walk_pdr": "soft_em"},
    "bank": {"walk_pdr": "bank"},
    "mag": {"magnetic": True},
    "mag_fit": {**_FIT},
    "mag_fit_swap": {**_FIT, "mag_fit_swap": True},
    "mag_fit+em": {**_FIT, "walk_pdr": "em"},
    "mag_fit+soft_em": {**_FIT, "walk_pdr": "soft_em"},
    "mag_fit+bank": {**_FIT, "walk_pdr": "bank"},
    "mag+soft_em": {"magnetic": True, "walk_pdr": "soft_em"},
    "mag+bank": {"magnetic": True, "walk_pdr": "bank"},
    "em_sd0.05": {"walk_pdr": "em", "walk_pdr_prior_sd": 0.05},
    "soft_em_sd0.05": {"walk_pdr": "soft_em", "walk_pdr_prior_sd": 0.05},
    "em_sd0.1": {"walk_pdr": "em", "walk_pdr_prior_sd": 0.1},
    "bank_sd0.05": {"walk_pdr": "bank", "walk_pdr_prior_sd": 0.05},
    "wifi_support": {"wifi_support": True},
    "plain_wifi": {"wifi_support": False},  # the emission before the seventh round
    "wifi_support+mag_fit": {**_FIT, "wifi_support": True},
    # the tenth round: the support variance with eps searched jointly
    "wifi_support_joint_eps": {"wifi_support": True, "wifi_support_joint_eps": True},
    # the eighth round: the WiFi emission as a mixture over the survey scans
    "mixture": {"wifi_mixture": True},
    "mixture_heading": {"wifi_mixture": True, "wifi_mixture_headings": (0.0, 0.5, 1.0, 2.0, 4.0)},
    "mixture_bw0.75": {"wifi_mixture": True, "wifi_mixture_bandwidth": 0.75},
    "mixture_heading_bw0.75": {
        "wifi_mixture": True,
        "wifi_mixture_headings": (0.0, 0.5, 1.0, 2.0, 4.0),
        "wifi_mixture_bandwidth": 0.75,
    },
    # the ninth round: the kernel-mean and mixture emissions blended, w fitted per floor
    "blend": {"wifi_blend": True},
    "blend_bw0.75": {"wifi_blend": True, "wifi_mixture_bandwidth": 0.75},
    # the control: the kernel-mean emission with the blend's scale and eps refitted, no mixture
    "blend_w0": {"wifi_blend": True, "wifi_blend_weights": (0.0,)},
    # w = 0 refitted as a candidate too: the mixture only where it adds to the best kernel fit
    "blend_free": {"wifi_blend": True, "wifi_blend_weights": (0.0, 0.25, 0.5, 0.75, 1.0)},
    # per-access-point noise: the distance weighted per AP (and reading level) by the
    # inverse residual variance, kept per floor where it scores better on the held-out half
    "ap_noise": {"wifi_ap_noise": "ap"},
    "ap_noise_level": {"wifi_ap_noise": "ap_level"},
    "ap_noise_drop": {"wifi_ap_noise": "ap", "wifi_ap_noise_drop": 1.0},
    # the weights with kappa and alpha held at the plain fit's (beta, eps refitted)
    "ap_noise_fixed": {"wifi_ap_noise": "ap", "wifi_ap_noise_fixed_support": True},
    # the twelfth round: each training reading placed at its own heard time
    "reading_times": {"reading_times": True},
    "reading_times_bw1.0": {"reading_times": True, "bandwidth": 1.0},
    "reading_times_bw2.0": {"reading_times": True, "bandwidth": 2.0},
    "reading_times_age5": {"reading_times": True, "survey_max_age": 5.0},
    "reading_times_age12": {"reading_times": True, "survey_max_age": 12.0},
    # and its test side: each test reading's share of its scan's emission at its own bin
    "reading_bins": {"reading_bins": True},
    "reading_times+bins": {"reading_times": True, "reading_bins": True},
    # the thirteenth round: the decode's reset, rho a bin, uniform or by the bin's WiFi
    "reset1e-3": {"reset": 1e-3},
    "reset1e-2": {"reset": 1e-2},
    "reset_wifi1e-3": {"reset": 1e-3, "reset_to": "wifi"},
    "reset_wifi1e-2": {"reset": 1e-2, "reset_to": "wifi"},
    "reset_fit": {"reset_fit": True},  # rho of (0, 1e-3, 1e-2) per floor, held-out half
    # with the options that lose F3's fold-0 walk
    "reading_times+reset1e-3": {"reading_times": True, "reset": 1e-3},
    "reading_times+reset_wifi1e-3": {"reading_times": True, "reset": 1e-3, "reset_to": "wifi"},
    "ap_noise+reset1e-3": {"wifi_ap_noise": "ap", "reset": 1e-3},
    "ap_noise+reset_wifi1e-3": {"wifi_ap_noise": "ap", "reset": 1e-3, "reset_to": "wifi"},
    # the fourteenth round: cells shrunk towards each AP's log-distance model (Eq. 2.1)
    "path_loss": {"spatial_prior": "path_loss"},
    "path_loss_m0.25": {"spatial_prior": "path_loss", "path_loss_prior_weight": 0.25},
    "path_loss_m1": {"spatial_prior": "path_loss", "path_loss_prior_weight": 1.0},
    "bank_fine_sd0.05": {
        "walk_pdr": "bank",
        "walk_pdr_prior_sd": 0.05,
        "walk_pdr_scales": (0.95, 1.0, 1.05),
        "walk_pdr_headings": (-0.05, 0.0, 0.05),
    },
}

T0 = time.perf_counter()


def _estimate(wp, model, ti, cfg):  # type: ignore[no-untyped-def]
    from oil.eval.mall import TrackEstimate

    xy = model.cells.xy
    smooth, mass = point_estimates(wp.post, xy, cfg.local_radius, cfg.point)
    online, _ = point_estimates(wp.alphas, xy, cfg.local_radius, cfg.point)
    vec = step_vectors(ti.steps, cfg.pdr)
    return TrackEstimate(
        model.floor, wp.times, smooth, online, wp.wifi_t, wp.wifi_xy, wp.post.argmax(axis=1),
        ti.steps.t, np.cumsum(vec, axis=0), mass, wp.first_fix, cfg.ends_pdr,
    )  # fmt: skip


def run(
    floors: list[str], folds: list[int], cache: str | None, cfg: MallConfig, names: list[str]
) -> dict[str, Any]:
    from cli.match_mall import _network
    from oil.datasets import ilc_site

    site = ilc_site("site1")
    building, net = _network(site)
    mf = mall_folds(site, building, net, cfg, floors=floors, cache_dir=cache, run_folds=folds)
    vcfg = {n: replace(cfg, **VARIANTS[n]) for n in names}
    need_mag = any(c.magnetic for c in vcfg.values())
    need_fit = any(c.mag_weight_fit for c in vcfg.values())
    swap = any(c.mag_fit_swap for c in vcfg.values())
    fit_cfg = replace(cfg, magnetic=need_mag, mag_weight_fit=need_fit, mag_fit_swap=swap)
    fit_cfg = replace(fit_cfg, reset_fit=any(c.reset_fit for c in vcfg.values()))
    # the variants' WiFi fits: plain, with the support variance (seventh round), as a
    # mixture over the survey scans (eighth round)
    first = _wifi_key(vcfg[names[0]])  # the first variant's fit finds the floor
    supports = sorted({_wifi_key(c) for c in vcfg.values()}, key=lambda k: (k != first, str(k)))
    errs: dict[tuple[str, str], list[np.ndarray]] = {
        (n, e): [] for n in names for e in ("fused", "fused_online")
    }
    gains: dict[str, list[list[float]]] = {n: [] for n in names}
    decode_s: dict[str, list[float]] = {n: [] for n in names}
    floor_of, wifi, hits, oracle = [], [], [], []
    weights: dict[str, dict[str, float | None]] = {}
    resets: dict[str, dict[str, float | None]] = {}
    support: dict[str, Any] = {}
    for k in mf.folds:
        fits = {s: mf.fit(k, replace(fit_cfg, **_wifi_fields(s))) for s in supports}
        models, fcfg = fits[supports[0]]
        weights[str(k)] = {m.floor: m.mag_weight for m in models}
        if fit_cfg.reset_fit:
            resets[str(k)] = {m.floor: m.reset for m in models}
            print(f"fold {k} reset fits {resets[str(k)]}")
        support[str(k)] = {
            str(s): {
                m.floor: [m.wifi.beta, m.wifi.eps, m.wifi.kappa, m.wifi.alpha,
                          m.wifi.heading_kappa, m.wifi.blend, m.wifi.blend_scale,
                          m.wifi.mixture_beta, _noise_summary(m.wifi.noise)]
                for m in fits[s][0]
            }
            for s in supports
        }  # fmt: skip
        print(
            f"fold {k} fitted, weights {weights[str(k)]}, support {support.get(str(k))}: "
            f"{time.perf_counter() - T0:.0f} s"
        )
        for fi, f, i, (ti, tr) in mf.test_walks(k):
            dists: list[np.ndarray] = []
            g = identify_floor(models, ti, dists)
            hits.append(g == fi)
            # a variant with other fingerprints (twelfth round) finds the floor and the
            # scans' distances with its own
            own: dict[Any, tuple[int, np.ndarray | None]] = {
                _fp_key(supports[0]): (g, dists[g] if dists[g].size else None)
            }
            for n in names:
                c = replace(vcfg[n], pdr=fcfg.pdr)
                fk = _fp_key(_wifi_key(c))
                if fk not in own:
                    dd: list[np.ndarray] = []
                    gk = identify_floor(fits[_wifi_key(c)][0], ti, dd)
                    own[fk] = (gk, dd[gk] if dd[gk].size else None)
                gv, d = own[fk]
                mg = fits[_wifi_key(c)][0][gv]
                t1 = time.perf_counter()
                wp = walk_posteriors(mg, ti, c, d)
                decode_s[n].append(time.perf_counter() - t1)
                e = waypoint_errors(_estimate(wp, mg, ti, c), tr)
                errs[(n, "fused")].append(e["fused"])
                errs[(n, "fused_online")].append(e["fused_online"])
                gains[n].append([abs(wp.gain), float(np.angle(wp.gain))])
            o = fit_pdr([ti.steps], [(tr.way_t, tr.way_xy)], fcfg.pdr)  # the oracle's gain
            oracle.append([o.stride / fcfg.pdr.stride, o.heading_offset - fcfg.pdr.heading_offset])
            floor_of.append(np.full(len(tr.way_t), f))
            print(f"fold {k} {f} walk {i}: {time.perf_counter() - T0:.0f} s", flush=True)
            wifi.append(e["wifi"])
    fl = np.concatenate(floor_of)
    out: dict[str, Any] = {"floors": floors, "folds": mf.folds, "n_waypoints": int(len(fl))}
    out["floor_hit_trace"] = float(np.mean(hits))
    out["wifi_only"] = summarize(np.concatenate(wifi))
    out["floor_of"] = fl.tolist()
    out["mag_weights"] = weights
    out["reset_fits"] = resets  # per fold and floor: rho chosen on the held-out half
    out["support_fits"] = support  # per fold and floor: beta, eps, kappa, alpha, ..., blend
    for n in names:
        sm, on = np.concatenate(errs[(n, "fused")]), np.concatenate(errs[(n, "fused_online")])
        ga, orc = np.array(gains[n]), np.array(oracle)
        out[n] = {
            **summarize(sm),
            "online_mean_error_m": summarize(on)["mean_error_m"],
            "online_median_error_m": summarize(on)["median_error_m"],
            "per_floor": {f: summarize(sm[fl == f]) for f in floors},
            "per_floor_online": {f: summarize(on[fl == f]) for f in floors},
            "gain_scale_q": np.percentile(ga[:, 0], [10, 50, 90]).round(3).tolist(),
            "gain_angle_q": np.percentile(ga[:, 1], [10, 50, 90]).round(3).tolist(),
            "corr_oracle": [_corr(ga[:, j], orc[:, j]) for j in (0, 1)],
            "decode_s_median": round(float(np.median(decode_s[n])), 3),
            "decode_s_mean": round(float(np.mean(decode_s[n])), 3),
            "errors": sm.round(3).tolist(),
            "online_errors": on.round(3).tolist(),
        }
    return out


_FpKey = tuple[bool, float, float | None, str, float]
_WifiKey = tuple[
    bool, bool, tuple[float, ...], float | None, bool, tuple[float, ...], bool, Any, _FpKey
]  # fmt: skip


def _noise_summary(noise: Any) -> Any:
    """A fitted APNoise as [APs, weight median, APs left out, level factors] (None: none)."""
    if noise is None:
        return None
    w = noise.weight
    return [len(w), round(float(np.median(w)), 3), int(np.sum(w == 0)),
            [round(v, 3) for v in noise.level]]  # fmt: skip


def _wifi_key(c: MallConfig) -> _WifiKey:
    """What a variant's WiFi fit depends on: support variance, mixture, its heading grid
    and kernel, the blend (ninth round), eps searched jointly (tenth round), the
    per-access-point noise (eleventh round), and the fingerprints' reading placement,
    bandwidth and training max age (twelfth round) and spatial prior (fourteenth)."""
    joint = c.wifi_support and c.wifi_support_joint_eps
    noise = (c.wifi_ap_noise, c.wifi_ap_noise_powers, c.wifi_ap_noise_m,
             c.wifi_ap_noise_expected, c.wifi_ap_noise_drop,
             c.wifi_ap_noise_fixed_support)  # fmt: skip
    fp = (c.reading_times, c.bandwidth, c.survey_max_age, c.spatial_prior,
          c.path_loss_prior_weight)  # fmt: skip
    if not (c.wifi_mixture or c.wifi_blend):
        return (c.wifi_support, False, (), None, False, (), joint, noise, fp)
    return (c.wifi_support, c.wifi_mixture, c.wifi_mixture_headings, c.wifi_mixture_bandwidth,
            c.wifi_blend, c.wifi_blend_weights if c.wifi_blend else (), joint, noise,
            fp)  # fmt: skip


def _fp_key(key: _WifiKey) -> _FpKey:
    """The part of a WiFi fit's key the fingerprints (and so the scans' distances) depend on."""
    return key[-1]


def _wifi_fields(key: _WifiKey) -> dict[str, Any]:
    s, mix, hk, bw, blend, weights, joint, noise_key, (rt, band, age, sp, spw) = key
    noise, powers, m, expected, drop, fixed = noise_key
    return {
        "wifi_ap_noise_fixed_support": fixed,
        "wifi_ap_noise": noise,
        "wifi_ap_noise_powers": powers,
        "wifi_ap_noise_m": m,
        "wifi_ap_noise_expected": expected,
        "wifi_ap_noise_drop": drop,
        "reading_times": rt,
        "bandwidth": band,
        "survey_max_age": age,
        "spatial_prior": sp,
        "path_loss_prior_weight": spw,
        "wifi_support_joint_eps": joint,
        "wifi_blend_weights": weights,
        "wifi_support": s,
        "wifi_mixture": mix,
        "wifi_mixture_headings": hk or (0.0,),
        "wifi_mixture_bandwidth": bw,
        "wifi_blend": blend,
    }


def _corr(a: np.ndarray, b: np.ndarray) -> float:
    """Correlation of a walk's fitted and oracle gain (NaN when one is constant)."""
    if np.std(a) == 0 or np.std(b) == 0:
        return float("nan")
    return round(float(np.corrcoef(a, b)[0, 1]), 2)


def _line(name: str, r: dict[str, Any]) -> str:
    return (
        variant_line(name, r)
        + (
            f"  gain |g| {r['gain_scale_q']} arg {r['gain_angle_q']} corr {r['corr_oracle']}"
            if "gain_scale_q" in r
            else ""
        )
        + (f"  decode {r['decode_s_median']} s median a walk" if "decode_s_median" in r else "")
    )


def pool(paths: list[str]) -> None:
    """Print each variant's figures over the waypoints of several ``--json`` outputs."""
    runs = load_runs(paths)
    names = [n for n in VARIANTS if all(n in r for r in runs)]
    print(f"pooled {[r['folds'] for r in runs]}: {sum(len(r['floor_of']) for r in runs)} waypoints")
    for n in names:
        r = pooled_summary(runs, n)
        print(_line(n, r))
        print(
            "    online per floor "
            + " ".join(f"{f} {m:.2f}" for f, m in r["online_per_floor"].items())
        )


def main() -> None:
    ap = mall_bench_parser(__doc__)
    ap.add_argument("--variants", default="wifi_motion,em,soft_em,bank")
    a = ap.parse_args()
    if a.pool:
        pool(a.pool)
        return
    names = a.variants.split(",")
    out = timed_run(a, lambda floors, folds: run(floors, folds, a.cache, MallConfig(), names))
    print(
        f"{out['floors']} folds {out['folds']}: {out['n_waypoints']} waypoints, floor "
        f"{out['floor_hit_trace']:.4f}, WiFi only {out['wifi_only']}, {out['wall_s']} s, "
        f"load {out['load'][0]:.1f}; magnetic weights {out['mag_weights']}; "
        f"support fits {out['support_fits']}"
    )
    for n in names:
        print(_line(n, out[n]))
    write_json(out, a.json)


if __name__ == "__main__":
    main()
