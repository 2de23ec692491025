"""``oil organic tune-threshold``, ``oil eval organic`` and ``oil sim organic`` (chapter 3)."""

from __future__ import annotations

import json
from pathlib import Path

import click


def _write_json(obj: dict, path: str) -> None:
    from oil.eval.organic import _clean

    Path(path).parent.mkdir(parents=True, exist_ok=True)
    Path(path).write_text(json.dumps(_clean(obj), indent=2))
    click.echo(f"wrote {path}")


def _load_data(
    data: str,
    max_binds: int | None,
    seed: int,
    sim_floors: int,
    sim_rooms: int,
    binds_per_space: int | None = None,
    sim_devices: str | None = None,
    sim_held_out: str = "binds",
    uji_held_out: str = "binds",
    uji_held_out_fraction: float = 0.15,
):
    """``sim`` → simulated office building binds (``binds_per_space`` per room on average,
    default two per space of the building; held-out scans per ``sim_held_out``, see
    :func:`oil.sim.organic.simulated_organic_binds`); otherwise a UJIIndoorLoc-format file
    (held-out scans per ``uji_held_out``, see :func:`oil.eval.organic.organic_binds`)."""
    if binds_per_space is not None and data != "sim":
        raise click.UsageError("--binds-per-space is only for --data sim")
    if sim_devices is not None and data != "sim":
        raise click.UsageError("--sim-devices is only for --data sim")
    if sim_held_out != "binds" and data != "sim":
        raise click.UsageError("--sim-held-out is only for --data sim")
    if uji_held_out != "binds" and data == "sim":
        raise click.UsageError("--uji-held-out is only for a UJIIndoorLoc file (not --data sim)")
    if not 0 < uji_held_out_fraction < 1:
        raise click.UsageError("--uji-held-out-fraction must be in (0, 1)")
    if binds_per_space is not None and max_binds is not None:
        raise click.UsageError("give --binds-per-space or --max-binds, not both")
    if data == "sim":
        import numpy as np  # noqa: F401

        from oil.sim.building import generate_office_building
        from oil.sim.devices import THESIS_DEVICES
        from oil.sim.organic import simulated_organic_binds
        from oil.sim.rf import RFModel, place_access_points

        devices = THESIS_DEVICES
        if sim_devices is not None:
            names = [x.strip() for x in sim_devices.split(",") if x.strip()]
            bad = [x for x in names if x not in THESIS_DEVICES]
            if bad or not names:
                raise click.UsageError(
                    f"--sim-devices: unknown device(s) {bad}; choose from "
                    f"{', '.join(THESIS_DEVICES)}"
                )
            devices = {x: THESIS_DEVICES[x] for x in names}
        b = generate_office_building(seed, floors=sim_floors, rooms_per_side=sim_rooms)
        rf = RFModel(b, place_access_points(b, seed=seed), seed=seed)
        n_spaces = sum(len(f.spaces) for f in b.floors)
        n = max_binds or 2 * n_spaces
        return simulated_organic_binds(
            b,
            rf,
            devices,
            n_binds=n,
            seed=seed,
            binds_per_space=binds_per_space,
            held_out=sim_held_out,
        ), "sim"
    from oil.eval.organic import load_uji_binds

    path = Path(data)
    if not path.exists():
        raise click.UsageError(f"--data: no such file {data!r} (or use --data sim)")
    try:
        return load_uji_binds(
            path,
            max_binds=max_binds,
            seed=seed,
            held_out=uji_held_out,
            held_out_fraction=uji_held_out_fraction,
        ), "uji"
    except ValueError as e:
        raise click.ClickException(f"cannot read {data}: {e}") from e


def _floats(text: str) -> list[float]:
    try:
        vals = [float(x) for x in text.split(",") if x.strip()]
    except ValueError as e:
        raise click.UsageError(f"not a comma-separated list of numbers: {text!r}") from e
    if any(not 0 <= v <= 1 for v in vals):
        raise click.UsageError("p_e values must be in [0, 1]")
    return vals


@click.group("organic")
def organic() -> None:
    """Organic growth tools (thesis chapter 3)."""


@organic.command("tune-threshold")
@click.option("--data", required=True, help="UJIIndoorLoc-format CSV(.gz), or 'sim'.")
@click.option("--json", "json_out", required=True, help="Write the report here.")
@click.option("--method", type=click.Choice(["kde", "hist"]), default="kde", show_default=True)
@click.option("--seed", default=0, show_default=True)
@click.option("--png", "png_dir", default=None, help="Directory for the density plot.")
def tune_threshold(data: str, json_out: str, method: str, seed: int, png_dir: str | None) -> None:
    """d* where P(same|d) and P(different|d) cross (§3.2.2), equal and 90 %-correct priors."""
    from oil.organic.threshold import ThresholdTuner, labelled_pair_distances

    ob, name = _load_data(data, None, seed, 3, 8)
    groups = ob.space_group[ob.space]
    d_same, d_diff = labelled_pair_distances(ob.vectors, ob.space, groups, seed=seed)
    tuner = ThresholdTuner(method).fit(d_same, d_diff)
    rep = {"data": data, **tuner.report()}
    click.echo(
        f"d* = {rep['d_star_equal_priors']:.1f} dB (equal priors), "
        f"{rep['d_star_90pct_correct']:.1f} dB (90 % correct); thesis: 12 and 15 dB"
    )
    if png_dir:
        import matplotlib

        matplotlib.use("Agg")
        import matplotlib.pyplot as plt

        fig, ax = plt.subplots(figsize=(5.5, 4))
        ax.plot(tuner.grid_, tuner.p_same_, label="P(d | same space)")
        ax.plot(tuner.grid_, tuner.p_diff_, label="P(d | different spaces)")
        for k, ls in (("d_star_equal_priors", "--"), ("d_star_90pct_correct", ":")):
            ax.axvline(rep[k], color="k", ls=ls, lw=0.8, label=f"{k} = {rep[k]:.1f}")
        ax.set_xlabel("signal distance d (dB, Eq. 3.2)")
        ax.legend(fontsize=8)
        Path(png_dir).mkdir(parents=True, exist_ok=True)
        p = Path(png_dir) / f"fig3-5_threshold_{name}.png"
        fig.tight_layout()
        fig.savefig(p, dpi=110)
        rep["png"] = str(p)
    _write_json(rep, json_out)


@click.command("organic")
@click.option("--data", required=True, help="UJIIndoorLoc-format CSV(.gz), or 'sim'.")
@click.option("--p-error", type=click.FloatRange(0, 1), default=0.1, show_default=True)
@click.option(
    "--error-model", type=click.Choice(["building", "floor"]), default="building", show_default=True
)
@click.option("--seed", default=0, show_default=True)
@click.option(
    "--method",
    type=click.Choice(["thesis", "contrast"]),
    default="contrast",
    show_default=True,
    help="Filter for the headline precision/recall and Fig. 3-8.",
)
@click.option(
    "--d-star",
    "d_stars",
    multiple=True,
    type=float,
    default=(12.0, 15.0),
    show_default=True,
    help="Thesis-method cut-offs compared in Fig. 3-7.",
)
@click.option("--margin", default=3.0, show_default=True, help="Contrast method margin (dB).")
@click.option("--radius", default=20.0, show_default=True, help="Neighbour radius (m).")
@click.option(
    "--local-binds",
    default=None,
    type=click.IntRange(1),
    help="Contrast method: nearest neighbours only until this many binds are local "
    "(density-adaptive; default: every neighbour within --radius).",
)
@click.option(
    "--support-fraction",
    default=0.025,
    show_default=True,
    type=click.FloatRange(0, 1, max_open=True),
    help="Contrast method: a bind's match is its k-th nearest bind, k = 1 + "
    "floor(f * n) in a space of n binds (0: the nearest match alone).",
)
@click.option(
    "--p-errors",
    default="0,0.1,0.2,0.3,0.4,0.5,0.6,0.8,1.0",
    show_default=True,
    help="Fig. 3-8 sweep ('' to skip).",
)
@click.option("--n-test", default=1000, show_default=True, help="Held-out scans per point.")
@click.option(
    "--localizer",
    type=click.Choice(["thesis", "oil"]),
    default="thesis",
    show_default=True,
    help="Fig. 3-8 localizer (oil.eval.uji.make_localizer).",
)
@click.option(
    "--relabel",
    is_flag=True,
    help="Fig. 3-8 also with rejected binds moved to their best-matching space.",
)
@click.option(
    "--prompting-runs", default=300, show_default=True, help="Fig. 3-6 runs per policy (0 to skip)."
)
@click.option("--grid", default=100, show_default=True, help="Fig. 3-6 grid size.")
@click.option("--max-binds", default=None, type=int, help="Use a random subset of binds.")
@click.option(
    "--binds-per-space",
    default=None,
    type=click.IntRange(1),
    help="--data sim: this many binds per room on average (thesis-like density; "
    "default: two per space of the building, 288 binds on 128 rooms).",
)
@click.option(
    "--sim-devices",
    default=None,
    help="--data sim: comma-separated device models binding (default: all six "
    "thesis models; the thesis's deployment used N810 tablets: N810,N810b).",
)
@click.option(
    "--sim-held-out",
    type=click.Choice(["binds", "fresh"]),
    default="binds",
    show_default=True,
    help="--data sim: Fig. 3-8 test scans from the training binds themselves "
    "('binds', favours sparse streams: each test scan's own bind and device "
    "are in its room's fingerprint) or from two extra binds per room that no "
    "fingerprint holds ('fresh': the same test scans at any --binds-per-space).",
)
@click.option(
    "--uji-held-out",
    type=click.Choice(["binds", "whole"]),
    default="binds",
    show_default=True,
    help="UJIIndoorLoc file: Fig. 3-8 test scans are every bind's odd-ranked scans "
    "('binds': each test scan's own bind is in its space's fingerprint) or all "
    "scans of a seeded random share of whole binds kept out of the stream "
    "('whole': never in a fingerprint, never made erroneous).",
)
@click.option(
    "--uji-held-out-fraction",
    default=0.15,
    show_default=True,
    help="--uji-held-out whole: share of the binds held out (never a space's last).",
)
@click.option("--json", "json_out", required=True)
@click.option("--png", "png_dir", default=None)
def eval_organic(
    data,
    p_error,
    error_model,
    seed,
    method,
    d_stars,
    margin,
    radius,
    local_binds,
    support_fraction,
    p_errors,
    n_test,
    localizer,
    relabel,
    prompting_runs,
    grid,
    max_binds,
    binds_per_space,
    sim_devices,
    sim_held_out,
    uji_held_out,
    uji_held_out_fraction,
    json_out,
    png_dir,
) -> None:
    """Figures 3-6, 3-7, 3-8 on the UJIIndoorLoc organic stream or the simulator."""
    from tqdm import tqdm

    from oil.eval.organic import accuracy_sweep, filter_comparison, plot_results
    from oil.organic.bind_filter import BindFilter
    from oil.sim.organic import prompting_curves

    sweep = _floats(p_errors)
    if radius < 0 or margin < 0 or any(d <= 0 for d in d_stars):
        raise click.UsageError("--radius, --margin must be >= 0 and --d-star > 0")
    ob, name = _load_data(
        data,
        max_binds,
        seed,
        4,
        10,
        binds_per_space,
        sim_devices,
        sim_held_out,
        uji_held_out,
        uji_held_out_fraction,
    )
    chosen = BindFilter(
        d_star=d_stars[0] if d_stars else 12.0,
        radius=radius,
        method=method,
        margin=margin,
        local_binds=local_binds,
        support_fraction=support_fraction,
    )
    filters = {f"thesis_d{d:g}": BindFilter(d_star=d, radius=radius) for d in d_stars}
    contrast = f"contrast_m{margin:g}" + (f"_k{local_binds}" if local_binds else "")
    filters[contrast] = BindFilter(
        method="contrast",
        radius=radius,
        margin=margin,
        local_binds=local_binds,
        support_fraction=support_fraction,
    )
    head = f"thesis_d{chosen.d_star:g}" if method == "thesis" else contrast
    with tqdm(total=len(filters), desc="Fig. 3-7 filters") as bar:
        comp = filter_comparison(ob, p_error, error_model, filters, seed, progress=bar.update)
    result = {
        "data": data,
        "data_name": name,
        "n_binds": ob.n_binds,
        "n_spaces": len(ob.space_names),
        "p_error": p_error,
        "error_model": error_model,
        "seed": seed,
        "method": method,
        "headline_filter": head,
        "localizer": localizer,
        "binds_per_space_option": binds_per_space,
        "sim_devices": sim_devices,
        "sim_held_out": sim_held_out if name == "sim" else None,
        "uji_held_out": uji_held_out if name == "uji" else None,
        "uji_held_out_fraction": (
            uji_held_out_fraction if name == "uji" and uji_held_out == "whole" else None
        ),
        "n_test_scans": len(ob.test_rssi),
        "local_binds": local_binds,
        "support_fraction": support_fraction,
        "mean_binds_per_bound_space": ob.n_binds / max(len(set(ob.space.tolist())), 1),
        "precision": comp[head]["precision"],
        "recall": comp[head]["recall"],
        "filters": comp,
    }
    if sweep:
        with tqdm(total=len(sweep), desc="Fig. 3-8 p_e sweep") as bar:
            acc = accuracy_sweep(
                ob,
                sweep,
                error_model,
                chosen,
                seed,
                n_test,
                localizer,
                progress=bar.update,
                relabel=relabel,
            )
        result["accuracy"] = acc
        for key in ("accuracy_no_filter", "accuracy_filter", "accuracy_oracle"):
            result[key] = {f"{r['p_error']:g}": r[key] for r in acc}
    if prompting_runs > 0:
        with tqdm(total=4 * prompting_runs, desc="Fig. 3-6 prompting") as bar:
            pr = prompting_curves(prompting_runs, grid, seed=seed, progress=bar.update)
        result["prompting"] = pr
        result["prompts_to_80pct_coverage"] = pr["prompts_to_80pct_coverage"]
    click.echo(f"{head}: precision {result['precision']:.3f} recall {result['recall']:.3f}")
    if png_dir:
        result["png"] = [str(p) for p in plot_results(result, png_dir)]
    _write_json(result, json_out)


@click.command("organic")
@click.option("--seed", default=0, show_default=True)
@click.option("--floors", default=3, show_default=True)
@click.option("--rooms-per-side", default=8, show_default=True)
@click.option("--users", "n_users", default=12, show_default=True)
@click.option("--steps", default=300, show_default=True)
@click.option("--p-error", type=click.FloatRange(0, 1), default=0.1, show_default=True)
@click.option(
    "--method", type=click.Choice(["thesis", "contrast"]), default="contrast", show_default=True
)
@click.option("--prompting", is_flag=True, help="Run only Fig. 3-6 (grid floor prompting).")
@click.option("--runs", default=300, show_default=True, help="Fig. 3-6 runs per policy.")
@click.option("--grid", default=100, show_default=True, help="Fig. 3-6 grid size.")
@click.option("--json", "json_out", required=True)
@click.option("--png", "png_dir", default=None)
@click.option(
    "--server",
    default=None,
    help="Run against this OIL server (URL) through the client SDK, not in process.",
)
@click.option("--token", default=None, envvar="OIL_TOKEN", help="With --server: a user token.")
@click.option(
    "--building",
    "building_name",
    default=None,
    help="With --server: the building to bind in (must exist unless --admin-token).",
)
@click.option(
    "--admin-token",
    default=None,
    envvar="OIL_ADMIN_TOKEN",
    help="With --server: import the generated building as --building first.",
)
@click.option(
    "--max-binds",
    default=None,
    type=click.IntRange(1),
    help="With --server: stop after this many binds.",
)
def sim_organic(
    seed,
    floors,
    rooms_per_side,
    n_users,
    steps,
    p_error,
    method,
    prompting,
    runs,
    grid,
    json_out,
    png_dir,
    server,
    token,
    building_name,
    admin_token,
    max_binds,
) -> None:
    """Simulate an organic deployment in process, or against a running server with --server
    (or, with --prompting, Fig. 3-6)."""
    import numpy as np
    from tqdm import tqdm

    from oil.eval.organic import plot_results, precision_recall
    from oil.organic.bind_filter import BindFilter
    from oil.sim.organic import InProcessSink, OrganicSimulation, prompting_curves

    if prompting:
        if runs < 1 or grid < 2:
            raise click.UsageError("--runs must be >= 1 and --grid >= 2")
        with tqdm(total=4 * runs, desc="Fig. 3-6 prompting") as bar:
            pr = prompting_curves(runs, grid, seed=seed, progress=bar.update)
        result = {"prompting": pr, "prompts_to_80pct_coverage": pr["prompts_to_80pct_coverage"]}
        for k, v in pr["prompts_to_80pct_coverage"].items():
            click.echo(f"{k}: {v if v is None else round(v)} prompts to 80 % coverage")
    elif server is not None:
        if not token or not building_name:
            raise click.UsageError("--server needs --token and --building")
        if floors < 1 or n_users < 1 or steps < 1:
            raise click.UsageError("--floors, --users and --steps must be >= 1")
        from cli.sim_server import simulate_on_server
        from client import OilError

        try:
            with tqdm(total=steps, desc=f"simulating against {server}") as bar:
                result = simulate_on_server(
                    server=server,
                    token=token,
                    building=building_name,
                    admin_token=admin_token,
                    seed=seed,
                    floors=floors,
                    rooms_per_side=rooms_per_side,
                    n_users=n_users,
                    steps=steps,
                    p_error=p_error,
                    limit=max_binds,
                    progress=bar.update,
                )
        except OilError as e:
            raise click.ClickException(f"{server}: {e}") from e
        click.echo(
            f"{result['binds']} binds ({result['replayed']} replayed), "
            f"{result['erroneous']} of {result['evaluated']} with this run's ground truth "
            f"erroneous, statuses {result['statuses']}, precision "
            f"{result['precision']:.3f} recall {result['recall']:.3f}; "
            f"coverage {result['coverage']}"
        )
    else:
        if floors < 1 or n_users < 1 or steps < 1:
            raise click.UsageError("--floors, --users and --steps must be >= 1")
        from oil.sim.building import generate_office_building
        from oil.sim.devices import THESIS_DEVICES
        from oil.sim.rf import RFModel, place_access_points
        from oil.sim.users import make_users

        rng = np.random.default_rng(seed)
        b = generate_office_building(seed, floors=floors, rooms_per_side=rooms_per_side)
        rf = RFModel(b, place_access_points(b, seed=seed), seed=seed)
        users = make_users(n_users, THESIS_DEVICES, rng, p_error=p_error)
        sim = OrganicSimulation(b, rf, users, seed=seed)
        sink = InProcessSink(b, BindFilter(method=method))
        with tqdm(total=steps, desc="simulating") as bar:
            log = sim.run(sink, steps, progress=bar.update)
        err = np.array([x["erroneous"] for x in log], dtype=bool)
        rej = np.array([sink.store.status(x["bind_id"]) == "rejected" for x in log], dtype=bool)
        p, r = precision_recall(rej, err)
        result = {
            "binds": len(log),
            "erroneous": int(err.sum()),
            "rejected": int(rej.sum()),
            "walked_away": int(sum(x["walked_away"] for x in log)),
            "precision": p,
            "recall": r,
            "method": method,
            "coverage": {f: v.coverage for f, v in sink.floors.items()},
            "users": {
                k: sum(u.role == k for u in users) for k in ("active", "passive", "localize")
            },
        }
        click.echo(
            f"{len(log)} binds, {int(err.sum())} erroneous, precision {p:.3f} "
            f"recall {r:.3f}; coverage {result['coverage']}"
        )
    if png_dir:
        result["png"] = [str(x) for x in plot_results(result, png_dir)]
    _write_json(result, json_out)
