"""``oil match``: the trajectory matcher (thesis ch. 8) — ``oil match eval --data sim``."""

from __future__ import annotations

import json
import time
from pathlib import Path

import click


@click.group(help="Trajectory matching on a route network (thesis ch. 8).")
def match() -> None:
    pass


@match.command("eval")
@click.option("--data", type=click.Choice(["sim", "mall"]), default="sim", show_default=True)
@click.option("--walks", type=int, default=30, show_default=True, help="Simulated walks.")
@click.option("--seed", type=int, default=0, show_default=True)
@click.option("--floors", type=int, default=4, show_default=True)
@click.option("--rooms-per-side", type=int, default=8, show_default=True)
@click.option("--json", "json_out", type=click.Path(path_type=Path), default=None)
@click.option("--png", "png_dir", type=click.Path(path_type=Path), default=None)
@click.option(
    "--end-to-end",
    is_flag=True,
    help="Also through the IMU simulator and a CRF labeller trained on simulated scenarios.",
)
@click.option("--quiet", is_flag=True)
@click.option("--site", type=click.Path(file_okay=False, path_type=Path), default=None,
              help="mall: site folder (default $OIL_DATA_DIR/ilc/site1).")  # fmt: skip
@click.option("--mall-floors", default=None, help="mall: comma-separated floors (default all).")
@click.option("--limit", type=int, default=None, help="mall: traces per floor (default all).")
@click.option("--mall-folds", default=None,
              help="mall: test only these folds, e.g. 0,1 (each trains on the rest).")  # fmt: skip
@click.option("--cache", "cache_dir", type=click.Path(path_type=Path), default=None,
              help="mall: cache folder for parsed traces.")  # fmt: skip
def eval_cmd(
    data: str,
    walks: int,
    seed: int,
    floors: int,
    rooms_per_side: int,
    json_out: Path | None,
    png_dir: Path | None,
    end_to_end: bool,
    quiet: bool,
    site: Path | None,
    mall_floors: str | None,
    limit: int | None,
    mall_folds: str | None,
    cache_dir: Path | None,
) -> None:
    """Evaluation 5(a): simulated walks on a generated building, motion only;
    ``--data mall``: evaluation 5(b), the mall traces with WiFi and motion."""
    if data == "mall":
        from cli.match_mall import mall_eval

        folds = [int(k) for k in mall_folds.split(",")] if mall_folds else None
        mall_eval(site=site, floors=mall_floors, limit=limit, json_out=json_out,
                  png_dir=png_dir, cache_dir=cache_dir, quiet=quiet, folds=folds)  # fmt: skip
        return
    from oil.eval.matching_sim import evaluate
    from oil.matching.states import build_state_graph
    from oil.routes.build import build_route_network
    from oil.sim.building import generate_office_building

    t0 = time.perf_counter()
    building = generate_office_building(
        seed=seed, floors=floors, rooms_per_side=rooms_per_side, stairwells=2
    )
    net = build_route_network(building)
    graph = build_state_graph(net)
    say = None if quiet else click.echo
    click.echo(f"{data}: {net.n_nodes} nodes, {graph.n_states} states, {graph.n_moves} moves")
    labeller = None
    if end_to_end:
        from oil.eval.matching_sim import train_labeller

        t1 = time.perf_counter()
        labeller = train_labeller(seed=seed + 100)
        click.echo(f"labeller trained on simulated scenarios in {time.perf_counter() - t1:.0f} s")
    out = evaluate(
        net, n_walks=walks, seed=seed, graph=graph, png_dir=png_dir, progress=say, labeller=labeller
    )
    out["wall_s"] = time.perf_counter() - t0
    keys = (
        "time_to_5m_s",
        "time_to_5m_known_floor_s",
        "share_below_5m_at_120s",
        "share_below_5m_at_120s_known_floor",
        "per_motion_ms",
    )
    for k in keys:
        click.echo(f"{k}: {out[k]}")
    if "end_to_end" in out:
        e = out["end_to_end"]
        click.echo(
            f"end to end: time_to_5m_s {e['time_to_5m_s']}, share {e['share_below_5m_at_120s']}"
        )
    if json_out is not None:
        json_out.parent.mkdir(parents=True, exist_ok=True)
        json_out.write_text(json.dumps(out, indent=1))
        click.echo(f"wrote {json_out}")


def _register_mall() -> None:
    from cli.match_mall import run

    match.add_command(run)


_register_mall()
