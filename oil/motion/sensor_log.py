"""The canonical sensor log: timestamped streams, each at its own rate.

A :class:`SensorLog` holds up to four physical streams (thesis Table 5.1) plus optional
extras (for example the mall traces' rotation vector, used only for ground truth):

=========  ===========  ======  =====================================
stream     unit         shape   note
=========  ===========  ======  =====================================
acc        m/s²         (n, 3)  specific force, device axes (required)
gyro       rad/s        (n, 3)  angular velocity, device axes
mag        µT           (n, 3)  magnetic field, device axes
pressure   hPa          (n, 1)  barometric pressure
=========  ===========  ======  =====================================

Times are seconds (float64) on any common origin and must be strictly increasing and
finite; values must be finite. Violations raise :class:`SensorLogError` naming the stream,
the problem and the first offending index. A missing stream is simply ``None``: the
features that need it are disabled (see :mod:`oil.motion.features`).

CSV form (``write_csv`` / ``read_csv``): a first line ``# oil-sensor-log v1``, optional
further ``# key: value`` metadata lines, a header ``t_s,sensor,v0,v1,v2`` and one row per
sample, ``sensor`` among ``acc gyro mag pressure`` or an extra's name; unused value
columns are left empty. Rows of different sensors may be interleaved in any order; each
sensor's own rows must be in time order.
"""

from __future__ import annotations

import csv
import io
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

SENSORS = ("acc", "gyro", "mag", "pressure")
_DIMS = {"acc": 3, "gyro": 3, "mag": 3, "pressure": 1}
CSV_MAGIC = "# oil-sensor-log v1"


class SensorLogError(ValueError):
    """A sensor log (or its file) is malformed; the message names the problem.

    Examples
    --------
    >>> import numpy as np
    >>> SensorLog(Stream(np.array([0.0, 0.0]), np.zeros((2, 3))))  # doctest: +ELLIPSIS
    Traceback (most recent call last):
    ...
    oil.motion.sensor_log.SensorLogError: acc: timestamps not strictly increasing at index 1 ...
    """


@dataclass(frozen=True)
class Stream:
    """One sensor stream: times ``t`` (n,) in seconds and ``values`` (n, k).

    Attributes
    ----------
    t : numpy.ndarray
        Sample times (s), shape (n,).
    values : numpy.ndarray
        Samples, shape (n, k).

    Examples
    --------
    >>> import numpy as np
    >>> s = Stream(np.arange(0, 1, 0.02), np.zeros((50, 3)))
    >>> len(s), round(s.rate_hz)
    (50, 50)
    """

    t: np.ndarray
    values: np.ndarray

    @property
    def rate_hz(self) -> float:
        """Median sampling rate."""
        if len(self.t) < 2:
            return 0.0
        return float(1.0 / np.median(np.diff(self.t)))

    def __len__(self) -> int:
        return len(self.t)


def _check_stream(name: str, s: Stream, dim: int | None) -> Stream:
    t = np.asarray(s.t, dtype=np.float64).reshape(-1)
    v = np.asarray(s.values, dtype=np.float64)
    if v.ndim == 1:
        v = v[:, None]
    if v.ndim != 2 or v.shape[0] != t.shape[0]:
        raise SensorLogError(
            f"{name}: values shape {v.shape} does not match {t.shape[0]} timestamps"
        )
    if dim is not None and v.shape[1] != dim:
        raise SensorLogError(f"{name}: expected {dim} value columns, got {v.shape[1]}")
    if t.size == 0:
        raise SensorLogError(f"{name}: stream is empty (use None for a missing sensor)")
    bad_t = ~np.isfinite(t)
    if bad_t.any():
        i = int(np.argmax(bad_t))
        raise SensorLogError(f"{name}: timestamp at index {i} is not finite ({t[i]})")
    bad_v = ~np.isfinite(v).all(axis=1)
    if bad_v.any():
        i = int(np.argmax(bad_v))
        raise SensorLogError(f"{name}: value at index {i} (t={t[i]:.3f} s) is NaN or infinite")
    d = np.diff(t)
    if (d <= 0).any():
        i = int(np.argmax(d <= 0)) + 1
        raise SensorLogError(
            f"{name}: timestamps not strictly increasing at index {i} "
            f"(t={t[i]:.6f} s after {t[i - 1]:.6f} s)"
        )
    return Stream(t, v)


@dataclass(frozen=True)
class SensorLog:
    """A validated multi-rate sensor log. ``acc`` is required; others may be ``None``.

    Construction converts the streams to float64 and checks them (:class:`SensorLogError`).

    Attributes
    ----------
    acc : Stream
        Accelerometer (m/s², 3 columns).
    gyro, mag : Stream or None
        Gyroscope (rad/s) and magnetometer (µT), 3 columns each.
    pressure : Stream or None
        Barometer (hPa, 1 column).
    extras : dict of str to Stream
        Further named streams (e.g. a rotation vector), checked but of any width.
    meta : dict of str to str
        Free-form metadata, kept in the CSV header.

    Examples
    --------
    >>> import numpy as np
    >>> t = np.arange(0, 2, 0.02)
    >>> log = SensorLog(Stream(t, np.zeros((100, 3))), gyro=Stream(t, np.zeros((100, 3))))
    >>> log.present, round(log.duration, 2), log.slice(0.5, 1.0).present
    (('acc', 'gyro'), 1.98, ('acc', 'gyro'))
    >>> log.without("gyro").present
    ('acc',)
    """

    acc: Stream
    gyro: Stream | None = None
    mag: Stream | None = None
    pressure: Stream | None = None
    extras: dict[str, Stream] = field(default_factory=dict)
    meta: dict[str, str] = field(default_factory=dict)

    def __post_init__(self) -> None:
        if self.acc is None:
            raise SensorLogError("acc: the accelerometer stream is required")
        for name in SENSORS:
            s = getattr(self, name)
            if s is not None:
                object.__setattr__(self, name, _check_stream(name, s, _DIMS[name]))
        extras = {k: _check_stream(k, v, None) for k, v in self.extras.items()}
        object.__setattr__(self, "extras", extras)

    @property
    def t0(self) -> float:
        return float(self.acc.t[0])

    @property
    def t1(self) -> float:
        return float(self.acc.t[-1])

    @property
    def duration(self) -> float:
        return self.t1 - self.t0

    @property
    def present(self) -> tuple[str, ...]:
        """Names of the physical sensors present."""
        return tuple(n for n in SENSORS if getattr(self, n) is not None)

    def slice(self, t_start: float, t_end: float) -> SensorLog:
        """Samples with ``t_start <= t < t_end`` (streams left empty become ``None``)."""

        def cut(s: Stream | None) -> Stream | None:
            if s is None:
                return None
            m = (s.t >= t_start) & (s.t < t_end)
            return Stream(s.t[m], s.values[m]) if m.any() else None

        acc = cut(self.acc)
        if acc is None:
            raise SensorLogError(f"acc: no samples in [{t_start}, {t_end})")
        extras = {k: c for k, v in self.extras.items() if (c := cut(v)) is not None}
        return SensorLog(
            acc, cut(self.gyro), cut(self.mag), cut(self.pressure), extras, dict(self.meta)
        )

    def without(self, *sensors: str) -> SensorLog:
        """The same log with the named sensors removed (``acc`` cannot be removed)."""
        kw = {n: (None if n in sensors else getattr(self, n)) for n in SENSORS[1:]}
        return SensorLog(self.acc, extras=dict(self.extras), meta=dict(self.meta), **kw)


def write_csv(log: SensorLog, path: str | Path) -> None:
    """Write ``log`` in the documented CSV form.

    Parameters
    ----------
    log : SensorLog
        The log to write, extras and metadata included.
    path : str or pathlib.Path
        The file to write (overwritten).

    Examples
    --------
    >>> import tempfile
    >>> import numpy as np
    >>> path = Path(tempfile.mkdtemp()) / "log.csv"
    >>> log = SensorLog(Stream(np.array([0.0, 0.02]), np.zeros((2, 3))), meta={"phone": "x"})
    >>> write_csv(log, path)
    >>> print(path.read_text(), end="")
    # oil-sensor-log v1
    # phone: x
    t_s,sensor,v0,v1,v2
    0.000000,acc,0,0,0
    0.020000,acc,0,0,0
    """
    buf = io.StringIO()
    buf.write(CSV_MAGIC + "\n")
    for k, v in log.meta.items():
        buf.write(f"# {k}: {v}\n")
    buf.write("t_s,sensor,v0,v1,v2\n")
    streams = [(n, getattr(log, n)) for n in SENSORS] + list(log.extras.items())
    for name, s in streams:
        if s is None:
            continue
        k = s.values.shape[1]
        cols = [np.char.mod("%.6f", s.t), np.full(len(s.t), name)]
        cols += [np.char.mod("%.7g", s.values[:, j]) for j in range(k)]
        cols += [np.full(len(s.t), "")] * max(0, 3 - k)
        buf.writelines(",".join(r) + "\n" for r in zip(*cols, strict=True))
    Path(path).write_text(buf.getvalue())


def read_csv(path: str | Path) -> SensorLog:
    """Read a log written by :func:`write_csv` (or by hand in that form).

    Parameters
    ----------
    path : str or pathlib.Path
        A CSV sensor log.

    Returns
    -------
    SensorLog
        The validated log; unknown sensor names become extras.

    Examples
    --------
    >>> import tempfile
    >>> path = Path(tempfile.mkdtemp()) / "log.csv"
    >>> _ = path.write_text("# oil-sensor-log v1\\nt_s,sensor,v0,v1,v2\\n"
    ...                     "0.0,acc,0,0,9.8\\n0.0,pressure,1013.2,,\\n0.02,acc,0,0,9.8\\n")
    >>> log = read_csv(path)
    >>> log.present, len(log.acc), log.pressure.values.tolist()
    (('acc', 'pressure'), 2, [[1013.2]])
    """
    text = Path(path).read_text()
    lines = text.splitlines()
    if not lines or lines[0].strip() != CSV_MAGIC:
        raise SensorLogError(f"{path}: not an OIL sensor log (first line must be {CSV_MAGIC!r})")
    meta: dict[str, str] = {}
    body_start = 1
    for i, line in enumerate(lines[1:], start=1):
        if line.startswith("#"):
            if ":" in line:
                k, v = line[1:].split(":", 1)
                meta[k.strip()] = v.strip()
            continue
        body_start = i
        break
    reader = csv.reader(lines[body_start + 1 :])
    data: dict[str, tuple[list[float], list[list[float]]]] = {}
    for lineno, row in enumerate(reader, start=body_start + 2):
        if not row:
            continue
        try:
            t = float(row[0])
            vals = [float(x) for x in row[2:] if x != ""]
        except (ValueError, IndexError) as e:
            raise SensorLogError(f"{path}:{lineno}: cannot parse row {row!r}") from e
        ts, vs = data.setdefault(row[1], ([], []))
        ts.append(t)
        vs.append(vals)
    streams: dict[str, Stream] = {}
    for name, (ts, vs) in data.items():
        widths = {len(v) for v in vs}
        if len(widths) != 1:
            raise SensorLogError(f"{path}: sensor {name!r} rows have differing widths {widths}")
        streams[name] = Stream(np.array(ts), np.array(vs))
    if "acc" not in streams:
        raise SensorLogError(f"{path}: no 'acc' rows (the accelerometer stream is required)")
    extras = {k: v for k, v in streams.items() if k not in SENSORS}
    return SensorLog(
        streams["acc"],
        streams.get("gyro"),
        streams.get("mag"),
        streams.get("pressure"),
        extras,
        meta,
    )
