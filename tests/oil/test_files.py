"""Output files whole or not at all (oil/files.py): a write or a render that fails leaves
the previous file as it was and no temporary file beside it."""

from __future__ import annotations

import errno
import os

import matplotlib
import pytest

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402

from oil.files import figure_bytes, write_atomic, write_figure  # noqa: E402

PNG = b"\x89PNG\r\n\x1a\n"


def _figure():
    fig, ax = plt.subplots(figsize=(2, 2))
    ax.plot([0, 1, 2], [2, 0, 1])
    return fig


def test_a_figure_replaces_the_old_file_whole(tmp_path):
    out = tmp_path / "figs" / "f.png"
    write_atomic(out, b"old")
    fig = _figure()
    assert write_figure(fig, out, dpi=40) == out
    assert out.read_bytes() == figure_bytes(fig, dpi=40)
    assert out.read_bytes().startswith(PNG)
    assert [p.name for p in out.parent.iterdir()] == ["f.png"]
    plt.close(fig)


def test_the_format_follows_the_suffix(tmp_path):
    fig = _figure()
    assert write_figure(fig, tmp_path / "f.svg", dpi=40).read_bytes().lstrip().startswith(b"<?xml")
    assert write_figure(fig, tmp_path / "f", dpi=40).read_bytes().startswith(PNG)
    plt.close(fig)


def test_a_failing_write_leaves_the_old_file(tmp_path, monkeypatch):
    out = tmp_path / "f.png"
    out.write_bytes(b"old figure")

    class Full:
        """A file that takes a part of the figure, then the disk is full."""

        def __init__(self, path, mode):
            self.fh = open(path, mode)  # noqa: SIM115

        def __enter__(self):
            return self

        def __exit__(self, *exc):
            self.fh.close()

        def write(self, data):
            self.fh.write(data[:100])
            raise OSError(errno.ENOSPC, "No space left on device")

    monkeypatch.setattr("oil.files.open", Full, raising=False)
    fig = _figure()
    with pytest.raises(OSError, match="No space left"):
        write_figure(fig, out, dpi=40)
    assert out.read_bytes() == b"old figure"
    assert [p.name for p in tmp_path.iterdir()] == ["f.png"]
    plt.close(fig)


def test_an_interrupted_rename_leaves_the_old_file(tmp_path, monkeypatch):
    out = tmp_path / "f.png"
    out.write_bytes(b"old figure")

    def interrupted(src, dst):
        raise KeyboardInterrupt  # Ctrl-C between writing and renaming

    monkeypatch.setattr(os, "replace", interrupted)
    fig = _figure()
    with pytest.raises(KeyboardInterrupt):
        write_figure(fig, out, dpi=40)
    assert out.read_bytes() == b"old figure"
    assert [p.name for p in tmp_path.iterdir()] == ["f.png"]
    plt.close(fig)


def test_a_figure_that_cannot_be_drawn_leaves_the_old_file(tmp_path):
    out = tmp_path / "f.png"
    out.write_bytes(b"old figure")
    fig = _figure()
    fig.axes[0].set_title(r"$\frac{$")  # mathtext that fails when drawn
    with pytest.raises(ValueError):
        write_figure(fig, out, dpi=40)
    assert out.read_bytes() == b"old figure"
    assert [p.name for p in tmp_path.iterdir()] == ["f.png"]
    plt.close(fig)
