"""``oil motion train|eval|ablation|kfold`` (thesis chapter 6); ``oil sim imu`` is in
:mod:`cli.sim`."""

from __future__ import annotations

from pathlib import Path

import click

from cli.options import json_option, png_option, seed_option, write_json

SOURCES = ("--hapt FILE", "--logs DIR", "--sim N")


def _progress(desc: str):
    from tqdm import tqdm

    return lambda it: tqdm(it, desc=desc, leave=False)


def _items(
    hapt: Path | None,
    logs: Path | None,
    sim: int | None,
    people: str | None,
    floors: str | None,
    seed: int,
    duration: float,
    what: str = "data",
):
    from oil.eval import motion as ev
    from oil.motion.sensor_log import SensorLogError

    given = [x is not None for x in (hapt, logs, sim)]
    if sum(given) != 1:
        raise click.UsageError(f"give exactly one {what} source: {', '.join(SOURCES)}")
    try:
        ids = ev.parse_ids(people)
    except ValueError as e:
        raise click.UsageError(str(e)) from e
    try:
        if hapt is not None:
            items = ev.hapt_items(hapt, ids)
            kind = "hapt"
        elif sim is not None:
            if sim < 1:
                raise click.UsageError("--sim needs a positive number of logs")
            items = ev.sim_items(sim, seed, duration)
            kind = "sim"
        else:
            if logs is None or not logs.is_dir():
                raise click.UsageError(f"--logs {logs}: not a directory")
            if any(logs.glob("*.csv")):
                items = ev.csv_items(logs)
                kind = "csv"
            else:
                fl = set(floors.split(",")) if floors else None
                items = ev.ilc_items(logs, fl)
                kind = "ilc"
    except (SensorLogError, ValueError, OSError) as e:
        raise click.ClickException(str(e)) from e
    if not items:
        raise click.ClickException("no logs selected (check --people/--floors and the path)")
    return kind, items


def _source_options(f):
    f = click.option(
        "--duration", default=180.0, show_default=True, help="Seconds per simulated log (--sim)."
    )(f)
    f = seed_option(help="Simulation seed (--sim).")(f)
    f = click.option("--floors", help="Mall floors to use, e.g. B1,F1 (--logs with traces).")(f)
    f = click.option("--people", help="HAPT people, e.g. 1-18 or 19-24,3.")(f)
    f = click.option("--sim", type=int, help="Use N simulated logs.")(f)
    f = click.option(
        "--logs",
        type=click.Path(path_type=Path),
        help="Directory of OIL CSV logs (+ .labels.csv) or ILC mall traces.",
    )(f)
    f = click.option(
        "--hapt",
        type=click.Path(path_type=Path, exists=True, dir_okay=False),
        help="A file in the HAPT .npz layout.",
    )(f)
    return f


def _model_options(f):
    f = click.option(
        "--feature-set",
        type=click.Choice(["extended", "thesis"]),
        default="extended",
        show_default=True,
    )(f)
    f = click.option(
        "--feature",
        "features",
        multiple=True,
        metavar="NAME=VALUE",
        help="A FeatureConfig field, e.g. rest_change=false or log_binned=rel_tilt,tilt_change.",
    )(f)
    f = click.option(
        "--transition-context/--no-transition-context",
        default=False,
        show_default=True,
        help="Train on transitions tagged with the postures they connect.",
    )(f)
    f = click.option("--max-iterations", default=150, show_default=True)(f)
    f = click.option("--c2", default=0.3, show_default=True, help="L2 regularisation.")(f)
    f = click.option("--c1", default=0.05, show_default=True, help="L1 regularisation.")(f)
    return f


def _feature_config(feature_set: str, features: tuple[str, ...]):
    """FeatureConfig from ``--feature-set`` and ``--feature NAME=VALUE`` overrides."""
    import dataclasses

    from oil.motion.features import FeatureConfig

    base = FeatureConfig()
    fields = {f.name for f in dataclasses.fields(FeatureConfig)} - {"preprocess"}
    kw: dict = {"feature_set": feature_set}
    for item in features:
        name, sep, text = item.partition("=")
        if not sep or name not in fields:
            raise click.UsageError(f"--feature {item!r}: use NAME=VALUE, NAME in {sorted(fields)}")
        cur = getattr(base, name)
        if isinstance(cur, bool):
            if text.lower() not in ("true", "false", "1", "0"):
                raise click.UsageError(f"--feature {item!r}: expected true or false")
            kw[name] = text.lower() in ("true", "1")
        elif isinstance(cur, tuple):
            parts = [p for p in text.split(",") if p]
            kw[name] = tuple(type(cur[0])(p) for p in parts) if cur else tuple(parts)
        else:
            try:
                kw[name] = type(cur)(text)
            except ValueError as e:
                raise click.UsageError(f"--feature {item!r}: {e}") from e
    try:
        return FeatureConfig(**kw)
    except ValueError as e:
        raise click.UsageError(str(e)) from e


def _params(
    c1: float,
    c2: float,
    max_iterations: int,
    feature_set: str,
    transition_context: bool,
    features: tuple[str, ...] = (),
) -> dict:
    return {
        "c1": c1,
        "c2": c2,
        "max_iterations": max_iterations,
        "feature_config": _feature_config(feature_set, features),
        "transition_context": transition_context,
    }


def _summary(r: dict) -> str:
    return (
        f"frames {r['n_frames']}: F compensated {r['f_compensated']:.3f}, "
        f"uncompensated {r['f_uncompensated']:.3f}, macro {r['f_macro']:.3f} "
        f"(P {r['precision']:.3f}, R {r['recall']:.3f})"
    )


@click.group()
def motion() -> None:
    """Motion classification: CRF labeller of navigational motions (thesis chapter 6)."""


@motion.command()
@_source_options
@_model_options
@click.option("--out", type=click.Path(path_type=Path), required=True, help="Model file (.zip).")
def train(
    hapt,
    logs,
    sim,
    people,
    floors,
    seed,
    duration,
    c1,
    c2,
    max_iterations,
    transition_context,
    features,
    feature_set,
    out,
):
    """Train a labeller on HAPT, CSV/mall logs or simulated logs and save it as one file."""
    from oil.eval import motion as ev

    kind, items = _items(hapt, logs, sim, people, floors, seed, duration)
    params = _params(c1, c2, max_iterations, feature_set, transition_context, features)
    ev.with_features(items, params["feature_config"], _progress("features"))
    click.echo(f"training on {len(items)} {kind} logs ...", err=True)
    model = ev.train(items, **params)
    out.parent.mkdir(parents=True, exist_ok=True)
    model.save(out)
    click.echo(f"saved {out} ({len(model.classes_)} labels: {', '.join(model.classes_)})")


@motion.command("eval")
@click.option(
    "--model",
    "model_path",
    type=click.Path(path_type=Path, exists=True, dir_okay=False),
    required=True,
)
@_source_options
@json_option()
@png_option(help="Directory for the confusion PNG.")
@click.option("--turns", is_flag=True, help="Mall traces: turn detection (> 45°).")
def eval_(model_path, hapt, logs, sim, people, floors, seed, duration, json_out, png_dir, turns):
    """Score a saved labeller: per-class P/R/F with and without ±2-frame compensation."""
    from oil.eval import motion as ev
    from oil.motion.labeller import MotionLabeller

    try:
        model = MotionLabeller.load(model_path)
    except ValueError as e:
        raise click.ClickException(str(e)) from e
    kind, items = _items(hapt, logs, sim, people, floors, seed, duration)
    ev.with_features(items, model._cfg, _progress("features"))
    r = ev.evaluate(model, items)
    if r["n_frames"] == 0:
        raise click.ClickException("no labelled frames to score (missing .labels.csv files?)")
    r.update({"source": kind, "model": str(model_path)})
    click.echo(_summary(r))
    for c, v in r["per_class"].items():
        click.echo(
            f"  {c:34s} n={v['support']:6d}  P {v['precision']:.3f}  R {v['recall']:.3f}"
            f"  F {v['f']:.3f}  (uncomp. F {v['f_uncompensated']:.3f})"
        )
    if turns:
        if kind != "ilc":
            raise click.UsageError("--turns needs --logs with mall traces")
        td = ev.turn_detection(model, items)
        r["turns"] = td
        click.echo(
            f"turns > 45°: {td['detected_right_direction']}/{td['n_turns']} detected with "
            f"the right direction ({100 * (td['detection_rate'] or 0):.1f} %), "
            f"{td['wrong_direction']} wrong side, {td['missed']} missed, "
            f"{td['false_alarms_per_min']:.2f} false alarms/min"
        )
    if png_dir is not None:
        png_dir.mkdir(parents=True, exist_ok=True)
        ev.plot_confusion(r, png_dir / f"motion_confusion_{kind}.png")
        click.echo(f"wrote {png_dir / f'motion_confusion_{kind}.png'}")
    write_json(json_out, r)


@motion.command()
@_source_options
@_model_options
@click.option("--test-people", help="HAPT people to test on (train on --people).")
@click.option("--test-sim", type=int, default=0, help="Simulated test logs (with --sim).")
@json_option()
@png_option()
def ablation(
    hapt,
    logs,
    sim,
    people,
    floors,
    seed,
    duration,
    c1,
    c2,
    max_iterations,
    transition_context,
    features,
    feature_set,
    test_people,
    test_sim,
    json_out,
    png_dir,
):
    """Figure 6-5: short-only vs long-only vs all feature windows (trains three models)."""
    from oil.eval import motion as ev

    kind, train_items = _items(hapt, logs, sim, people, floors, seed, duration)
    if kind == "hapt":
        if not test_people:
            raise click.UsageError("--test-people is required with --hapt")
        _, test_items = _items(hapt, None, None, test_people, None, seed, duration)
    elif kind == "sim":
        if test_sim < 1:
            raise click.UsageError("--test-sim N is required with --sim")
        _, test_items = _items(None, None, test_sim, None, None, seed + 1000, duration)
    else:
        cut = max(1, len(train_items) // 3)
        train_items, test_items = train_items[cut:], train_items[:cut]
    params = _params(c1, c2, max_iterations, feature_set, transition_context, features)
    ab = ev.ablation(train_items, test_items, progress=_progress("windows"), **params)
    for mode in ("short", "long", "all"):
        v = ab[mode]
        click.echo(
            f"{mode:5s}: F compensated {v['f_compensated']:.3f}, uncompensated "
            f"{v['f_uncompensated']:.3f}, macro {v['f_macro']:.3f}"
        )
    if png_dir is not None:
        png_dir.mkdir(parents=True, exist_ok=True)
        ev.plot_ablation(ab, png_dir / f"motion_windows_{kind}.png")
    write_json(json_out, {"source": kind, **ab})


@motion.command()
@_source_options
@_model_options
@click.option("--folds", default=4, show_default=True)
@json_option()
def kfold(
    hapt,
    logs,
    sim,
    people,
    floors,
    seed,
    duration,
    c1,
    c2,
    max_iterations,
    transition_context,
    features,
    feature_set,
    folds,
    json_out,
):
    """Leave-people-out (or leave-floors-out) k-fold cross-validation."""
    from oil.eval import motion as ev

    kind, items = _items(hapt, logs, sim, people, floors, seed, duration)
    params = _params(c1, c2, max_iterations, feature_set, transition_context, features)
    ev.with_features(items, params["feature_config"], _progress("features"))
    r = ev.kfold(items, folds, progress=_progress("folds"), **params)
    click.echo(_summary(r))
    for c, v in r["per_class"].items():
        click.echo(
            f"  {c:34s} n={v['support']:6d}  F {v['f']:.3f}  (uncomp. {v['f_uncompensated']:.3f})"
        )
    for f in r["folds"]:
        click.echo(
            f"  test {','.join(f['test_groups'])}: F comp. {f['f_compensated']:.3f}, "
            f"uncomp. {f['f_uncompensated']:.3f}, macro {f['f_macro']:.3f}"
        )
    write_json(json_out, {"source": kind, **r})
