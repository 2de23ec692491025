"""``oil match run LOG`` for a phone's sensor log, and ``oil match simulate`` to make one.

A sensor log is the CSV of :mod:`oil.motion.sensor_log` (first line ``# oil-sensor-log v1``,
what ``oil sim imu`` and ``oil match simulate`` write and ``OilDevice.track`` consumes). It
is labelled by a CRF motion labeller (``oil motion train``), segmented into unit motions
(§8.2.6) and matched online on a building's route network (thesis ch. 8): from a file
(a network GeoJSON as ``oil routes build --geojson`` writes, or any building file
``oil routes build`` reads, which also gives the floor plan), or from the service through
the SDK's device cache (offline once cached). Out: a GeoJSON trajectory (3 Hz points:
time, x, y, floor, space, probability; one line per stay on a floor; the causal online
estimate per motion) and a PNG on the floor plan.
"""

from __future__ import annotations

import json
import time
from collections import Counter
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import click
import numpy as np

from cli.options import json_text, write_output, write_png
from oil.motion.sensor_log import CSV_MAGIC


def is_sensor_log(path: Path) -> bool:
    """True if ``path`` starts like an OIL sensor log CSV."""
    try:
        with path.open("rb") as f:
            return f.readline().decode("utf-8", "replace").strip() == CSV_MAGIC
    except OSError:
        return False


@dataclass(frozen=True)
class Network:
    """A route network, the floors' plans when known (name -> Floor) and where it came from."""

    net: Any
    floors: dict[str, Any]
    source: str


def _from_file(path: Path) -> Network:
    from cli.routes import load_building
    from oil.routes.build import build_route_network
    from oil.routes.network import RouteNetwork

    if path.is_file() and path.suffix.lower() in (".json", ".geojson"):
        doc = json.loads(path.read_text())
        feats = doc.get("features", []) if isinstance(doc, dict) else []
        kinds = {(f.get("properties") or {}).get("feature_type") for f in feats}
        if "node" in kinds and "edge" in kinds:  # a route network, not a floor plan
            return Network(RouteNetwork.from_geojson(doc), {}, f"network {path}")
    loaded = load_building(path, units="auto")
    building = getattr(loaded, "building", loaded)  # a file read gives an ImportResult
    net = build_route_network(building)
    return Network(net, {f.name: f for f in building.floors}, f"building {path}")


def load_network(
    routes: Path | None,
    building: str | None,
    *,
    server: str,
    token: str | None,
    device_cache: Path | None,
) -> Network:
    """The route network from ``routes`` (a file) or ``building`` (the service, through
    the SDK's device cache)."""
    if (routes is None) == (building is None):
        raise click.UsageError("a sensor log needs either --routes FILE or --building NAME")
    if routes is not None:
        return _from_file(routes)
    from client import OilClient, OilDevice, OilError
    from client._device import default_cache_dir

    assert building is not None
    cache = device_cache or default_cache_dir(server)
    try:
        oil = OilClient(base_url=server, token=token or "")
    except ValueError as exc:
        raise click.UsageError(f"{exc} (--server, --token)") from None
    device = OilDevice(oil, cache=cache)
    try:
        net = device.routes(building)
    except OilError as exc:  # unreachable, unknown building, bad token: one line, exit 1
        raise click.ClickException(
            f"cannot get the route network of {building!r} from {server}: {exc}"
        ) from None
    finally:
        device.close()
    return Network(net, {}, f"service {server}, building {building} (cache {cache})")


def _motions(log: Any, labeller_path: Path) -> tuple[list[Any], np.ndarray]:
    """Per-frame CRF labels of ``log`` and its unit motions."""
    from oil.motion.labeller import MotionLabeller
    from oil.motion.segmentation import segment

    labeller = MotionLabeller.load(labeller_path)
    table = labeller.features(log)
    labels = labeller.predict_table(table)
    return segment(labels, table.frame_t - log.t0), labels


def _geojson(traj: Any, online: list[Any]) -> dict[str, Any]:
    """The trajectory's lines per floor, its 3 Hz points and the online estimates."""
    doc = traj.to_geojson()
    for f in doc["features"]:
        f["properties"]["feature_type"] = "trajectory"
    for t, x, y, fl, sp, p in traj.rows():
        props = {"feature_type": "estimate", "t": round(t, 3), "floor": fl, "space": sp}
        props["probability"] = None if not np.isfinite(p) else round(p, 5)
        doc["features"].append(_point(x, y, props))
    for e in online:
        props = {"feature_type": "online", "t": round(e.t, 3), "floor": e.floor, "space": e.space}
        props["probability"] = round(e.probability, 5)
        doc["features"].append(_point(e.x, e.y, props))
    doc["properties"] = {"frame": "building metres (x east, y north)", "hz": 3.0}
    return doc


def _point(x: float, y: float, props: dict[str, Any]) -> dict[str, Any]:
    return {
        "type": "Feature",
        "geometry": {"type": "Point", "coordinates": [round(x, 3), round(y, 3)]},
        "properties": props,
    }


def plot(nw: Network, traj: Any, truth: dict[str, Any] | None, path: Path) -> None:
    """One panel per floor visited: the plan (or the network), the trajectory, the truth."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    from oil.routes.plot import plot_floor

    floors = list(dict.fromkeys(traj.floor.tolist())) or [str(nw.net.floor[0])]
    fig, axes = plt.subplots(1, len(floors), figsize=(6 * len(floors), 5), squeeze=False)
    for ax, fl in zip(axes[0], floors, strict=True):
        if fl in nw.floors:
            plot_floor(nw.net, nw.floors[fl], ax=ax)
        else:
            on = np.asarray(nw.net.floor == fl)
            e = nw.net.edges[on[nw.net.edges[:, 0]] & on[nw.net.edges[:, 1]]]
            for a, b in e.tolist():
                ax.plot(*nw.net.xy[[a, b]].T, color="#bbbbbb", lw=0.8, zorder=1)
            ax.set_aspect("equal")
            ax.set_axis_off()
        sel = traj.floor == fl
        xy = np.column_stack([traj.x, traj.y])
        masked = np.where(sel[:, None], xy, np.nan)
        ax.plot(*masked.T, "-", color="#0d47a1", lw=1.6, zorder=8, label="matched (3 Hz)")
        if truth is not None:
            tl = np.asarray(truth["floor"]) == fl
            txy = np.where(tl[:, None], np.asarray(truth["xy"]), np.nan)
            ax.plot(*txy.T, "--", color="black", lw=0.9, zorder=9, label="truth")
        ax.set_title(f"floor {fl}", fontsize=9)
        ax.legend(loc="lower left", fontsize=7)
    fig.tight_layout()
    write_png(path, fig, dpi=110)


def _errors(traj: Any, truth: dict[str, Any]) -> dict[str, Any]:
    """3-D error of the 3 Hz trajectory against a truth file (3.5 m a floor, §8.4.2)."""
    t = np.asarray(truth["t"], float)
    xy = np.asarray(truth["xy"], float)
    lv = np.asarray(truth["level"], float)
    tx, ty = np.interp(traj.t, t, xy[:, 0]), np.interp(traj.t, t, xy[:, 1])
    tl = np.interp(traj.t, t, lv)
    err = np.sqrt((traj.x - tx) ** 2 + (traj.y - ty) ** 2 + (3.5 * (traj.level - tl)) ** 2)
    half = err[traj.t >= traj.t[-1] / 2] if len(err) else err
    return {
        "median_error_m": round(float(np.median(err)), 2),
        "mean_error_m": round(float(np.mean(err)), 2),
        "median_error_second_half_m": round(float(np.median(half)), 2),
        "final_error_m": round(float(err[-1]), 2),
    }


def run_sensor_log(
    log_path: Path,
    nw: Network,
    *,
    labeller: Path,
    floor: str | None,
    out_dir: Path,
    state_cache: Path | None,
    truth_path: Path | None,
) -> dict[str, Any]:
    """Label, segment and match one sensor log; write ``<log>.geojson`` and ``<log>.png``;
    return the summary."""
    from oil.matching.states import cached_state_graph
    from oil.matching.tracker import OnlineTracker
    from oil.motion.sensor_log import read_csv

    t0 = time.perf_counter()
    log = read_csv(log_path)
    motions, labels = _motions(log, labeller)
    t1 = time.perf_counter()
    graph = cached_state_graph(nw.net, state_cache)
    t2 = time.perf_counter()
    tracker = OnlineTracker(graph)
    if floor is not None:
        tracker.reset(tracker.model.prior(floor=floor))
    online = [tracker.update(m) for m in motions]
    online.append(tracker.flush())
    t3 = time.perf_counter()
    traj = tracker.trajectory(3.0, t_end=log.duration)
    t4 = time.perf_counter()
    out_dir.mkdir(parents=True, exist_ok=True)
    stem = log_path.name.removesuffix(".csv")
    gj, png = out_dir / f"{stem}.geojson", out_dir / f"{stem}.png"
    write_output(gj, json_text(_geojson(traj, online)))
    truth = json.loads(truth_path.read_text()) if truth_path is not None else None
    plot(nw, traj, truth, png)
    last = tracker.current
    summary: dict[str, Any] = {
        "log": str(log_path),
        "network": nw.source,
        "duration_s": round(log.duration, 2),
        "sensors": list(log.present),
        "frames": len(labels),
        "labels": dict(Counter(str(x) for x in labels).most_common()),
        "motions": len(motions),
        "observations": tracker.n_steps,
        "states": graph.n_states,
        "moves": graph.n_moves,
        "recoveries": tracker.recoveries_,
        "floors": list(dict.fromkeys(traj.floor.tolist())),
        "rows_3hz": len(traj),
        "mean_probability": round(float(np.nanmean(traj.probability)), 4) if len(traj) else None,
        "final": {
            "floor": last.floor,
            "space": last.space,
            "x": round(last.x, 2),
            "y": round(last.y, 2),
            "probability": round(last.probability, 4),
        },
        "label_s": round(t1 - t0, 3),
        "state_graph_s": round(t2 - t1, 3),
        "match_s": round(t3 - t2, 3),
        "per_motion_ms": round(1e3 * (t3 - t2) / max(len(motions), 1), 3),
        "smooth_s": round(t4 - t3, 3),
        "geojson": str(gj),
        "png": str(png),
    }
    if truth is not None and len(traj):
        summary["truth"] = _errors(traj, truth)
    return summary


def simulate_log(building: Path, out: Path, *, seed: int, duration_s: float) -> dict[str, Any]:
    """One simulated walk on ``building``'s route network through the IMU simulator:
    writes the sensor log ``out`` and its truth ``<out>.truth.json`` (t, xy, level, floor)."""
    from oil.eval.matching_sim import SimConfig, simulate_walks
    from oil.motion.sensor_log import write_csv
    from oil.sim.imu import Segment, simulate

    nw = _from_file(building)
    walk = simulate_walks(nw.net, 1, seed=seed, cfg=SimConfig(duration_s=duration_s))[0]
    rec = simulate([Segment(lab, dur, dict(p)) for lab, dur, p in walk.segments], seed=seed)
    out.parent.mkdir(parents=True, exist_ok=True)
    write_csv(rec.log, out)
    level_floor = dict(zip(nw.net.level.tolist(), nw.net.floor.tolist(), strict=False))
    truth = {
        "t": np.round(walk.truth_t, 3).tolist(),
        "xy": np.round(walk.truth_xy, 3).tolist(),
        "level": walk.truth_level.tolist(),
        "floor": [level_floor.get(int(v), "") for v in walk.truth_level.tolist()],
        "start_floor": walk.start_floor,
    }
    truth_path = out.with_name(out.name.removesuffix(".csv") + ".truth.json")
    write_output(truth_path, json_text(truth))
    return {"log": str(out), "truth": str(truth_path), "duration_s": round(rec.log.duration, 1),
            "start_floor": walk.start_floor, "vertical": walk.vertical}  # fmt: skip
