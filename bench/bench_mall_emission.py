"""The mall's WiFi emission scored per scan (docs/mall.md, fourth round). Prints figures.

    OIL_DATA_DIR=/work/shared/data .venv/bin/python bench/bench_mall_emission.py \\
        --floors B1,F2 --fold 4 --cache /tmp/mall/cache

Per floor, the fingerprints and WiFi temperature are fitted on the other folds' walks
(:func:`oil.eval.mall.fit_floor`), and each test scan inside its walk's waypoints is scored
at its waypoint-interpolated position: the mean log posterior mass within 3 m of the truth,
the best cell's error and the WiFi-only posterior-mean error. Variants:

- ``adaptive_k`` 3 / 5 / 10 (``MallConfig.adaptive_k``: wider kernels where the survey is
  sparse);
- a support prior ``gamma * log(min(weight_c / tau, 1))`` added to each scan's emission
  (cells the training walks barely reach are less likely);
- a per-walk RSSI offset of the test phone: the median over the walk of (cell mean minus
  reading) on the APs heard at each scan's best cell (a device calibration from the walk's
  own WiFi), and, as a ceiling, the offset in -8..8 dB that fits the truth best per walk;
- ``wifi_support`` (``MallConfig.wifi_support``, seventh round): each cell's variance from
  its survey support, ``kappa`` and ``alpha`` fitted on the held-out half;
- ``mixture`` (``MallConfig.wifi_mixture``, eighth round): a mixture over the survey scans
  instead of the distance to each cell's kernel mean (``mixture_bw0.5``, ``0.75``, ``1.0``:
  with a narrower position kernel, m); ``mixture_heading`` (``mixture_heading_bw0.75``,
  ``1.0``): the same with
  von Mises weights on the heading difference, the concentration fitted on the held-out
  half; ``mixture_heading_oracle``: each concentration of the grid scored on the test scans
  (a ceiling, not a method).
- ``blend`` (``MallConfig.wifi_blend``, ninth round): the support-variance kernel-mean
  emission and the mixture blended log-linearly, the mixture's weight ``w`` and a scale
  fitted per floor on the held-out half (``blend_bw0.75``: the mixture's kernel 0.75 m);
  ``blend_oracle``: each weight of the grid (the scale 1, beta and eps as fitted) scored on
  the test scans (a ceiling, not a method); ``blend_w0``: the control, the kernel-mean
  emission with the blend's scale and eps refitted and no mixture; ``blend_free``: the
  blend with that control among its candidates.
- ``wifi_support_joint_eps`` (``MallConfig.wifi_support_joint_eps``, tenth round): the
  support variance with ``eps`` searched jointly with ``kappa``, ``alpha`` and ``beta``.

- ``ap_noise``, ``ap_noise_level``, ``ap_noise_drop`` (``MallConfig.wifi_ap_noise``, the
  "per-access-point noise" round): the support variance's distance weighted per AP (and
  reading level; or with the uninformative APs left out).
- ``reading_times`` (``MallConfig.reading_times``, twelfth round): each training reading
  placed at its own heard time (with the support variance; ``reading_times_bw1.0``,
  ``_bw2.0``: kernel bandwidth 1.0 / 2.0 m, ``reading_times_age5``, ``_age12``: training
  readings at most 5 / 12 s old), each printed after the same fit with the whole scan at
  its median heard time (``wifi_support``, ``wifi_support_bw1.0``, ...).

``--variants`` picks some of ``adaptive``, ``support_prior``, ``offset``, ``wifi_support``,
``mixture``, ``mixture_heading``, ``mixture_heading_oracle``, ``blend``, ``blend_bw0.75``,
``blend_w0``, ``blend_free``, ``blend_oracle``, ``wifi_support_joint_eps``, ``ap_noise``,
``ap_noise_level``, ``ap_noise_drop``, ``reading_times``, ``reading_times_bw1.0``,
``reading_times_bw2.0``, ``reading_times_age5``, ``reading_times_age12`` (default the first
four).
"""

from __future__ import annotations

import argparse
import sys
import time
from dataclasses import replace
from pathlib import Path
from typing import Any

import numpy as np
from scipy.spatial import cKDTree

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from oil.eval.mall import MallConfig, _load_walks, fit_floor, floor_cells
from oil.fingerprint.cells import positions_at
from oil.matching.wifi import _blend, _robust_z
from oil.motion.pdr import heading_at


def _scores(le: np.ndarray, xy: np.ndarray, truth: np.ndarray, near: Any) -> str:
    p = np.exp(le - le.max(axis=1, keepdims=True))
    p /= p.sum(axis=1, keepdims=True)
    mass = np.array([p[i, n].sum() for i, n in enumerate(near)])
    best = np.linalg.norm(xy[le.argmax(axis=1)] - truth, axis=1)
    return (
        f"log mass 3 m {np.log(np.maximum(mass, 1e-300)).mean():.2f}, best cell median "
        f"{np.median(best):.2f} mean {best.mean():.2f} p90 {np.percentile(best, 90):.2f}"
    )


def _test_scans(
    pairs: list[Any], fold: np.ndarray, k: int, window: float
) -> list[tuple[list[Any], np.ndarray, np.ndarray]]:
    """Per test walk: its scans inside the waypoints, their true positions and headings."""
    out = []
    for (ti, tr), g in zip(pairs, fold, strict=True):
        if g != k:
            continue
        t = np.array([s[2] for s in ti.scans])
        ok = (t >= tr.way_t[0]) & (t <= tr.way_t[-1])
        if ok.sum() >= 2:
            sc = [(s[0], s[1]) for s, keep in zip(ti.scans, ok, strict=True) if keep]
            h = heading_at(ti.steps, t[ok], window)
            out.append((sc, positions_at(t[ok], tr.way_t, tr.way_xy), h))
    return out


def _mixtures(
    cfg: MallConfig, variants: set[str], cells: Any, train: list[Any], sc: list[Any],
    heading: np.ndarray, scores: Any,
) -> None:  # fmt: skip
    """The mixture variants' lines (eighth round)."""
    grid = (0.0, 0.5, 1.0, 2.0, 4.0)
    runs = [("mixture", (0.0,), None), ("mixture_heading", grid, None)]
    runs += [(f"mixture_bw{b}", (0.0,), b) for b in (0.5, 0.75, 1.0)]
    runs += [(f"mixture_heading_bw{b}", grid, b) for b in (0.75, 1.0)]
    for name, hk, bw in runs:
        if name not in variants:
            continue
        t0 = time.perf_counter()
        m = fit_floor(cells, train, replace(
            cfg, wifi_mixture=True, wifi_mixture_headings=hk, wifi_mixture_bandwidth=bw,
        ))  # fmt: skip
        w = m.wifi
        le = w.scan_emission(w.batch(sc), heading=heading)
        print(f"  {name} (beta {w.beta:.2g}, eps {w.eps:.0e}, heading kappa {w.heading_kappa}, "
              f"{m.wifi.mixture.n_scans} survey scans, {time.perf_counter() - t0:.0f} s): "
              f"{scores(le)}", flush=True)  # fmt: skip
        if name == "mixture_heading" and "mixture_heading_oracle" in variants:
            dj = w.mixture_distance(w.batch(sc))
            for c in grid:
                z = _robust_z(w.mixture_loglik(dj, heading=heading, heading_kappa=c), w.eps)
                print(f"    heading kappa {c} (beta, eps as fitted): {scores(z)}", flush=True)


def _blends(
    cfg: MallConfig, variants: set[str], cells: Any, train: list[Any], sc: list[Any],
    heading: np.ndarray, scores: Any,
) -> None:  # fmt: skip
    """The blend variants' lines (ninth round)."""
    free = (0.0, 0.25, 0.5, 0.75, 1.0)
    runs = [("blend", None, cfg.wifi_blend_weights), ("blend_bw0.75", 0.75, cfg.wifi_blend_weights),
            ("blend_w0", None, (0.0,)), ("blend_free", None, free)]  # fmt: skip
    for name, bw, weights in runs:
        if name not in variants:
            continue
        t0 = time.perf_counter()
        c = replace(cfg, wifi_support=True, wifi_blend=True, wifi_mixture_bandwidth=bw,
                    wifi_blend_weights=weights)  # fmt: skip
        w = fit_floor(cells, train, c).wifi
        b = w.batch(sc)
        print(f"  {name} (w {w.blend}, scale {w.blend_scale}, beta {w.beta:.2g}, mixture "
              f"beta {w.mixture_beta}, eps {w.eps:.0e}, kappa {w.kappa}, alpha {w.alpha}, "
              f"{time.perf_counter() - t0:.0f} s): {scores(w.scan_emission(b, heading=heading))}",
              flush=True)  # fmt: skip
        if "blend_oracle" not in variants or w.mixture_beta is None:
            continue
        d = w.sq_distance(b)
        z_k, z_m = w.kernel_loglik(d), w.mixture_loglik(w.mixture_distance(b), w.mixture_beta)
        for wt in (0.0, 0.25, 0.5, 0.75, 1.0):
            print(f"    w {wt} (scale 1, the rest as fitted): "
                  f"{scores(_robust_z(_blend(z_k, z_m, wt, 1.0), w.eps))}", flush=True)  # fmt: skip


#: the twelfth round's variants: MallConfig overrides (on top of the support variance)
READINGS: dict[str, dict[str, Any]] = {
    "reading_times": {},
    "reading_times_bw1.0": {"bandwidth": 1.0},
    "reading_times_bw2.0": {"bandwidth": 2.0},
    "reading_times_age5": {"survey_max_age": 5.0},
    "reading_times_age12": {"survey_max_age": 12.0},
}


def _readings(
    cfg: MallConfig, variants: set[str], cells: Any, train: list[Any], sc: list[Any],
    scores: Any,
) -> None:  # fmt: skip
    """The reading-time variants' lines (twelfth round), each after its control: the same
    settings with every reading of a scan at the scan's median heard time."""
    for name, over in READINGS.items():
        if name not in variants:
            continue
        for rt in (False, True):
            c = replace(cfg, wifi_support=True, reading_times=rt, **over)
            w = fit_floor(cells, train, c).wifi
            label = name if rt else name.replace("reading_times", "wifi_support")
            print(f"  {label} (beta {w.beta:.2g}, eps {w.eps:.0e}, kappa {w.kappa}, "
                  f"alpha {w.alpha}): {scores(w.emission(w.sq_distance(w.batch(sc))))}",
                  flush=True)  # fmt: skip


def _offsets(m: Any, walks: list[tuple[list[Any], np.ndarray]]) -> str:
    """WiFi-only per-scan error without, with the self-estimated and the best offset."""
    e0, e1, best, deltas = [], [], [], []
    for sc, truth, _ in walks:
        b = m.wifi.batch(sc)
        d = m.wifi.sq_distance(b)
        x, mu = b.x.toarray(), m.wifi.mu_[d.argmin(axis=1)]
        heard = (x > 0) & (mu > 0)
        dl = float(np.median((mu - x)[heard])) if heard.any() else 0.0
        deltas.append(dl)

        def err(delta: float, sc: list[Any] = sc, truth: np.ndarray = truth) -> float:
            dd = m.wifi.sq_distance(m.wifi.batch([(s[0], s[1] + delta) for s in sc]))
            return float(np.linalg.norm(m.wifi.positions(dd) - truth, axis=1).mean())

        e0.append(err(0.0))
        e1.append(err(dl))
        best.append(min(err(float(v)) for v in np.arange(-8.0, 9.0, 2.0)))
    q = np.percentile(deltas, [10, 50, 90]).round(1).tolist()
    return (
        f"per-walk offset (10/50/90 %: {q} dB): WiFi-only mean {np.mean(e0):.2f} -> "
        f"{np.mean(e1):.2f} m; best offset per walk (a ceiling) {np.mean(best):.2f} m"
    )


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--floors", default="B1,F2")
    ap.add_argument("--fold", type=int, default=4)
    ap.add_argument("--cache", default=None)
    ap.add_argument("--variants", default="adaptive,support_prior,offset,wifi_support")
    a = ap.parse_args()
    variants = set(a.variants.split(","))
    from cli.match_mall import _network
    from oil.datasets import ilc_site

    site = ilc_site("site1")
    building, net = _network(site)
    cfg = MallConfig(wifi_support=False)  # the plain emission; the variant below adds it
    by_name = {f.name: f for f in building.floors}
    for f in a.floors.split(","):
        pairs = _load_walks(site, [f], None, a.cache, cfg)[f]
        fold = np.random.default_rng(cfg.seed).permutation(len(pairs)) % cfg.folds
        cells = floor_cells(net, by_name[f], cfg)
        walks = _test_scans(pairs, fold, a.fold, cfg.heading_window)
        sc = [s for w, _, _ in walks for s in w]
        truth = np.concatenate([t for _, t, _ in walks])
        heading = np.concatenate([h for _, _, h in walks])
        near = cKDTree(cells.xy).query_ball_point(truth, 3.0)
        train = [p for p, g in zip(pairs, fold, strict=True) if g != a.fold]
        print(f"{f}, fold {a.fold}: {len(walks)} walks, {len(sc)} scans")

        def scores(
            le: np.ndarray, xy: np.ndarray = cells.xy, truth: np.ndarray = truth, near: Any = near
        ) -> str:
            return _scores(le, xy, truth, near)

        if any(v.startswith("mixture") for v in variants):
            _mixtures(cfg, variants, cells, train, sc, heading, scores)
        if any(v.startswith("blend") for v in variants):
            _blends(cfg, variants, cells, train, sc, heading, scores)
        if any(v.startswith("reading_times") for v in variants):
            _readings(cfg, variants, cells, train, sc, scores)
            if not variants & {"adaptive", "support_prior", "offset", "wifi_support"}:
                continue
        for ak in (None, 3, 5, 10) if "adaptive" in variants else (None,):
            m = fit_floor(cells, train, replace(cfg, adaptive_k=ak))
            d = m.wifi.sq_distance(m.wifi.batch(sc))
            print(f"  adaptive_k {ak}: {_scores(m.wifi.emission(d), cells.xy, truth, near)}")
            if ak is None:
                base, le0 = m, m.wifi.emission(d)
        print(f"  (beta {base.wifi.beta:.2g}, eps {base.wifi.eps:.0e})")
        priors = ((1.0, 0.5), (1.0, 2.0), (2.0, 1.0)) if "support_prior" in variants else ()
        for gamma, tau in priors:
            le = le0 + gamma * np.log(np.minimum(base.fingerprints.weight / tau, 1.0) + 1e-3)
            print(f"  support prior gamma {gamma} tau {tau}: "
                  f"{_scores(le, cells.xy, truth, near)}")  # fmt: skip
        if "offset" in variants:
            print(f"  {_offsets(base, walks)}", flush=True)
        _supports(cfg, variants, cells, train, sc, scores)
        _ap_noise(cfg, variants, cells, train, sc, scores)


def _supports(
    cfg: MallConfig, variants: set[str], cells: Any, train: list[Any], sc: list[Any],
    scores: Any,
) -> None:  # fmt: skip
    """The support-variance variants' lines (seventh and tenth rounds)."""
    for name, joint in (("wifi_support", False), ("wifi_support_joint_eps", True)):
        if name not in variants:
            continue
        c = replace(cfg, wifi_support=True, wifi_support_joint_eps=joint)
        m = fit_floor(cells, train, c).wifi
        d = m.sq_distance(m.batch(sc))
        print(f"  {name} (beta {m.beta:.2g}, eps {m.eps:.0e}, kappa {m.kappa}, "
              f"alpha {m.alpha}): {scores(m.emission(d))}", flush=True)  # fmt: skip


#: the per-access-point noise variants: MallConfig overrides (with the support variance)
AP_NOISE: dict[str, dict[str, Any]] = {
    "ap_noise": {"wifi_ap_noise": "ap"},
    "ap_noise_level": {"wifi_ap_noise": "ap_level"},
    "ap_noise_drop": {"wifi_ap_noise": "ap", "wifi_ap_noise_drop": 1.0},
}


def _ap_noise(
    cfg: MallConfig, variants: set[str], cells: Any, train: list[Any], sc: list[Any], scores: Any
) -> None:
    """The per-access-point noise variants' lines."""
    for name, over in AP_NOISE.items():
        if name not in variants:
            continue
        t0 = time.perf_counter()
        m = fit_floor(cells, train, replace(cfg, wifi_support=True, **over)).wifi
        n = m.noise
        desc = "none kept" if n is None else (
            f"{len(n.weight)} APs, weight 10/50/90 % "
            f"{np.percentile(n.weight, [10, 50, 90]).round(2).tolist()}, "
            f"{int(np.sum(n.weight == 0))} left out, level {[round(v, 2) for v in n.level]}"
        )  # fmt: skip
        print(f"  {name} (beta {m.beta:.2g}, eps {m.eps:.0e}, kappa {m.kappa}, alpha {m.alpha}; "
              f"{desc}; {time.perf_counter() - t0:.0f} s): {scores(m.scan_emission(m.batch(sc)))}",
              flush=True)  # fmt: skip


if __name__ == "__main__":
    main()
