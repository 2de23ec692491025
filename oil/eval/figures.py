"""Writing evaluation figures: one place for the layout, save and close of a PNG."""

from __future__ import annotations

from pathlib import Path
from typing import Any

from oil.files import write_figure


def save_figure(fig: Any, path: Path, *, dpi: int = 120) -> Path:
    """Lay out ``fig``, write it to ``path`` as PNG (whole or not at all:
    :func:`oil.files.write_figure`), free it, and return ``path``.

    Parameters
    ----------
    fig : matplotlib.figure.Figure
    path : Path
    dpi : int, default 120

    Returns
    -------
    Path

    Examples
    --------
    >>> import tempfile
    >>> import matplotlib
    >>> matplotlib.use("Agg")
    >>> import matplotlib.pyplot as plt
    >>> fig, ax = plt.subplots()
    >>> _ = ax.plot([0, 1], [1, 0])
    >>> with tempfile.TemporaryDirectory() as d:
    ...     out = save_figure(fig, Path(d) / "line.png")
    ...     size = out.stat().st_size
    >>> out.name, size > 0, plt.fignum_exists(fig.number)
    ('line.png', True, False)
    """
    import matplotlib.pyplot as plt

    try:
        fig.tight_layout()
        write_figure(fig, path, dpi=dpi)
    finally:
        plt.close(fig)
    return path
