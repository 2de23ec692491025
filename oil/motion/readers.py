"""Readers of real recordings into :class:`~oil.motion.sensor_log.SensorLog`.

- HAPT (``hapt.npz``, see the data README): acceleration in g is converted to m/s²;
  each recording becomes one log, with per-sample motion labels (:mod:`oil.motion.labels`).
- ILC mall traces (``*.txt.gz``): accelerometer, gyroscope and magnetometer (calibrated
  variants), plus the rotation vector and the ground-truth waypoints as extras
  ``rotvec`` (x, y, z[, w]) and ``waypoint`` (x, y metres). Time starts at 0 s.
"""

from __future__ import annotations

import gzip
from collections.abc import Iterator
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from oil.motion.labels import hapt_to_motion
from oil.motion.preprocess import GRAVITY
from oil.motion.sensor_log import SensorLog, SensorLogError, Stream


@dataclass(frozen=True)
class Recording:
    """A log with per-sample labels (``""`` = unlabelled) and who recorded it."""

    log: SensorLog
    sample_labels: np.ndarray  # (n_acc,) motion strings on the acc clock
    person: int
    name: str


def read_hapt(path: str | Path, people: set[int] | None = None) -> list[Recording]:
    """All recordings of ``path`` (HAPT layout), optionally only those of ``people``."""
    path = Path(path)
    try:
        d = np.load(path)
        acc, gyro, label = d["acc"], d["gyro"], d["label"]
        user, start, rate = d["user"], d["start"], float(d["rate_hz"])
    except (OSError, KeyError, ValueError) as e:
        raise SensorLogError(f"{path}: not a HAPT-layout .npz file ({e})") from e
    if len(start) != len(user) + 1:
        raise SensorLogError(f"{path}: 'start' must have one more entry than 'user'")
    out = []
    for i, person in enumerate(user.tolist()):
        if people is not None and person not in people:
            continue
        a, b = int(start[i]), int(start[i + 1])
        t = np.arange(b - a) / rate
        log = SensorLog(
            Stream(t, acc[a:b].astype(np.float64) * GRAVITY),
            Stream(t, gyro[a:b].astype(np.float64)),
            meta={"source": "hapt", "person": str(person), "recording": str(i)},
        )
        out.append(Recording(log, hapt_to_motion(label[a:b]), int(person), f"hapt-{i:02d}"))
    return out


_ILC_TYPES = {
    "TYPE_ACCELEROMETER": ("acc", 3),
    "TYPE_GYROSCOPE": ("gyro", 3),
    "TYPE_MAGNETIC_FIELD": ("mag", 3),
    "TYPE_ROTATION_VECTOR": ("rotvec", 3),
    "TYPE_WAYPOINT": ("waypoint", 2),
}


def _dedupe(t: np.ndarray, v: np.ndarray) -> Stream:
    order = np.argsort(t, kind="stable")
    t, v = t[order], v[order]
    keep = np.concatenate([[True], np.diff(t) > 0])
    return Stream(t[keep], v[keep])


def read_ilc_trace(path: str | Path) -> SensorLog:
    """One mall trace (``.txt`` or ``.txt.gz``) as a log with ``rotvec``/``waypoint`` extras."""
    path = Path(path)
    opener = gzip.open if path.suffix == ".gz" else open
    rows: dict[str, tuple[list[float], list[list[float]]]] = {}
    meta: dict[str, str] = {"source": "ilc", "file": path.name}
    with opener(path, "rt", encoding="utf-8", errors="replace") as f:
        for line in f:
            if line.startswith("#"):
                for kv in line[1:].split("\t"):
                    if ":" in kv:
                        k, v = kv.split(":", 1)
                        if k.strip() in ("Model", "FloorName", "SiteID"):
                            meta[k.strip()] = v.strip()
                continue
            parts = line.rstrip("\n").split("\t")
            if len(parts) < 3 or parts[1] not in _ILC_TYPES:
                continue
            name, n_vals = _ILC_TYPES[parts[1]]
            try:
                t = float(parts[0]) / 1000.0
                vals = [float(x) for x in parts[2 : 2 + n_vals]]  # rotvec: x y z (then accuracy)
            except ValueError:
                continue
            if name == "rotvec" and len(vals) == 3:
                vals.append(np.sqrt(max(0.0, 1 - sum(x * x for x in vals))))
            ts, vs = rows.setdefault(name, ([], []))
            ts.append(t)
            vs.append(vals)
    if "acc" not in rows:
        raise SensorLogError(f"{path}: no TYPE_ACCELEROMETER lines")
    t0 = min(rows["acc"][0])
    streams = {n: _dedupe(np.array(ts) - t0, np.array(vs)) for n, (ts, vs) in rows.items()}
    extras: dict[str, Stream] = {k: streams[k] for k in ("rotvec", "waypoint") if k in streams}
    return SensorLog(streams["acc"], streams.get("gyro"), streams.get("mag"), None, extras, meta)


def ilc_trace_files(site_dir: str | Path) -> list[Path]:
    """All ``*/traces/*.txt.gz`` (or the ``*.txt.gz`` of one folder) under ``site_dir``."""
    site_dir = Path(site_dir)
    files = sorted(site_dir.glob("*/traces/*.txt*")) or sorted(site_dir.glob("traces/*.txt*"))
    return files or sorted(site_dir.glob("*.txt*"))


def iter_ilc(
    site_dir: str | Path, skipped: list[tuple[Path, str]] | None = None
) -> Iterator[tuple[Path, SensorLog]]:
    """Readable traces under ``site_dir``; unreadable ones (e.g. empty files) are skipped
    and, if ``skipped`` is given, appended to it with the reason."""
    for f in ilc_trace_files(site_dir):
        try:
            yield f, read_ilc_trace(f)
        except (SensorLogError, OSError, EOFError) as e:
            if skipped is not None:
                skipped.append((f, str(e)))
