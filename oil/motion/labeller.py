"""The CRF motion labeller (thesis §6.3, Eq. 6.1-6.2) and its streaming form.

A linear-chain CRF over 3 Hz frames, trained by CRFsuite (python-crfsuite) with L-BFGS
and elastic-net (L1 ``c1`` + L2 ``c2``) regularisation. The feature functions are the
templates of Eq. 6.2: each attribute ``<feature>@<window>=<bin>`` (a quantised feature
value for one window, :mod:`oil.motion.features`) is paired with the current label
(``δ(x_j) δ(y_c^τ)``); the attribute ``bias`` gives the state bias, and CRFsuite's
label-pair transition weights are the transition bias (``δ(x_{j-1}) δ(x_j)``). Optional
``conjunctions`` add attributes pairing two features' bins at the same window.

The model is saved as ONE zip file: ``model.crfsuite`` (the CRFsuite model bytes) and
``params.json`` (estimator parameters, feature configuration, bin edges, labels).
"""

from __future__ import annotations

import dataclasses
import io
import json
import os
import tempfile
import zipfile
from collections.abc import Sequence
from pathlib import Path
from typing import Any

import numpy as np
import pycrfsuite

from oil.motion.features import Binner, FeatureConfig, FeatureTable, attributes, extract
from oil.motion.labels import UNLABELLED, strip_context, with_transition_context
from oil.motion.preprocess import PreprocessConfig
from oil.motion.sensor_log import SensorLog, Stream

FORMAT = "oil-motion-labeller/2"
READABLE_FORMATS = ("oil-motion-labeller/1", FORMAT)  # /2 adds transition_context
# Feature options added after a model format was written: the values that reproduce the
# features such a model was trained on when its file does not name them.
_LEGACY_FEATURES: dict[str, Any] = {"log_binned": (), "rest_relative": False, "rest_change": False}


def _runs(mask: np.ndarray) -> list[tuple[int, int]]:
    """[start, end) runs where ``mask`` is true."""
    m = np.concatenate([[False], mask, [False]]).astype(np.int8)
    d = np.diff(m)
    return list(zip(np.flatnonzero(d == 1).tolist(), np.flatnonzero(d == -1).tolist(), strict=True))


class MotionLabeller:
    """Linear-chain CRF labeller of navigational motions, scikit-learn style.

    Parameters
    ----------
    c1, c2 : float, default=0.05, 0.3
        L1 and L2 regularisation (CRFsuite L-BFGS).
    max_iterations : int, default=150
    feature_config : FeatureConfig, optional
        Frames, windows, bins and feature set (defaults: Table 6.1 + extensions).
    conjunctions : sequence of (str, str), default=()
        Base feature-name pairs whose bins are conjoined at every shared window.
    transition_context : bool, default=False
        Train the CRF on postural transitions tagged with the postures they connect
        (:func:`oil.motion.labels.with_transition_context`); predictions and marginals
        are given in the public labels.

    Examples
    --------
    >>> import numpy as np
    >>> from oil.motion.features import frame_centres
    >>> from oil.motion.sensor_log import SensorLog, Stream
    >>> t = np.arange(0, 20, 0.02)  # 10 s standing, then 10 s of 2 Hz gait
    >>> acc = np.tile([0.0, 0.0, 9.81], (len(t), 1))
    >>> acc[t >= 10, 2] += 3.0 * np.sin(2 * np.pi * 2.0 * t[t >= 10])
    >>> log = SensorLog(Stream(t, acc))
    >>> ft = frame_centres(log)  # 59 frames of 333 ms
    >>> frames = np.where(ft < 10, "Standing,Straight,Flat", "Walking,Straight,Flat")
    >>> m = MotionLabeller(max_iterations=20).fit([log], [frames])
    >>> m.classes_
    ('Standing,Straight,Flat', 'Walking,Straight,Flat')
    >>> pred = m.predict(log)
    >>> pred[5], pred[55]
    ('Standing,Straight,Flat', 'Walking,Straight,Flat')
    """

    def __init__(
        self,
        c1: float = 0.05,
        c2: float = 0.3,
        max_iterations: int = 150,
        feature_config: FeatureConfig | None = None,
        conjunctions: Sequence[tuple[str, str]] = (),
        transition_context: bool = False,
    ) -> None:
        self.c1 = c1
        self.c2 = c2
        self.max_iterations = max_iterations
        self.feature_config = feature_config
        self.conjunctions = conjunctions
        self.transition_context = transition_context

    # -- features ---------------------------------------------------------------------
    @property
    def _cfg(self) -> FeatureConfig:
        return self.feature_config or FeatureConfig()

    def features(self, log: SensorLog, hard_iron: np.ndarray | None = None) -> FeatureTable:
        """Continuous feature table of ``log``."""
        return extract(log, self._cfg, hard_iron=hard_iron)

    def _attrs(self, table: FeatureTable) -> list[list[str]]:
        bins = self.binner_.transform(table)
        rows = attributes(table.names, bins)
        if self.conjunctions:
            idx = {n: j for j, n in enumerate(table.names)}
            for a, b in self.conjunctions:
                for tau in self._cfg.windows + self._cfg.long_windows:
                    ja, jb = idx.get(f"{a}@{tau}"), idx.get(f"{b}@{tau}")
                    if ja is None or jb is None:
                        continue
                    ok = (bins[:, ja] >= 0) & (bins[:, jb] >= 0)
                    for i in np.flatnonzero(ok):
                        rows[i].append(f"{a}&{b}@{tau}={bins[i, ja]}:{bins[i, jb]}")
        return rows

    # -- fit / predict -----------------------------------------------------------------
    def fit(
        self,
        logs: Sequence[SensorLog],
        labels: Sequence[np.ndarray],
        tables: Sequence[FeatureTable] | None = None,
    ) -> MotionLabeller:
        """Train on logs with per-frame labels (``""`` = unlabelled, not trained on)."""
        if len(logs) != len(labels) or not logs:
            raise ValueError("fit needs as many label sequences as logs (at least one)")
        tables = list(tables) if tables is not None else [self.features(lg) for lg in logs]
        for tab, lab in zip(tables, labels, strict=True):
            if len(lab) != tab.n_frames:
                raise ValueError(f"label sequence has {len(lab)} frames, log has {tab.n_frames}")
        self.binner_ = Binner(self._cfg.n_bins, self._cfg.percentiles).fit(tables)
        self.feature_names_ = tables[0].names
        trainer = pycrfsuite.Trainer(verbose=False)
        seen: set[str] = set()
        for tab, lab in zip(tables, labels, strict=True):
            lab = np.asarray(lab, dtype=object)
            if self.transition_context:
                lab = with_transition_context(lab)
            attrs = self._attrs(tab)
            for a, b in _runs(lab != UNLABELLED):
                trainer.append(attrs[a:b], [str(x) for x in lab[a:b]])
                seen.update(lab[a:b].tolist())
        if not seen:
            raise ValueError("no labelled frames to train on")
        trainer.set_params(
            {
                "c1": self.c1,
                "c2": self.c2,
                "max_iterations": self.max_iterations,
                "feature.possible_transitions": True,
            }
        )
        fd, tmp = tempfile.mkstemp(suffix=".crfsuite")
        os.close(fd)
        try:
            trainer.train(tmp)
            self.model_bytes_ = Path(tmp).read_bytes()
        finally:
            os.unlink(tmp)
        self._open()
        return self

    def _open(self) -> None:
        self.tagger_ = pycrfsuite.Tagger()
        self.tagger_.open_inmemory(self.model_bytes_)
        self.crf_labels_ = tuple(sorted(self.tagger_.labels()))  # internal (contextual) labels
        self.classes_ = tuple(sorted(set(strip_context(self.crf_labels_).tolist())))

    def _check(self) -> None:
        if not hasattr(self, "tagger_"):
            raise RuntimeError("MotionLabeller is not fitted; call fit() or load() first")

    def predict_table(self, table: FeatureTable) -> np.ndarray:
        self._check()
        if table.n_frames == 0:
            return np.array([], dtype=object)
        return strip_context(self.tagger_.tag(self._attrs(table)))

    def predict(self, log: SensorLog) -> np.ndarray:
        """Viterbi label of every frame of ``log`` (strings, see :mod:`oil.motion.labels`)."""
        return self.predict_table(self.features(log))

    def predict_marginals(self, log: SensorLog) -> tuple[tuple[str, ...], np.ndarray]:
        """Per-frame marginal probabilities (n_frames, n_classes) by forward-backward."""
        self._check()
        attrs = self._attrs(self.features(log))
        self.tagger_.set(attrs)
        m = np.array(
            [[self.tagger_.marginal(c, i) for c in self.crf_labels_] for i in range(len(attrs))]
        ).reshape(len(attrs), len(self.crf_labels_))
        public = strip_context(self.crf_labels_)
        out = np.stack([m[:, public == c].sum(axis=1) for c in self.classes_], axis=1)
        return self.classes_, out

    # -- persistence -----------------------------------------------------------------
    def get_params(self) -> dict[str, Any]:
        cfg = dataclasses.asdict(self._cfg)
        return {
            "c1": self.c1,
            "c2": self.c2,
            "max_iterations": self.max_iterations,
            "feature_config": cfg,
            "conjunctions": [list(p) for p in self.conjunctions],
            "transition_context": self.transition_context,
        }

    def save(self, path: str | Path) -> None:
        """Write the fitted model as one zip file."""
        self._check()
        meta = {
            "format": FORMAT,
            "params": self.get_params(),
            "binner": self.binner_.to_dict(),
            "feature_names": list(self.feature_names_),
            "classes": list(self.classes_),
        }
        with zipfile.ZipFile(path, "w", zipfile.ZIP_DEFLATED) as z:
            z.writestr("model.crfsuite", self.model_bytes_)
            z.writestr("params.json", json.dumps(meta, indent=1))

    @classmethod
    def load(cls, path: str | Path) -> MotionLabeller:
        """Read a model written by :meth:`save`."""
        try:
            with zipfile.ZipFile(path) as z:
                meta = json.loads(z.read("params.json"))
                model = z.read("model.crfsuite")
        except (zipfile.BadZipFile, KeyError, OSError) as e:
            raise ValueError(f"{path}: not an OIL motion model ({e})") from e
        if meta.get("format") not in READABLE_FORMATS:
            raise ValueError(f"{path}: unknown model format {meta.get('format')!r}")
        p = meta["params"]
        fc = {**_LEGACY_FEATURES, **p["feature_config"]}
        fc["preprocess"] = PreprocessConfig(**fc["preprocess"])
        for k, v in fc.items():
            if isinstance(v, list):
                fc[k] = tuple(v)
        obj = cls(
            p["c1"],
            p["c2"],
            p["max_iterations"],
            FeatureConfig(**fc),
            [tuple(c) for c in p["conjunctions"]],
            bool(p.get("transition_context", False)),
        )
        obj.binner_ = Binner.from_dict(meta["binner"])
        obj.feature_names_ = tuple(meta["feature_names"])
        obj.model_bytes_ = model
        obj._open()
        return obj

    def to_bytes(self) -> bytes:
        buf = io.BytesIO()
        self.save(buf)  # type: ignore[arg-type]
        return buf.getvalue()


class StreamingLabeller:
    """On-device use: push sensor chunks, get each frame's label at most ``lag`` frames late.

    Frame ``j``'s features are final once samples up to its longest window's end
    (``max(windows)/2`` frames ahead) have arrived; its label is then emitted after
    ``lag`` further frames, from a Viterbi pass over the buffered frames (fixed-lag
    decoding). Emitted labels are never revised. The buffer keeps at most
    ``history_frames`` frames (older samples are dropped), bounding memory and work.

    Parameters
    ----------
    labeller : MotionLabeller
        A fitted labeller.
    lag : int
        Frames between a frame's features becoming final and its label being emitted.
    history_frames : int
        Most frames kept in the buffer.

    Examples
    --------
    >>> import numpy as np
    >>> from oil.motion.features import frame_centres
    >>> from oil.motion.sensor_log import SensorLog, Stream
    >>> t = np.arange(0, 20, 0.02)
    >>> acc = np.tile([0.0, 0.0, 9.81], (len(t), 1))
    >>> acc[t >= 10, 2] += 3.0 * np.sin(2 * np.pi * 2.0 * t[t >= 10])
    >>> log = SensorLog(Stream(t, acc))
    >>> ft = frame_centres(log)  # 59 frames of 333 ms
    >>> frames = np.where(ft < 10, "Standing,Straight,Flat", "Walking,Straight,Flat")
    >>> s = StreamingLabeller(MotionLabeller(max_iterations=20).fit([log], [frames]))
    >>> out = s.push(log.slice(0, 10)) + s.push(log.slice(10, 20)) + s.flush()
    >>> [j for j, _ in out] == list(range(len(ft)))
    True
    """

    def __init__(self, labeller: MotionLabeller, lag: int = 6, history_frames: int = 360):
        labeller._check()
        if lag < 0:
            raise ValueError("lag must be >= 0")
        self.labeller = labeller
        self.lag = lag
        self.history_frames = history_frames
        self._buf: dict[str, tuple[list[np.ndarray], list[np.ndarray]]] = {}
        self._t0: float | None = None  # time of frame 0 of the whole stream
        self._base = 0  # stream frame index of the buffer's first frame
        self._emitted = 0  # stream frames emitted so far

    @property
    def _look(self) -> int:
        cfg = self.labeller._cfg
        return (max(cfg.windows + cfg.long_windows) + 1) // 2 + 1

    def _log(self) -> SensorLog | None:
        if "acc" not in self._buf:
            return None
        s = {k: Stream(np.concatenate(t), np.concatenate(v)) for k, (t, v) in self._buf.items()}
        return SensorLog(s["acc"], s.get("gyro"), s.get("mag"), s.get("pressure"))

    def push(self, chunk: SensorLog) -> list[tuple[int, str]]:
        """Add a chunk (times continuing the stream); returns newly final (frame, label)."""
        if self._t0 is None:
            self._t0 = chunk.t0
        for name in ("acc", "gyro", "mag", "pressure"):
            s = getattr(chunk, name)
            if s is not None:
                ts, vs = self._buf.setdefault(name, ([], []))
                ts.append(s.t)
                vs.append(s.values)
        return self._emit(final=False)

    def flush(self) -> list[tuple[int, str]]:
        """Emit all remaining frames (end of stream)."""
        return self._emit(final=True)

    def _emit(self, final: bool) -> list[tuple[int, str]]:
        log = self._log()
        if log is None:
            return []
        table = self.labeller.features(log)
        n = table.n_frames
        ready = n if final else n - self._look
        upto = ready if final else ready - self.lag
        first = self._emitted - self._base
        if upto <= first or ready <= 0:
            return []
        sub = FeatureTable(table.names, table.kinds, table.values[:ready], table.frame_t[:ready])
        labels = self.labeller.predict_table(sub)
        out = [(self._base + j, str(labels[j])) for j in range(first, upto)]
        self._emitted = self._base + upto
        self._trim()
        return out

    def _trim(self) -> None:
        fs = self.labeller._cfg.frame_s
        excess = (self._emitted - self._base) - self.history_frames
        if excess <= 0:
            return
        self._base += excess
        assert self._t0 is not None  # set by the first chunk, before any frame is emitted
        cut = self._t0 + self._base * fs
        for name, (ts, vs) in list(self._buf.items()):
            t, v = np.concatenate(ts), np.concatenate(vs)
            m = t >= cut
            if m.any():
                self._buf[name] = ([t[m]], [v[m]])
            else:
                del self._buf[name]
