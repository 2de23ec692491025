"""``oil organic tune-threshold``: the clustering cut-off d* from labelled binds (§3.2.2).

The chapter-3 evaluations are ``oil eval organic`` (:mod:`cli.eval`) and the deployment
simulator ``oil sim organic`` (:mod:`cli.sim`).
"""

from __future__ import annotations

from pathlib import Path
from typing import TYPE_CHECKING

import click

from cli.options import json_option, png_option, seed_option, write_json, write_png

if TYPE_CHECKING:
    from oil.eval.organic import OrganicBinds


def _binds(data: str, seed: int) -> tuple[OrganicBinds, str]:
    """``sim`` → binds of a simulated three-floor building; otherwise a UJIIndoorLoc file."""
    from oil.eval.organic_study import SimBinds, UjiBinds

    if data == "sim":
        return SimBinds(seed=seed, floors=3, rooms_per_side=8).load(), "sim"
    path = Path(data)
    if not path.exists():
        raise click.UsageError(f"--data: no such file {data!r} (or use --data sim)")
    try:
        return UjiBinds(path, seed=seed).load(), "uji"
    except ValueError as e:
        raise click.ClickException(f"cannot read {data}: {e}") from e


@click.group("organic")
def organic() -> None:
    """Organic growth tools (thesis chapter 3)."""


@organic.command("tune-threshold")
@click.option("--data", required=True, help="UJIIndoorLoc-format CSV(.gz), or 'sim'.")
@json_option(required=True, help="Write the report here.")
@click.option("--method", type=click.Choice(["kde", "hist"]), default="kde", show_default=True)
@seed_option()
@png_option(help="Directory for the density plot.")
def tune_threshold(data: str, json_out: Path, method: str, seed: int, png_dir: Path | None) -> None:
    """d* where P(same|d) and P(different|d) cross (§3.2.2), equal and 90 %-correct priors."""
    from oil.organic.threshold import ThresholdTuner, labelled_pair_distances

    ob, name = _binds(data, seed)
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
        p = Path(png_dir) / f"fig3-5_threshold_{name}.png"
        fig.tight_layout()
        write_png(p, fig, dpi=110)
        rep["png"] = str(p)
    write_json(json_out, rep)
