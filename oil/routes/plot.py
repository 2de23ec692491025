"""Figure 7-6-like drawings: spaces coloured by category, the route network over them,
portal nodes marked (doors as dark-green squares, implicit portal nodes as light dots,
stair/lift landings as blue triangles)."""

from __future__ import annotations

from pathlib import Path
from typing import cast

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt
import numpy as np
from matplotlib.axes import Axes
from matplotlib.collections import LineCollection, PolyCollection
from matplotlib.figure import Figure

from oil.files import write_figure
from oil.floorplan.model import Floor, SpaceCategory
from oil.routes.network import RouteNetwork

#: Fill colours per category (thesis Fig. 7-2 spirit: rooms warm, circulation light).
CATEGORY_COLORS = {
    SpaceCategory.INACCESSIBLE: "#9e9e9e",
    SpaceCategory.ROOM: "#f6d7a7",
    SpaceCategory.COMMON: "#c5e1a5",
    SpaceCategory.CORRIDOR: "#e3f2fd",
    SpaceCategory.VERTICAL: "#90caf9",
    SpaceCategory.OTHER: "#e1bee7",
}
EDGE_COLORS = {
    "horizontal": "#c62828",
    "dual": "#6a1b9a",
    "stair": "#1565c0",
    "elevator": "#1565c0",
}


def plot_floor(
    net: RouteNetwork,
    floor: Floor,
    path: str | Path | None = None,
    *,
    title: str | None = None,
    dpi: int = 110,
    ax: Axes | None = None,
) -> Figure:
    """Draw one floor: its spaces by category, the network's nodes and edges by kind.

    Parameters
    ----------
    net : RouteNetwork
    floor : Floor
    path : str or Path, optional
        Saved there as PNG (and the figure closed) when given.
    title : str, optional
        Defaults to the floor's name and counts.
    dpi : int, default 110
    ax : matplotlib Axes, optional
        Draw into a caller's axes (then never saved here).

    Returns
    -------
    matplotlib.figure.Figure

    Examples
    --------
    >>> from oil.floorplan.model import Building
    >>> from oil.routes.build import build_route_network
    >>> b = Building.example()
    >>> fig = plot_floor(build_route_network(b), b.floors[0])
    >>> fig.axes[0].get_title()
    'F1: 14 nodes, 14 edges'
    >>> plt.close(fig)
    """
    own = ax is None
    if ax is None:
        fig, ax = _floor_figure(floor)
    else:
        fig = cast(Figure, ax.figure)  # a caller's axes: only returned, never saved here
    _draw_spaces(ax, floor)
    n_nodes, n_edges = _draw_network(ax, net, floor.name)
    ax.set_aspect("equal")
    ax.autoscale_view()
    ax.set_axis_off()
    ax.set_title(title or f"{floor.name}: {n_nodes} nodes, {n_edges} edges", fontsize=9)
    if own:
        ax.legend(loc="upper left", bbox_to_anchor=(1.0, 1.0), fontsize=7, frameon=False)
        fig.tight_layout()
        if path is not None:
            try:
                write_figure(fig, path, dpi=dpi)  # whole or not at all
            finally:
                plt.close(fig)
    return fig


def _floor_figure(floor: Floor) -> tuple[Figure, Axes]:
    """A figure sized to the floor's extent (12 inches along its longer side)."""
    polys = [s.polygon for s in floor.spaces if s.polygon is not None]
    if polys:
        b = np.array([p.bounds for p in polys])
        w, h = b[:, 2].max() - b[:, 0].min(), b[:, 3].max() - b[:, 1].min()
    else:
        w = h = 10.0
    scale = 12.0 / max(w, h, 1e-9)
    fig, ax = plt.subplots(figsize=(max(4.0, w * scale), max(3.0, h * scale) + 0.6))
    return fig, ax


def _draw_spaces(ax: Axes, floor: Floor) -> None:
    """Spaces filled by category: those with holes first (e.g. a mall's walkable area), their
    holes in white, then the others."""
    for layer, holed in ((1.0, True), (1.2, False)):
        for cat in SpaceCategory:
            sel = [
                s.polygon
                for s in floor.spaces
                if s.polygon is not None
                and s.category is cat
                and bool(len(s.polygon.interiors)) is holed
            ]
            if not sel:
                continue
            verts = [np.asarray(poly.exterior.coords) for poly in sel]
            ax.add_collection(
                PolyCollection(
                    verts,
                    facecolors=CATEGORY_COLORS[cat],
                    edgecolors="#555555",
                    linewidths=0.4,
                    zorder=layer,
                    label=None if holed else cat.value,
                )
            )
            holes = [np.asarray(r.coords) for poly in sel for r in poly.interiors]
            if holes:
                ax.add_collection(
                    PolyCollection(
                        holes,
                        facecolors="white",
                        edgecolors="#555555",
                        linewidths=0.4,
                        zorder=layer + 0.1,
                    )
                )


def _draw_network(ax: Axes, net: RouteNetwork, floor: str) -> tuple[int, int]:
    """The floor's edges coloured by kind and its nodes marked by kind; (nodes, edges) drawn."""
    m = net.floor == floor
    e = net.edges
    on = m[e[:, 0]] & m[e[:, 1]] if len(e) else np.zeros(0, bool)
    for k, col in EDGE_COLORS.items():
        sel = on & (net.edge_kind == k)
        if sel.any():
            segs = net.xy[e[sel]]
            ax.add_collection(LineCollection(segs, colors=col, linewidths=0.9, zorder=3))
    xy = net.xy
    interior = m & (net.kind == "interior")
    ax.scatter(xy[interior, 0], xy[interior, 1], s=5, c="#b71c1c", zorder=4, linewidths=0)
    imp = m & (net.portal_kind == "implicit")
    ax.scatter(xy[imp, 0], xy[imp, 1], s=7, c="#66bb6a", zorder=5, linewidths=0)
    door = m & net.door
    ax.scatter(xy[door, 0], xy[door, 1], s=14, marker="s", c="#1b5e20", zorder=6, linewidths=0)
    vert = m & (net.kind == "vertical")
    ax.scatter(xy[vert, 0], xy[vert, 1], s=40, marker="^", c="#0d47a1", zorder=6, linewidths=0)
    return int(m.sum()), int(on.sum())
