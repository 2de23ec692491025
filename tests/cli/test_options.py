"""The CLI's one output writer: an output file is written whole or not at all."""

from __future__ import annotations

import os
import subprocess
import sys
from pathlib import Path

import click
import pytest

from cli.options import write_json, write_output, write_png

ROOT = Path(__file__).resolve().parents[2]

_CUT_SHORT = """
import os, resource, signal
import click
from cli.options import write_json
signal.signal(signal.SIGXFSZ, signal.SIG_IGN)  # a write past the limit fails with EFBIG
resource.setrlimit(resource.RLIMIT_FSIZE, (4096, 4096))  # the disk is full after 4 KiB

@click.command()
def main():
    write_json(os.environ["OUT"], {"rows": list(range(10000))})

main()
"""


_PNG_CUT_SHORT = """
import os, resource, signal
import click, matplotlib
matplotlib.use("Agg")
import matplotlib.pyplot as plt
from cli.options import write_png
signal.signal(signal.SIGXFSZ, signal.SIG_IGN)

@click.command()
def main():
    fig, ax = plt.subplots(figsize=(6, 4))
    ax.plot(range(100), [i * i % 17 for i in range(100)])
    resource.setrlimit(resource.RLIMIT_FSIZE, (4096, 4096))  # the disk is full after 4 KiB
    write_png(os.environ["OUT"], fig, dpi=100)

main()
"""


def _run_cut_short(script: str, out: Path) -> None:
    """Run ``script`` writing ``out`` in a child; it must fail with one ``Error:`` line."""
    r = subprocess.run(
        [sys.executable, "-c", script],
        env={**os.environ, "OUT": str(out)},
        capture_output=True,
        text=True,
        cwd=ROOT,
        timeout=60,
    )
    assert r.returncode == 1, r.stderr
    assert r.stderr.startswith(f"Error: cannot write {out}: ") and "Traceback" not in r.stderr


def test_a_png_cut_short_leaves_the_old_figure_and_no_temporary(tmp_path):
    out = tmp_path / "fig.png"
    out.write_bytes(b"old figure")
    _run_cut_short(_PNG_CUT_SHORT, out)
    assert out.read_bytes() == b"old figure"  # savefig in place left the first 4 KiB
    assert [p.name for p in tmp_path.iterdir()] == ["fig.png"]


def test_an_unwritable_png_is_one_error_and_the_figure_is_closed(tmp_path):
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    (tmp_path / "file").write_text("")
    fig, _ = plt.subplots()
    with pytest.raises(click.ClickException, match=r"^cannot write .*a\.png: "):
        write_png(tmp_path / "file" / "a.png", fig, dpi=50)
    assert not plt.fignum_exists(fig.number)
    fig, _ = plt.subplots()
    assert write_png(tmp_path / "ok" / "a.png", fig, dpi=50).read_bytes()[:4] == b"\x89PNG"
    assert not plt.fignum_exists(fig.number)


def test_an_output_cut_short_leaves_the_old_file_and_no_temporary(tmp_path):
    out = tmp_path / "metrics.json"
    out.write_text('{"old": true}\n')
    _run_cut_short(_CUT_SHORT, out)
    # it was truncated and left half-written (the first 4,096 bytes of the new JSON)
    assert out.read_text() == '{"old": true}\n'
    assert [p.name for p in tmp_path.iterdir()] == ["metrics.json"]


def test_an_interrupted_write_keeps_the_old_file(tmp_path, monkeypatch):
    out = tmp_path / "run.geojson"
    out.write_text("old")

    def interrupted(src, dst):
        raise KeyboardInterrupt  # Ctrl-C between writing and renaming

    monkeypatch.setattr(os, "replace", interrupted)
    with pytest.raises(KeyboardInterrupt):
        write_output(out, "new " * 1000)
    assert out.read_text() == "old" and [p.name for p in tmp_path.iterdir()] == ["run.geojson"]


def test_an_unwritable_output_is_one_error_naming_it(tmp_path):
    (tmp_path / "file").write_text("")
    with pytest.raises(click.ClickException, match=r"^imported, but cannot write .*x\.json: "):
        write_output(tmp_path / "file" / "x.json", "{}", error="imported, but cannot write {path}")
    write_json(tmp_path / "new" / "m.json", {"x": float("nan")})
    assert (tmp_path / "new" / "m.json").read_text() == '{\n  "x": null\n}\n'
