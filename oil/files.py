"""Output files written whole or not at all: a temporary file beside the target, then one
rename (``os.replace``, atomic on POSIX and Windows within one folder). A full disk, an
error mid-render or Ctrl-C leaves the previous file (or none), never a half-written one,
and no temporary file behind. The CLI's ``--json`` / ``--geojson`` outputs and every PNG
figure go through here (``cli.options.write_output`` adds the one-line error)."""

from __future__ import annotations

import contextlib
import io
import os
import uuid
from pathlib import Path
from typing import Any


def write_atomic(path: str | Path, data: str | bytes) -> Path:
    """Write ``data`` (``str`` as UTF-8) to ``path`` whole or not at all; parents are
    created. Raises the ``OSError`` of a write that fails, ``path`` then as it was.

    Parameters
    ----------
    path : str or Path
        The file to write (replaced whole if it exists).
    data : str or bytes
        Its new content.

    Returns
    -------
    Path
        ``path``.

    Examples
    --------
    >>> import tempfile
    >>> with tempfile.TemporaryDirectory() as d:
    ...     p = write_atomic(Path(d) / "out" / "a.json", "{}")
    ...     p.read_text(), sorted(x.name for x in p.parent.iterdir())
    ('{}', ['a.json'])
    """
    path = Path(path)
    # a name of this writer's own: two processes (or threads) writing one path each
    # replace it whole
    tmp = path.with_name(f".{path.name}.{os.getpid()}-{uuid.uuid4().hex[:8]}.tmp")
    try:
        path.parent.mkdir(parents=True, exist_ok=True)
        with open(tmp, "wb") as fh:
            fh.write(data.encode() if isinstance(data, str) else data)
        os.replace(tmp, path)
    except BaseException:  # OSError, or Ctrl-C: the old file stays, the partial one goes
        with contextlib.suppress(OSError):  # e.g. its folder is a file: nothing was made
            tmp.unlink(missing_ok=True)
        raise
    return path


def figure_bytes(fig: Any, *, dpi: int, fmt: str = "png") -> bytes:
    """A matplotlib figure rendered in memory.

    Parameters
    ----------
    fig : matplotlib.figure.Figure
        The figure (left open).
    dpi : int
        Its resolution.
    fmt : str, default="png"
        Any format matplotlib writes: ``"png"``, ``"svg"``, ``"pdf"``.

    Returns
    -------
    bytes
        The file's content.

    Examples
    --------
    >>> import matplotlib
    >>> matplotlib.use("Agg")
    >>> import matplotlib.pyplot as plt
    >>> fig, ax = plt.subplots()
    >>> figure_bytes(fig, dpi=50)[:8]
    b'\\x89PNG\\r\\n\\x1a\\n'
    >>> plt.close(fig)
    """
    buf = io.BytesIO()
    fig.savefig(buf, format=fmt, dpi=dpi)
    return buf.getvalue()


def write_figure(fig: Any, path: str | Path, *, dpi: int) -> Path:
    """Render ``fig`` and write it to ``path`` (format from its suffix, PNG without one)
    whole or not at all (:func:`write_atomic`); the figure stays open.

    Parameters
    ----------
    fig : matplotlib.figure.Figure
        The figure.
    path : str or Path
        The file to write (parents created).
    dpi : int
        Its resolution.

    Returns
    -------
    Path
        ``path``.

    Examples
    --------
    >>> import tempfile
    >>> import matplotlib
    >>> matplotlib.use("Agg")
    >>> import matplotlib.pyplot as plt
    >>> fig, ax = plt.subplots()
    >>> with tempfile.TemporaryDirectory() as d:
    ...     p = write_figure(fig, Path(d) / "f.png", dpi=50)
    ...     p.read_bytes()[:4]
    b'\\x89PNG'
    >>> plt.close(fig)
    """
    fmt = Path(path).suffix.lstrip(".").lower() or "png"
    return write_atomic(path, figure_bytes(fig, dpi=dpi, fmt=fmt))
