"""``oil match run LOG`` on a mall trace: train on the site's other walks, decode one walk,
write its trajectory as GeoJSON and draw it on the floor plan.

The output trajectory follows issue 13 §3: rows of (time, x, y, floor, space, probability)
at ``hz`` (3 Hz by default), the smoothed estimate, where *probability* is the posterior mass
near the estimate; the GeoJSON holds one LineString of the smoothed path, one of the online
(causal) path, and one Point per row.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import replace
from pathlib import Path
from typing import Any

import numpy as np
from scipy.spatial import cKDTree

from oil.eval.mall import (
    FloorModel,
    MallConfig,
    TrackEstimate,
    fit_floor,
    floor_cells,
    identify_floor,
    trace_input,
    track,
    waypoint_errors,
)
from oil.eval.mall_data import MallTrace, iter_mall_traces, load_mall_trace, mall_floors
from oil.files import write_figure
from oil.fingerprint.cells import positions_at
from oil.floorplan.model import Building
from oil.motion.pdr import fit_pdr
from oil.routes.network import RouteNetwork


def train_site(
    site_dir: str | Path,
    building: Building,
    net: RouteNetwork,
    cfg: MallConfig,
    *,
    exclude: set[str] | None = None,
    limit: int | None = None,
    cache_dir: str | Path | None = None,
    progress: Callable[[str], None] | None = None,
) -> tuple[list[FloorModel], MallConfig]:
    """Every floor's model from the site's walks except ``exclude`` (trace names), and the
    configuration with the PDR stride and heading offset fitted to them.

    Parameters
    ----------
    site_dir : str or Path
        The site's folder (``<floor>/traces/``).
    building, net : Building, RouteNetwork
        The site's floor plan and route network.
    cfg : MallConfig
        The settings.
    exclude : set of str, optional
        Trace names left out (the walk to decode).
    limit : int, optional
        At most this many traces per floor.
    cache_dir : str or Path, optional
        Parsed traces' cache.
    progress : callable, optional
        Called with a line per floor.

    Returns
    -------
    models : list of FloorModel
        One per floor with traces.
    cfg : MallConfig
        ``cfg`` with the fitted PDR parameters.

    Examples
    --------
    >>> from oil.datasets import ilc_site  # needs the ILC mall traces
    >>> models, cfg = train_site(ilc_site("site1"), building, net, MallConfig())  # doctest: +SKIP
    """
    exclude = exclude or set()
    pairs = {}
    for f in mall_floors(site_dir):
        trs = [t for t in iter_mall_traces(site_dir, f, limit, cache_dir) if t.name not in exclude]
        pairs[f] = [(trace_input(t, cfg), t) for t in trs]
        if progress:
            progress(f"{f}: {len(trs)} training walks")
    flat = [p for v in pairs.values() for p in v]
    pdr = fit_pdr([ti.steps for ti, _ in flat], [(t.way_t, t.way_xy) for _, t in flat], cfg.pdr)
    cfg = replace(cfg, pdr=pdr)
    by_name = {fl.name: fl for fl in building.floors}
    models = [fit_floor(floor_cells(net, by_name[f], cfg), pairs[f], cfg) for f in pairs]
    return models, cfg


def trajectory_rows(est: TrackEstimate, model: FloorModel, hz: float = 3.0) -> list[dict[str, Any]]:
    """The smoothed trajectory resampled at ``hz``: time, x, y, floor, space, probability.

    Parameters
    ----------
    est : TrackEstimate
        The decoded walk.
    model : FloorModel
        Its floor's model (``cells.xy`` and ``cells.space`` name each row's space).
    hz : float
        Rows per second.

    Returns
    -------
    list of dict
        One row per sample; ``probability`` is the posterior mass near the estimate.

    Examples
    --------
    >>> from types import SimpleNamespace
    >>> from oil.eval.mall import TrackEstimate
    >>> t, zeros = np.array([1.0, 2.0, 3.0, 4.0]), np.zeros(4)  # east at 1 m/s
    >>> est = TrackEstimate("F1", t, np.c_[t, zeros], np.c_[t, zeros + 1.0], np.array([2.0]),
    ...                     np.array([[2.0, 0.0]]), np.zeros(4, int), t - 0.5, np.c_[t, zeros],
    ...                     np.array([0.5, 0.6, 0.7, 0.8]), first_fix=1)
    >>> cells = SimpleNamespace(xy=np.array([[1.0, 0.0], [4.0, 0.0]]),
    ...                         space=np.array(["F1/a", "F1/b"], dtype=object))
    >>> rows = trajectory_rows(est, SimpleNamespace(cells=cells), hz=1.0)
    >>> [(r["t"], r["space"], r["probability"]) for r in rows]
    [(1.0, 'F1/a', 0.5), (2.0, 'F1/a', 0.6), (3.0, 'F1/b', 0.7), (4.0, 'F1/b', 0.8)]
    """
    t = np.arange(est.t[0], est.t[-1] + 1e-9, 1.0 / hz)
    xy = positions_at(t, est.t, est.smoothed)
    prob = np.interp(t, est.t, est.mass)
    near = cKDTree(model.cells.xy).query(xy)[1]
    space = model.cells.space[near]
    return [
        {
            "t": round(float(a), 3),
            "x": round(float(p[0]), 3),
            "y": round(float(p[1]), 3),
            "floor": est.floor,
            "space": str(s),
            "probability": round(float(q), 4),
        }
        for a, p, s, q in zip(t, xy, space, prob, strict=True)
    ]


def trajectory_geojson(
    est: TrackEstimate, rows: list[dict[str, Any]], errors: dict[str, np.ndarray] | None
) -> dict[str, Any]:
    """A FeatureCollection in the floor's metric frame (x east, y north, metres).

    Parameters
    ----------
    est : TrackEstimate
        The decoded walk (its smoothed and online paths).
    rows : list of dict
        :func:`trajectory_rows`, one Point each.
    errors : dict of str to array, optional
        Waypoint errors by estimator, kept in the collection's properties.

    Returns
    -------
    dict
        The GeoJSON FeatureCollection.

    Examples
    --------
    >>> from types import SimpleNamespace
    >>> from oil.eval.mall import TrackEstimate
    >>> t, zeros = np.array([1.0, 2.0, 3.0, 4.0]), np.zeros(4)  # east at 1 m/s
    >>> est = TrackEstimate("F1", t, np.c_[t, zeros], np.c_[t, zeros + 1.0], np.array([2.0]),
    ...                     np.array([[2.0, 0.0]]), np.zeros(4, int), t - 0.5, np.c_[t, zeros],
    ...                     np.array([0.5, 0.6, 0.7, 0.8]), first_fix=1)
    >>> cells = SimpleNamespace(xy=np.array([[1.0, 0.0], [4.0, 0.0]]),
    ...                         space=np.array(["F1/a", "F1/b"], dtype=object))
    >>> rows = trajectory_rows(est, SimpleNamespace(cells=cells), hz=1.0)
    >>> gj = trajectory_geojson(est, rows, {"fused": np.array([1.0, 2.0])})
    >>> [f["properties"]["feature_type"] for f in gj["features"]][:3], len(gj["features"])
    (['smoothed', 'online', 'estimate'], 6)
    >>> gj["properties"]["waypoint_errors_m"]
    {'fused': [1.0, 2.0]}
    """

    def line(xy: np.ndarray, kind: str) -> dict[str, Any]:
        return {
            "type": "Feature",
            "geometry": {"type": "LineString", "coordinates": np.round(xy, 3).tolist()},
            "properties": {"feature_type": kind, "floor": est.floor},
        }

    feats = [line(est.smoothed, "smoothed"), line(est.online, "online")]
    feats += [
        {
            "type": "Feature",
            "geometry": {"type": "Point", "coordinates": [r["x"], r["y"]]},
            "properties": {"feature_type": "estimate", **r},
        }
        for r in rows
    ]
    props: dict[str, Any] = {"floor": est.floor, "frame": "floor metres (x east, y north)"}
    if errors:
        props["waypoint_errors_m"] = {k: np.round(v, 3).tolist() for k, v in errors.items()}
    return {"type": "FeatureCollection", "features": feats, "properties": props}


def plot_track(
    net: RouteNetwork,
    floor: Any,
    est: TrackEstimate,
    trace: MallTrace | None,
    path: str | Path,
) -> None:
    """The floor plan with the smoothed and online estimates, the WiFi-only scan positions
    and (if known) the ground-truth waypoints.

    Parameters
    ----------
    net : RouteNetwork
        The route network (drawn under the estimates).
    floor : Floor
        The floor to draw.
    est : TrackEstimate
        The decoded walk.
    trace : MallTrace or None
        The trace, for its waypoints.
    path : str or Path
        The image file written.

    Examples
    --------
    >>> import tempfile
    >>> from oil.floorplan.model import Building
    >>> from oil.routes.build import build_route_network
    >>> from types import SimpleNamespace
    >>> from oil.eval.mall import TrackEstimate
    >>> t, zeros = np.array([1.0, 2.0, 3.0, 4.0]), np.zeros(4)  # east at 1 m/s
    >>> est = TrackEstimate("F1", t, np.c_[t, zeros], np.c_[t, zeros + 1.0], np.array([2.0]),
    ...                     np.array([[2.0, 0.0]]), np.zeros(4, int), t - 0.5, np.c_[t, zeros],
    ...                     np.array([0.5, 0.6, 0.7, 0.8]), first_fix=1)
    >>> b = Building.example()
    >>> png = Path(tempfile.mkdtemp()) / "track.png"
    >>> plot_track(build_route_network(b), b.floors[0], est, None, png)
    >>> png.stat().st_size > 0
    True
    """
    import matplotlib.pyplot as plt

    from oil.routes.plot import plot_floor

    fig = plot_floor(net, floor)
    ax = fig.axes[0]
    ax.plot(*est.smoothed.T, "-", color="#0d47a1", lw=1.6, zorder=8, label="WiFi + motion")
    ax.plot(*est.online.T, ":", color="#00838f", lw=1.0, zorder=8, label="online")
    if len(est.wifi_xy):
        ax.scatter(
            est.wifi_xy[:, 0], est.wifi_xy[:, 1], s=10, c="#ef6c00", zorder=8, label="WiFi only"
        )
    if trace is not None and len(trace.way_xy):
        ax.plot(*trace.way_xy.T, "-o", color="black", ms=3, lw=0.8, zorder=9, label="truth")
        pad = 15.0
        lo = np.minimum(trace.way_xy.min(0), est.smoothed.min(0)) - pad
        hi = np.maximum(trace.way_xy.max(0), est.smoothed.max(0)) + pad
        ax.set_xlim(lo[0], hi[0])
        ax.set_ylim(lo[1], hi[1])
    ax.legend(loc="lower left", fontsize=7, frameon=True)
    try:
        write_figure(fig, path, dpi=120)
    finally:
        plt.close(fig)


def run_trace(
    trace_path: str | Path,
    models: list[FloorModel],
    cfg: MallConfig,
) -> tuple[TrackEstimate, MallTrace, dict[str, np.ndarray] | None, FloorModel]:
    """Decode one trace file: the floor from its WiFi, then the track on that floor.

    Parameters
    ----------
    trace_path : str or Path
        The trace file.
    models : list of FloorModel
        Every floor's model (:func:`train_site`).
    cfg : MallConfig
        The fitted settings.

    Returns
    -------
    est : TrackEstimate
        The decoded walk.
    trace : MallTrace
        The parsed trace.
    errors : dict of str to array or None
        Waypoint errors (None without waypoints or on a wrongly identified floor).
    model : FloorModel
        The identified floor's model.

    Examples
    --------
    >>> est, tr, errors, model = run_trace("walk.txt.gz", models, cfg)  # doctest: +SKIP
    """
    tr = load_mall_trace(trace_path)
    ti = trace_input(tr, cfg)
    dists: list[np.ndarray] = []
    g = identify_floor(models, ti, dists, dedup=cfg.dedup)
    model = models[g]
    est = track(model, ti, cfg, dists[g] if dists[g].size else None)
    errs = waypoint_errors(est, tr) if len(tr.way_t) >= 1 and est.floor == tr.floor else None
    return est, tr, errs, model
