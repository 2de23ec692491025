"""The mall parts of ``oil match``: ``eval --data mall`` and ``run LOG`` (a mall trace)."""

from __future__ import annotations

import sys
import time
from collections.abc import Sequence
from dataclasses import fields, replace
from pathlib import Path
from typing import Any

import click

from cli.options import json_text, write_json, write_output, write_png
from oil.datasets import ilc_site


def _network(site: Path) -> tuple[Any, Any]:
    from oil.floorplan.mall import load_mall_site
    from oil.routes.build import build_route_network

    try:
        building = load_mall_site(site).building
    except (OSError, ValueError) as exc:  # no data here: one line, not a traceback
        raise click.ClickException(f"cannot read the mall site {site}: {exc} (--site)") from None
    return building, build_route_network(building)


def mall_config(options: Sequence[str]) -> Any:
    """The :class:`~oil.eval.mall.MallConfig` of the defaults with ``KEY=VALUE`` overrides
    (``--mall-option``): a bool (true/false), int, float, str or comma-separated tuple
    field, ``none`` for an optional one; a bad key or value is a usage error naming it."""
    from oil.eval.mall import MallConfig

    types = {f.name: str(f.type) for f in fields(MallConfig)}
    over: dict[str, Any] = {}
    for opt in options:
        key, sep, value = opt.partition("=")
        key = key.strip().replace("-", "_")
        if not sep or key not in types:
            raise click.BadParameter(f"{opt!r}: expected KEY=VALUE with KEY a MallConfig field",
                                     param_hint="--mall-option")  # fmt: skip
        try:
            over[key] = _parse_field(types[key], value.strip())
        except ValueError as exc:
            raise click.BadParameter(f"{key}: {exc}", param_hint="--mall-option") from None
    return replace(MallConfig(), **over)


def _parse_field(kind: str, value: str) -> Any:
    """``value`` as a MallConfig field of the annotation ``kind``."""
    if kind.endswith(" | None"):
        if value.lower() == "none":
            return None
        kind = kind.removesuffix(" | None")
    if kind == "bool":
        if value.lower() not in ("true", "false", "1", "0", "on", "off"):
            raise ValueError(f"{value!r} is not a boolean (true/false)")
        return value.lower() in ("true", "1", "on")
    scalar = {"int": int, "float": float, "str": str}
    if kind in scalar:
        return scalar[kind](value)
    if kind.startswith("tuple[") and kind.endswith("]"):
        item = kind[6:-1].split(",")[0].strip()
        if item in scalar:
            return tuple(scalar[item](v) for v in value.split(",") if v.strip())
    raise ValueError(f"a {kind} cannot be set from the command line")


def _plot_errors(report: dict[str, Any], errors: dict[str, Any], png_dir: Path) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    import numpy as np

    fig, ax = plt.subplots(figsize=(5.5, 3.6))
    for key, label in (
        ("fused", "WiFi + motion (smoothed)"),
        ("fused_online", "WiFi + motion (online)"),
        ("wifi", "WiFi only"),
    ):
        e = np.sort(np.asarray(errors[key]))
        e = e[np.isfinite(e)]
        ax.plot(e, np.arange(1, len(e) + 1) / len(e), label=f"{label}: median {np.median(e):.2f} m")
    ax.set_xlim(0, 20)
    ax.set_xlabel("error at waypoints (m)")
    ax.set_ylabel("share of waypoints")
    ax.grid(alpha=0.3)
    ax.legend(fontsize=7, loc="lower right")
    ax.set_title(f"mall, {report['n_traces']} traces, five folds per floor", fontsize=9)
    fig.tight_layout()
    write_png(png_dir / "mall_error_cdf.png", fig, dpi=120)


def mall_eval(
    *,
    site: Path | None,
    floors: str | None,
    limit: int | None,
    json_out: Path | None,
    png_dir: Path | None,
    cache_dir: Path | None,
    quiet: bool,
    folds: list[int] | None = None,
    options: Sequence[str] = (),
) -> dict[str, Any]:
    """Evaluation 5(b): the mall traces, WiFi and motion, five folds per floor
    (``options``: ``KEY=VALUE`` overrides of :class:`~oil.eval.mall.MallConfig`)."""
    from tqdm import tqdm

    from oil.eval.mall import evaluate_mall

    cfg = mall_config(options)
    t0 = time.perf_counter()
    site = site or ilc_site("site1")
    building, net = _network(site)
    bar = tqdm(total=0, unit="trace", file=sys.stderr, disable=quiet, desc="mall")
    errors: dict[str, Any] = {}

    def on_total(n: int) -> None:
        bar.total = n
        bar.refresh()

    report = evaluate_mall(
        site,
        building,
        net,
        cfg=cfg,
        floors=floors.split(",") if floors else None,
        limit=limit,
        cache_dir=cache_dir,
        run_folds=folds,
        progress=bar.update,
        on_total=on_total,
        errors_out=errors,
    )
    bar.close()
    report["wall_s"] = round(time.perf_counter() - t0, 1)
    w = report["wifi_only"]
    click.echo(
        f"mall: {report['n_traces']} traces, {report['n_waypoints']} waypoints\n"
        f"  WiFi + motion: mean {report['mean_error_m']} m, median {report['median_error_m']} m,"
        f" p90 {report['p90_error_m']} m, online mean {report['online_mean_error_m']} m\n"
        f"  WiFi only:     mean {w['mean_error_m']} m, median {w['median_error_m']} m,"
        f" p90 {w['p90_error_m']} m, online mean {w['online_mean_error_m']} m\n"
        f"  floor per trace {report['floor_hit_trace']}, {report['wall_s']} s"
    )
    write_json(json_out, report)
    if png_dir is not None:
        png_dir.mkdir(parents=True, exist_ok=True)
        _plot_errors(report, errors, png_dir)
        click.echo(f"wrote {png_dir / 'mall_error_cdf.png'}")
    return report


@click.command("run")
@click.argument("log", type=click.Path(exists=True, dir_okay=False, path_type=Path))
@click.option(
    "--site",
    type=click.Path(file_okay=False, path_type=Path),
    default=None,
    help="Mall site folder (default: $OIL_DATA_DIR/ilc/site1).",
)
@click.option("--out", "out_dir", type=click.Path(path_type=Path), default=Path("."),
              show_default=True, help="Folder for <trace>.geojson and <trace>.png.")  # fmt: skip
@click.option("--train-limit", type=int, default=None, help="Training walks per floor.")
@click.option("--cache", "cache_dir", type=click.Path(path_type=Path), default=None,
              help="Cache of parsed traces (.npz), e.g. /tmp/oil-mall-cache.")  # fmt: skip
@click.option("--json", "json_out", type=click.Path(path_type=Path), default=None,
              help="Write the summary (floor, waypoint errors, outputs) as JSON here.")  # fmt: skip
def run(
    log: Path,
    site: Path | None,
    out_dir: Path,
    train_limit: int | None,
    cache_dir: Path | None,
    json_out: Path | None = None,
) -> None:
    """Decode one mall trace LOG (an ILC ``.txt[.gz]``): fingerprints and PDR learned from
    the site's other walks, then a GeoJSON trajectory and a PNG on the floor plan."""
    from oil.eval.mall import MallConfig
    from oil.eval.mall_data import load_mall_trace
    from oil.eval.mall_run import (
        plot_track,
        run_trace,
        train_site,
        trajectory_geojson,
        trajectory_rows,
    )

    try:  # before the site is read: a file that is no trace is a one-line error
        name = load_mall_trace(log).name
    except (OSError, ValueError) as exc:
        raise click.ClickException(
            f"{log} is neither a sensor log (CSV) nor a mall trace: {exc}"
        ) from None
    site = site or ilc_site("site1")
    building, net = _network(site)
    models, cfg = train_site(
        site, building, net, MallConfig(), exclude={name}, limit=train_limit, cache_dir=cache_dir,
        progress=click.echo,
    )  # fmt: skip
    est, tr, errs, model = run_trace(log, models, cfg)
    rows = trajectory_rows(est, model)
    out_dir.mkdir(parents=True, exist_ok=True)
    gj = out_dir / f"{name}.geojson"
    write_output(gj, json_text(trajectory_geojson(est, rows, errs)))
    floor = next(f for f in building.floors if f.name == est.floor)
    png = out_dir / f"{name}.png"
    plot_track(net, floor, est, tr if est.floor == tr.floor else None, png)
    click.echo(f"{name}: floor {est.floor} (truth {tr.floor}), {len(rows)} points at 3 Hz")
    summary = trace_summary(name, est.floor, tr.floor, len(rows), errs, gj, png)
    for k, e in summary["waypoint_errors"].items():
        click.echo(f"  {k}: mean {e['mean_m']:.2f} m at {e['waypoints']} waypoints")
    write_json(json_out, summary)
    click.echo(f"wrote {gj} and {png}")


def trace_summary(
    name: str,
    floor: str,
    truth_floor: str,
    points: int,
    errors: dict[str, Any] | None,
    geojson: Path,
    png: Path,
) -> dict[str, Any]:
    """What ``oil match run`` on a mall trace prints, as a JSON document: the floor and
    the truth's, the 3 Hz point count, per estimator the waypoint errors (m)."""
    import numpy as np

    per = {
        k: {
            "waypoints": len(errors[k]),
            "mean_m": round(float(np.mean(errors[k])), 3),
            "median_m": round(float(np.median(errors[k])), 3),
            "p90_m": round(float(np.percentile(errors[k], 90)), 3),
        }
        for k in ("fused", "fused_online", "wifi")
        if errors and len(errors.get(k, ())) > 0
    }
    return {
        "trace": name,
        "floor": floor,
        "truth_floor": truth_floor,
        "floor_hit": floor == truth_floor,
        "points_3hz": points,
        "waypoint_errors": per,
        "geojson": str(geojson),
        "png": str(png),
    }
