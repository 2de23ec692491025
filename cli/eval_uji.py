"""``oil eval uji`` and ``oil eval devices``: WiFi localization on UJIIndoorLoc."""

from __future__ import annotations

import json
from pathlib import Path
from typing import Any

import click


def _load(path: Path):
    from oil.eval.uji import load_uji

    try:
        return load_uji(path)
    except (OSError, ValueError) as exc:
        raise click.ClickException(str(exc)) from exc


def _default_train() -> Path:
    from oil.datasets import uji_training

    return uji_training()


def _fmt(v: Any) -> str:
    if v is None:
        return "n/a"
    if isinstance(v, float):
        return f"{v:.4f}" if abs(v) < 1 else f"{v:.2f}"
    return str(v)


def _write_json(path: Path | None, doc: dict[str, Any]) -> None:
    if path is None:
        return
    path.parent.mkdir(parents=True, exist_ok=True)
    path.write_text(json.dumps(doc, indent=2, default=float) + "\n")
    click.echo(f"wrote {path}")


@click.command("uji")
@click.option(
    "--train",
    "train_path",
    type=click.Path(path_type=Path),
    default=None,
    help="UJIIndoorLoc-format training CSV(.gz) "
    "[default: $OIL_DATA_DIR/ujiindoorloc/trainingData.csv.gz].",
)
@click.option(
    "--test",
    "test_path",
    type=click.Path(path_type=Path),
    default=None,
    help="Any UJIIndoorLoc-format test file (e.g. the official validation split). "
    "Without it, a held-out --split of the training file is used.",
)
@click.option(
    "--split",
    "split_kind",
    type=click.Choice(["user", "phone", "time"]),
    default="user",
    show_default=True,
    help="Held-out split of --train (ignored with --test).",
)
@click.option("--test-fraction", type=click.FloatRange(0.05, 0.5), default=0.25, show_default=True)
@click.option(
    "--seed", type=int, default=0, show_default=True, help="Seed of the user/phone split."
)
@click.option(
    "--method",
    type=click.Choice(["oil", "hierarchical", "thesis", "knn", "knn-powed-l2"]),
    default="oil",
    show_default=True,
    help="oil: hierarchical naive Bayes + k-NN position on the chosen floor (best); "
    "hierarchical: the naive-Bayes part alone (positions from space centroids); thesis: "
    "Eq. 2.4/4.2/4.3 as the thesis defines it; knn: weighted 5-NN baseline (cosine); "
    "knn-powed-l2: the first, flawed 5-NN baseline (L2 on powed RSSI).",
)
@click.option(
    "--estimator",
    type=click.Choice(["hist", "gauss", "kde"]),
    default=None,
    help="RSSI estimator [oil: kde, thesis: kde].",
)
@click.option(
    "--kernel-width",
    type=click.FloatRange(min=0),
    default=None,
    help="KDE kernel width in dB [oil: 8, thesis: 4].",
)
@click.option(
    "--features",
    type=click.Choice(["strength", "detection", "hybrid"]),
    default=None,
    help="Feature model [oil: hybrid, thesis: strength].",
)
@click.option(
    "--alpha",
    type=click.FloatRange(0, 1),
    default=None,
    help="Eq. 4.3 discount [oil: 0.3, thesis: 1].",
)
@click.option(
    "--m-weight",
    type=click.FloatRange(min=0),
    default=None,
    help="m-estimate weight Phi of Eq. 2.5 [oil: 0.01 x the readings, thesis: number of bins].",
)
@click.option(
    "--calibrate/--no-calibrate",
    default=None,
    help="Per-phone-model RSSI offsets learned on the training binds [oil: on, others: off].",
)
@click.option(
    "--stream-window",
    type=click.FloatRange(min=0),
    default=None,
    help="Seconds: each test phone is a causal stream; a scan within this time of the same "
    "phone's previous scan gets a prior on that scan's floor (off by default; UJI's "
    "consecutive scans are mostly bursts at one spot, so report it apart).",
)
@click.option(
    "--stream-stay",
    type=click.FloatRange(0, 1, max_open=True),
    default=0.5,
    show_default=True,
    help="Prior mass on the previous scan's floor (with --stream-window).",
)
@click.option(
    "--rssi-offsets",
    default=None,
    help="Per-scan device-offset search, comma-separated dB, e.g. 0 for none "
    "[oil/hierarchical: -6,-3,0,3,6; thesis: 0].",
)
@click.option(
    "--self-calibrate",
    is_flag=True,
    help="Treat each test phone as an unseen device that calibrates its RSSI offset on its own "
    "unlabelled scans, causally in TIMESTAMP order (SelfCalibration; not for knn).",
)
@click.option(
    "--max-test",
    type=click.IntRange(min=1),
    default=None,
    help="Localize only this many test scans (random).",
)
@click.option(
    "--json",
    "json_out",
    type=click.Path(path_type=Path),
    default=None,
    help="Write the metrics here.",
)
def uji(
    train_path,
    test_path,
    split_kind,
    test_fraction,
    seed,
    method,
    estimator,
    kernel_width,
    features,
    alpha,
    m_weight,
    calibrate,
    rssi_offsets,
    stream_window,
    stream_stay,
    self_calibrate,
    max_test,
    json_out,
) -> None:
    """Localization accuracy on UJIIndoorLoc (errors in the data set's Mercator metres)."""
    import numpy as np
    from tqdm import tqdm

    from oil.eval.uji import evaluate, split

    train_path = train_path or _default_train()
    data = _load(train_path)
    if test_path is not None:
        train, test = data, _load(test_path)
        protocol = f"test file {test_path}"
    else:
        tr, te = split(data, split_kind, test_fraction=test_fraction, seed=seed)
        train, test = data.subset(tr), data.subset(te)
        protocol = (
            f"held-out {split_kind} split of {train_path.name} "
            f"(fraction {test_fraction}, seed {seed})"
        )
    if max_test is not None and max_test < len(test):
        test = test.subset(
            np.sort(np.random.default_rng(seed).choice(len(test), max_test, replace=False))
        )
    options = {
        "estimator": estimator,
        "kernel_width": kernel_width,
        "features": features,
        "alpha": alpha,
        "m_weight": m_weight,
    }
    if rssi_offsets is not None:
        try:
            options["rssi_offsets"] = tuple(float(v) for v in rssi_offsets.split(","))
        except ValueError:
            raise click.BadParameter(
                f"comma-separated numbers expected, got {rssi_offsets!r}",
                param_hint="--rssi-offsets",
            ) from None
    if method.startswith("knn") and any(v is not None for v in options.values()):
        raise click.UsageError(
            "--estimator/--kernel-width/--features/--alpha/--m-weight/--rssi-offsets do not apply "
            "to --method knn"
        )
    opts = {} if method.startswith("knn") else options
    if self_calibrate:
        if method.startswith("knn"):
            raise click.UsageError("--self-calibrate does not apply to --method knn")
        opts = {**opts, "self_calibrate": True}
    if stream_window is not None:
        if method.startswith("knn"):
            raise click.UsageError("--stream-window does not apply to --method knn")
        opts = {**opts, "stream_window": stream_window, "stream_stay": stream_stay}
    try:
        with tqdm(total=len(test), desc=f"localizing ({method})", unit="scan", leave=False) as bar:
            res = evaluate(
                train, test, method=method, calibrate=calibrate, progress=bar.update, **opts
            )
    except ValueError as exc:
        raise click.ClickException(str(exc)) from exc
    doc = {
        "protocol": protocol,
        "method": method,
        "options": {k: v for k, v in options.items() if v is not None},
        "self_calibrate": self_calibrate,
        **res,
    }
    rows = [("protocol", protocol), ("method", method)] + [
        (k, res.get(k))
        for k in (
            "n_train",
            "n_test",
            "building_hit",
            "floor_hit",
            "space_hit",
            "mean_error_m",
            "median_error_m",
            "p75_error_m",
            "p95_error_m",
            "n_unplaced",
            "n_unknown",
            "localize_ms_median",
            "n_no_ap",
            "covered_fraction",
        )
    ]
    if "covered" in res:
        rows += [(f"covered {k}", v) for k, v in res["covered"].items()]
    if "heard" in res:
        rows += [(f"heard>=1 AP {k}", v) for k, v in res["heard"].items()]
    width = max(len(k) for k, _ in rows)
    for k, v in rows:
        click.echo(f"{k:<{width}}  {_fmt(v)}")
    _write_json(json_out, doc)


@click.command("devices")
@click.option(
    "--train",
    "train_path",
    type=click.Path(path_type=Path),
    default=None,
    help="UJIIndoorLoc-format file [default: $OIL_DATA_DIR/ujiindoorloc/trainingData.csv.gz].",
)
@click.option(
    "--out",
    "out_dir",
    type=click.Path(path_type=Path),
    default=Path("devices_out"),
    show_default=True,
    help="Directory for the PNG figures.",
)
@click.option(
    "--max-pairs",
    type=click.IntRange(min=1),
    default=40,
    show_default=True,
    help="Cross-device pairs (most co-located spaces first).",
)
@click.option(
    "--max-test",
    type=click.IntRange(min=10),
    default=300,
    show_default=True,
    help="Test scans per pair and configuration.",
)
@click.option(
    "--quick", is_flag=True, help="3 pairs, widths 0/4/8, 60 scans: a smoke test in seconds."
)
@click.option(
    "--json",
    "json_out",
    type=click.Path(path_type=Path),
    default=None,
    help="Write all results here.",
)
def devices(train_path, out_dir, max_pairs, max_test, quick, json_out) -> None:
    """Cross-device localization on the UJI phones: Figs. 4-2, 4-4, 4-7, 4-8 of the thesis."""
    from tqdm import tqdm

    from oil.eval import devices as dev

    data = _load(train_path or _default_train())
    widths = (0.0, 4.0, 8.0) if quick else dev.KERNEL_WIDTHS
    if quick:
        max_pairs, max_test = 3, 60
    pairs = dev.plan(data, max_pairs=max_pairs)
    if not pairs:
        raise click.ClickException("no device pairs with co-located data in this file")
    with tqdm(total=len(pairs), desc="device pairs", unit="pair") as bar:
        res = dev.run_pairs(
            data, pairs, kernel_widths=widths, max_test=max_test, progress=bar.update
        )
    paths = dev.plot(res, out_dir)
    s = res["summary"]
    for group in dev.GROUPS:
        g = s.get(group)
        if not g:
            continue
        click.echo(f"{group} ({g['n_pairs']} pairs), mean error m:")
        click.echo("  kde  " + "  ".join(f"{float(w):g}dB={e:.2f}" for w, e in g["kde"].items()))
        click.echo(
            f"  hist={g['hist']:.2f}  gauss={g['gauss']:.2f}  "
            f"gauss+linear(Eq.4.4)={g['gauss_linear']:.2f}"
        )
        click.echo("  features  " + "  ".join(f"{f}={e:.2f}" for f, e in g["features"].items()))
    click.echo(
        "KL(detection)-error correlation: "
        + "  ".join(f"{f}={_fmt(r)}" for f, r in s["kl_error_correlation"].items())
    )
    for k, v in s["findings"].items():
        click.echo(f"finding: {k} = {v}")
    for p in paths:
        click.echo(f"wrote {p}")
    _write_json(json_out, res)
