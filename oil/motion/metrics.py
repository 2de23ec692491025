"""Frame-level classification metrics (thesis §6.5.1, Eq. 6.3-6.5).

Precision, recall and F-measure per class, with or without the thesis's misalignment
compensation: a frame's prediction counts as correct if the same class occurs among the
true labels within ``tolerance`` (2) frames of it. Overall figures are weighted by the
true class frequency (the thesis's overall figure) and macro-averaged over the classes
present in the truth. Unlabelled true frames (``""``) are excluded from scoring (and are
never a match for compensation).
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import numpy as np

from oil.motion.labels import UNLABELLED


def compensate(true: np.ndarray, pred: np.ndarray, tolerance: int = 2) -> np.ndarray:
    """Effective truth: ``pred[i]`` wherever it occurs in ``true[i-tol : i+tol+1]``.

    This forgives predictions that are off by a few frames at a class boundary.

    Parameters
    ----------
    true : numpy.ndarray
        True frame labels (``""`` unlabelled, never matched).
    pred : numpy.ndarray
        Predicted frame labels, same length.
    tolerance : int
        Misalignment in frames that still counts as correct (0 disables compensation).

    Returns
    -------
    numpy.ndarray of object
        The truth with matched frames replaced by the prediction.

    Examples
    --------
    >>> compensate(["a", "a", "b", "b"], ["a", "b", "b", "b"], tolerance=1).tolist()
    ['a', 'b', 'b', 'b']
    """
    true = np.asarray(true, dtype=object)
    pred = np.asarray(pred, dtype=object)
    if tolerance <= 0 or len(true) == 0:
        return true.copy()
    n = len(true)
    hit = np.zeros(n, dtype=bool)
    for k in range(-tolerance, tolerance + 1):
        lo, hi = max(0, -k), min(n, n - k)
        src = true[lo + k : hi + k]
        hit[lo:hi] |= (src == pred[lo:hi]) & (src != UNLABELLED)
    out = true.copy()
    keep = true != UNLABELLED
    out[hit & keep] = pred[hit & keep]
    return out


@dataclass(frozen=True)
class Scores:
    """Per-class precision, recall and F-measure with the confusion matrix they come from.

    Attributes
    ----------
    classes : tuple of str
        Row/column order of ``confusion`` (truth classes by frequency, then predicted-only).
    confusion : numpy.ndarray
        Frame counts, rows true and columns predicted.
    precision, recall, f : numpy.ndarray
        Per-class figures in ``classes`` order.
    support : numpy.ndarray
        True (uncompensated) frames per class.

    Examples
    --------
    >>> s = scores(["a", "a", "b", "b"], ["a", "b", "b", "b"])
    >>> s.classes, s.f.round(3).tolist(), round(s.weighted("f"), 3), s.accuracy
    (('a', 'b'), [0.667, 0.8], 0.733, 0.75)
    """

    classes: tuple[str, ...]  # row/column order of ``confusion`` (truth classes first)
    confusion: np.ndarray  # rows = true, cols = predicted
    precision: np.ndarray
    recall: np.ndarray
    f: np.ndarray
    support: np.ndarray  # true frames per class

    @property
    def present(self) -> np.ndarray:
        return self.support > 0

    def weighted(self, which: str = "f") -> float:
        v = getattr(self, which)
        w = self.support.astype(float)
        return float((v * w).sum() / max(w.sum(), 1))

    def macro(self, which: str = "f") -> float:
        v = getattr(self, which)[self.present]
        return float(v.mean()) if v.size else 0.0

    @property
    def accuracy(self) -> float:
        return float(np.trace(self.confusion) / max(self.confusion.sum(), 1))


def confusion(
    true: np.ndarray, pred: np.ndarray, classes: tuple[str, ...] | None = None
) -> tuple[tuple[str, ...], np.ndarray]:
    """Confusion matrix over labelled frames; ``classes`` sorted by true frequency.

    Parameters
    ----------
    true : numpy.ndarray
        True frame labels; unlabelled (``""``) frames are left out.
    pred : numpy.ndarray
        Predicted frame labels, same length.
    classes : tuple of str, optional
        Class order; predictions outside it are not counted. By default the truth's
        classes by decreasing frequency, then the predicted-only ones sorted.

    Returns
    -------
    classes : tuple of str
        The row/column order.
    matrix : numpy.ndarray
        Frame counts, shape (k, k), rows true and columns predicted.

    Examples
    --------
    >>> classes, cm = confusion(["a", "a", "b", ""], ["a", "b", "b", "a"])
    >>> classes, cm.tolist()
    (('a', 'b'), [[1, 1], [0, 1]])
    """
    true = np.asarray(true, dtype=object)
    pred = np.asarray(pred, dtype=object)
    m = true != UNLABELLED
    t, p = true[m], pred[m]
    if classes is None:
        tv, tc = np.unique(t.astype(str), return_counts=True) if len(t) else ([], [])
        order = [str(c) for _, c in sorted(zip(-np.asarray(tc), np.asarray(tv), strict=True))]
        extra = sorted(set(p.astype(str).tolist()) - set(order))
        classes = tuple(order + extra)
    index = {c: i for i, c in enumerate(classes)}
    k = len(classes)
    ti = np.array([index[c] for c in t], dtype=np.int64)
    pi = np.array([index.get(c, -1) for c in p], dtype=np.int64)
    ok = pi >= 0
    cm = np.bincount(ti[ok] * k + pi[ok], minlength=k * k).reshape(k, k)
    return classes, cm


def scores(
    true: np.ndarray, pred: np.ndarray, tolerance: int = 0, classes: tuple[str, ...] | None = None
) -> Scores:
    """Per-class precision/recall/F (Eq. 6.3-6.5); ``tolerance=2`` for compensated.

    Parameters
    ----------
    true : numpy.ndarray
        True frame labels.
    pred : numpy.ndarray
        Predicted frame labels, same length.
    tolerance : int
        Misalignment compensation in frames (:func:`compensate`); 0 for none.
    classes : tuple of str, optional
        Class order (see :func:`confusion`).

    Returns
    -------
    Scores
        The per-class figures; support counts the uncompensated truth.

    Examples
    --------
    >>> true, pred = ["a", "a", "b", "b"], ["a", "b", "b", "b"]
    >>> scores(true, pred).recall.tolist(), scores(true, pred, tolerance=1).recall.tolist()
    ([0.5, 1.0], [1.0, 1.0])
    """
    if len(true) != len(pred):
        raise ValueError(f"true has {len(true)} frames, pred {len(pred)}")
    eff = compensate(true, pred, tolerance) if tolerance else np.asarray(true, dtype=object)
    if classes is None:
        classes, _ = confusion(true, pred)
    classes, cm = confusion(eff, pred, classes)
    tp = np.diag(cm).astype(float)
    pred_n = cm.sum(axis=0).astype(float)
    true_n = cm.sum(axis=1).astype(float)
    with np.errstate(invalid="ignore", divide="ignore"):
        prec = np.where(pred_n > 0, tp / pred_n, 0.0)
        rec = np.where(true_n > 0, tp / true_n, 0.0)
        f = np.where(prec + rec > 0, 2 * prec * rec / (prec + rec), 0.0)
    # support from the uncompensated truth so both figures weight classes identically
    _, cm0 = confusion(true, pred, classes)
    return Scores(classes, cm, prec, rec, f, cm0.sum(axis=1))


def report(true: np.ndarray, pred: np.ndarray, tolerance: int = 2) -> dict[str, Any]:
    """The evaluation JSON block: compensated and uncompensated, weighted and macro.

    Parameters
    ----------
    true : numpy.ndarray
        True frame labels.
    pred : numpy.ndarray
        Predicted frame labels, same length.
    tolerance : int
        Misalignment compensation in frames for the compensated figures.

    Returns
    -------
    dict
        Overall figures (``f_compensated``, ``f_uncompensated``, ``f_macro``,
        ``accuracy``, ...), ``per_class`` figures, the ``classes`` and the uncompensated
        ``confusion`` matrix, all JSON-serialisable.

    Examples
    --------
    >>> r = report(["a", "a", "b", "b"], ["a", "b", "b", "b"])
    >>> r["n_frames"], round(r["f_uncompensated"], 3), r["f_compensated"]
    (4, 0.733, 1.0)
    """
    s0 = scores(true, pred, 0)
    s2 = scores(true, pred, tolerance, s0.classes)
    per_class = {
        c: {
            "support": int(s0.support[i]),
            "precision": float(s2.precision[i]),
            "recall": float(s2.recall[i]),
            "f": float(s2.f[i]),
            "precision_uncompensated": float(s0.precision[i]),
            "recall_uncompensated": float(s0.recall[i]),
            "f_uncompensated": float(s0.f[i]),
        }
        for i, c in enumerate(s0.classes)
        if s0.support[i] > 0 or s0.confusion[:, i].sum() > 0
    }
    return {
        "n_frames": int(s0.support.sum()),
        "f_compensated": s2.weighted("f"),
        "f_uncompensated": s0.weighted("f"),
        "precision": s2.weighted("precision"),
        "recall": s2.weighted("recall"),
        "precision_uncompensated": s0.weighted("precision"),
        "recall_uncompensated": s0.weighted("recall"),
        "f_macro": s2.macro("f"),
        "f_macro_uncompensated": s0.macro("f"),
        "accuracy": s0.accuracy,
        "accuracy_compensated": s2.accuracy,
        "tolerance_frames": tolerance,
        "per_class": per_class,
        "classes": list(s0.classes),
        "confusion": s0.confusion.tolist(),
    }
