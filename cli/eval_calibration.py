"""``oil eval calibration``: per-phone-model calibration from K binds, on UJIIndoorLoc."""

from __future__ import annotations

from pathlib import Path

import click

from cli.eval_uji import _default_train, _fmt, _load, _write_json


@click.command("calibration")
@click.option(
    "--train",
    "train_path",
    type=click.Path(path_type=Path),
    default=None,
    help="UJIIndoorLoc-format file [default: $OIL_DATA_DIR/ujiindoorloc/trainingData.csv.gz].",
)
@click.option(
    "--k",
    "ks",
    type=click.IntRange(min=0),
    multiple=True,
    default=(0, 1, 2, 5, 10),
    show_default=True,
    help="Calibration binds per held-out phone (repeat the option).",
)
@click.option(
    "--scheme",
    "schemes",
    type=click.Choice(["offset", "linear"]),
    multiple=True,
    default=("offset", "linear"),
    show_default=True,
    help="offset: Eq. 4.4 with beta = 1 (the service's default); linear: beta fitted too.",
)
@click.option("--split-seed", type=int, default=0, show_default=True, help="Phone split seed.")
@click.option("--seed", type=int, default=0, show_default=True, help="Seed of the K binds drawn.")
@click.option("--test-fraction", type=click.FloatRange(0.05, 0.5), default=0.25, show_default=True)
@click.option(
    "--min-pairs",
    type=click.IntRange(min=1),
    default=20,
    show_default=True,
    help="Overlapping (space, AP) pairs a phone needs to be calibrated.",
)
@click.option(
    "--method",
    type=click.Choice(["oil", "hierarchical"]),
    default="oil",
    show_default=True,
    help="oil: with the training scans as reference scans (oil eval uji's default); "
    "hierarchical: fingerprints only, what the client runs on the device.",
)
@click.option(
    "--self-calibration/--no-self-calibration",
    default=True,
    show_default=True,
    help="The localizer's per-scan offset search (rssi_offsets -6..6 dB).",
)
@click.option(
    "--shift-held",
    "shift_db",
    type=float,
    default=0.0,
    show_default=True,
    help="Stress test: add this many dB to the held-out phones' readings.",
)
@click.option(
    "--max-test",
    type=click.IntRange(min=1),
    default=None,
    help="Score only this many test scans (random).",
)
@click.option(
    "--json",
    "json_out",
    type=click.Path(path_type=Path),
    default=None,
    help="Write the results here.",
)
@click.option(
    "--png",
    "png_dir",
    type=click.Path(path_type=Path),
    default=None,
    help="Write calibration_k_<method>[_noself].png (floor hit, mean error vs K) here.",
)
def calibration(
    train_path,
    ks,
    schemes,
    split_seed,
    seed,
    test_fraction,
    min_pairs,
    method,
    self_calibration,
    shift_db,
    max_test,
    json_out,
    png_dir,
) -> None:
    """Held-out phones calibrated from K binds each: floor hit and mean error vs K."""
    from tqdm import tqdm

    from oil.eval.calibration import evaluate_calibration, plot_calibration
    from oil.eval.figures import save_figure

    data = _load(train_path or _default_train())
    runs = 1 + sum(1 for k in ks if k > 0) * len(schemes)
    # The test-set size is known only after the split: the bar counts scans over all runs.
    with tqdm(desc="localizing (all K)", unit="scan") as bar:
        try:
            doc = evaluate_calibration(
                data,
                ks=sorted(set(ks)),
                schemes=list(dict.fromkeys(schemes)),
                split_seed=split_seed,
                seed=seed,
                test_fraction=test_fraction,
                min_pairs=min_pairs,
                method=method,
                self_calibration=self_calibration,
                shift_db=shift_db,
                max_test=max_test,
                progress=bar.update,
            )
        except ValueError as exc:
            raise click.ClickException(str(exc)) from exc
    click.echo(doc["protocol"])
    click.echo(
        f"train {doc['n_train']} scans, scored {doc['n_test']} scans of phones "
        f"{doc['phones']} ({runs} runs)"
    )
    click.echo(
        f"{'K':>3}  {'scheme':<7} {'calibrated':>10} {'building':>9} {'floor':>7} "
        f"{'mean m':>7} {'median m':>8}"
    )
    for r in doc["results"]:
        click.echo(
            f"{r['k']:>3}  {r['scheme']:<7} {r['calibrated_phones']:>10} "
            f"{100 * r['building_hit']:>8.2f}% {100 * r['floor_hit']:>6.2f}% "
            f"{_fmt(r['mean_error_m']):>7} {_fmt(r['median_error_m']):>8}"
        )
    if png_dir is not None:
        png_dir.mkdir(parents=True, exist_ok=True)
        name = f"calibration_k_{method}{'' if self_calibration else '_noself'}"
        name += f"_shift{shift_db:+g}.png" if shift_db else ".png"
        click.echo(f"wrote {save_figure(plot_calibration(doc), png_dir / name)}")
    _write_json(json_out, doc)
