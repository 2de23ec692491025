"""Options shared by several commands, declared once, and the one JSON writer.

Each factory returns a click decorator, so a command reads
``@json_option(help="Write the metrics here.")`` and the parameter name, type and
path handling are the same everywhere (``json_out``, ``png_dir``, ``seed``, ``max_test``).
"""

from __future__ import annotations

import json
import math
from collections.abc import Callable, Iterator
from contextlib import contextmanager
from pathlib import Path
from typing import Any, TypeVar

import click

from oil.files import figure_bytes, write_atomic

F = TypeVar("F", bound=Callable[..., Any])


def json_option(
    *, required: bool = False, help: str = "Write the results here."
) -> Callable[[F], F]:
    """``--json PATH``: where the command writes its results (parameter ``json_out``)."""
    return click.option(
        "--json",
        "json_out",
        type=click.Path(dir_okay=False, path_type=Path),
        required=required,
        default=None,
        help=help,
    )


def png_option(*, help: str = "Directory for the figures.") -> Callable[[F], F]:
    """``--png DIR``: where the command writes its figures (parameter ``png_dir``)."""
    return click.option(
        "--png",
        "png_dir",
        type=click.Path(file_okay=False, path_type=Path),
        default=None,
        help=help,
    )


def seed_option(*, help: str = "Random seed.", name: str = "--seed") -> Callable[[F], F]:
    """``--seed N`` (default 0)."""
    return click.option(name, type=int, default=0, show_default=True, help=help)


def max_test_option(
    *, default: int | None = None, minimum: int = 1, help: str = "Score only this many test scans."
) -> Callable[[F], F]:
    """``--max-test N``: a random subset of the test scans (parameter ``max_test``)."""
    return click.option(
        "--max-test",
        type=click.IntRange(min=minimum),
        default=default,
        show_default=default is not None,
        help=help,
    )


def _finite(obj: Any) -> Any:
    """JSON-safe copy: numpy scalars and arrays as Python values, NaN and inf as null."""
    if isinstance(obj, dict):
        return {str(k): _finite(v) for k, v in obj.items()}
    if isinstance(obj, list | tuple):
        return [_finite(v) for v in obj]
    if hasattr(obj, "tolist"):  # numpy array or scalar
        return _finite(obj.tolist())
    if isinstance(obj, float) and not math.isfinite(obj):
        return None
    if isinstance(obj, Path):
        return str(obj)
    return obj


def check_client_options(server: str, *tokens: str | None) -> None:
    """A usage error (exit 2, one line) unless ``server`` and each given token make an
    :class:`client.OilClient` (a URL, printable ASCII tokens), before any work starts."""
    from client import OilClient

    for token in tokens:
        if token is None:
            continue
        try:
            OilClient(base_url=server, token=token).close()
        except ValueError as exc:
            raise click.UsageError(f"{exc} (--server, --token)") from None


def json_text(doc: Any, indent: int | None = None) -> str:
    """``doc`` as strict JSON (RFC 8259: NaN and inf as null, never the bare ``NaN`` /
    ``Infinity`` that Python writes and jq, JavaScript and GeoJSON readers refuse)."""
    return json.dumps(_finite(doc), indent=indent, allow_nan=False)


def write_output(
    path: Path | str, data: str | bytes, *, error: str = "cannot write {path}"
) -> Path:
    """Write an output file whole or not at all (:func:`oil.files.write_atomic`): ``data``
    goes to a temporary file beside ``path`` (parents created), which then replaces
    ``path`` in one rename, so Ctrl-C or a full disk mid-write leaves the previous file (or
    none), never a half-written one, and no temporary file behind. A path that cannot be
    written is one ``Error:`` line (exit 1): ``error`` (``{path}`` filled in) and the OS's
    reason, not a traceback.

    Examples
    --------
    >>> import tempfile
    >>> with tempfile.TemporaryDirectory() as d:
    ...     p = write_output(Path(d) / "out" / "a.json", "{}")
    ...     p.read_text(), sorted(x.name for x in p.parent.iterdir())
    ('{}', ['a.json'])
    """
    try:
        return write_atomic(path, data)
    except OSError as exc:
        raise click.ClickException(f"{error.format(path=Path(path))}: {exc}") from None


def write_png(path: Path | str, fig: Any, *, dpi: int, error: str = "cannot write {path}") -> Path:
    """Render the matplotlib figure ``fig`` and write it to ``path`` through
    :func:`write_output` (whole or not at all; one ``Error:`` line if it cannot be
    written), then close it."""
    import matplotlib.pyplot as plt

    try:
        data = figure_bytes(fig, dpi=dpi, fmt=Path(path).suffix.lstrip(".").lower() or "png")
    finally:
        plt.close(fig)
    return write_output(path, data, error=error)


def write_json(path: Path | str | None, doc: dict[str, Any]) -> None:
    """Write ``doc`` to ``path`` (parents created, whole or not at all: :func:`write_output`;
    nothing when ``path`` is None) and say so; a path that cannot be written is a clear
    error, not a traceback."""
    if path is None:
        return
    click.echo(f"wrote {write_output(path, json_text(doc, indent=2) + chr(10))}")


@contextmanager
def progress_bar(description: str, total: int | None, **tqdm_options: Any) -> Iterator[Any]:
    """A tqdm bar for ``total`` steps; yields its ``update`` (call it with the steps done)."""
    from tqdm import tqdm

    with tqdm(total=total, desc=description, **tqdm_options) as bar:
        yield bar.update


def uji_data_options(
    *, test_help: str, split_help: str = "Held-out split of --train (ignored with --test)."
) -> Callable[[F], F]:
    """``--train``, ``--test``, ``--split`` and ``--test-fraction`` of the UJIIndoorLoc
    evaluations (parameters ``train_path``, ``test_path``, ``split_kind``,
    ``test_fraction``)."""
    options = [
        click.option(
            "--train",
            "train_path",
            type=click.Path(exists=True, dir_okay=False, path_type=Path),
            default=None,
            help="UJIIndoorLoc-format training CSV(.gz) "
            "[default: $OIL_DATA_DIR/ujiindoorloc/trainingData.csv.gz].",
        ),
        click.option(
            "--test",
            "test_path",
            type=click.Path(exists=True, dir_okay=False, path_type=Path),
            default=None,
            help=test_help,
        ),
        click.option(
            "--split",
            "split_kind",
            type=click.Choice(["user", "phone", "time"]),
            default="user",
            show_default=True,
            help=split_help,
        ),
        click.option(
            "--test-fraction", type=click.FloatRange(0.05, 0.5), default=0.25, show_default=True
        ),
    ]

    def apply(f: F) -> F:
        for option in reversed(options):
            f = option(f)
        return f

    return apply
