"""Factorised motion labels (thesis §6.1.1) and the HAPT label mapping.

A label is either a basic clause ``Principal × Lateral × Vertical`` or one Auxiliary
action (exclusive of the three components). Its string form, used by the CRF and in
files, is ``"Walking,LeftTurn,Flat"`` or ``"DoorOpen"``; an unlabelled frame is ``""``.

``Lying`` is an addition to the thesis's Principal set, needed for HAPT (the thesis's
data had no lying); everything else is the thesis's vocabulary.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path

import numpy as np

PRINCIPAL = ("Sitting", "SittingDown", "StandingUp", "Standing", "Walking", "Running", "Lying")
LATERAL = ("Straight", "LeftTurn", "RightTurn", "LeftUTurn", "RightUTurn")
VERTICAL = ("Flat", "StairUp", "StairDown", "ElevatorUp", "ElevatorDown")
AUXILIARY = ("DoorOpen", "ButtonPress")
UNLABELLED = ""


@dataclass(frozen=True, order=True)
class Motion:
    """A factorised motion label; ``auxiliary`` set means the other three are ``None``.

    Construction validates the components against the label vocabulary.

    Attributes
    ----------
    principal : str or None
        Body activity, one of ``PRINCIPAL`` (``"Walking"``, ``"Sitting"``, ...).
    lateral : str or None
        Turning, one of ``LATERAL`` (``"Straight"``, ``"LeftTurn"``, ...).
    vertical : str or None
        Height change, one of ``VERTICAL`` (``"Flat"``, ``"StairUp"``, ...).
    auxiliary : str or None
        An ``AUXILIARY`` action (``"DoorOpen"``, ``"ButtonPress"``), exclusive of the others.

    Examples
    --------
    >>> m = Motion.parse("Walking,LeftTurn,Flat")
    >>> m.principal, m.is_turn, str(m)
    ('Walking', True, 'Walking,LeftTurn,Flat')
    >>> str(Motion(auxiliary="DoorOpen"))
    'DoorOpen'
    """

    principal: str | None = None
    lateral: str | None = None
    vertical: str | None = None
    auxiliary: str | None = None

    def __post_init__(self) -> None:
        if self.auxiliary is not None:
            if self.auxiliary not in AUXILIARY:
                raise ValueError(f"auxiliary {self.auxiliary!r} not in {AUXILIARY}")
            if (self.principal, self.lateral, self.vertical) != (None, None, None):
                raise ValueError("an Auxiliary action excludes the basic components (§6.1.1)")
            return
        for value, allowed, axis in (
            (self.principal, PRINCIPAL, "principal"),
            (self.lateral, LATERAL, "lateral"),
            (self.vertical, VERTICAL, "vertical"),
        ):
            if value not in allowed:
                raise ValueError(f"{axis} {value!r} not in {allowed}")

    def __str__(self) -> str:
        if self.auxiliary is not None:
            return self.auxiliary
        return f"{self.principal},{self.lateral},{self.vertical}"

    @classmethod
    def parse(cls, text: str) -> Motion:
        """Inverse of ``str``: ``"Walking,LeftTurn,Flat"`` or ``"DoorOpen"``."""
        text = text.strip().strip("()").replace(" ", "")
        parts = text.split(",")
        if len(parts) == 1:
            return cls(auxiliary=parts[0])
        if len(parts) != 3:
            raise ValueError(f"cannot parse motion label {text!r}")
        return cls(*parts)

    @property
    def is_turn(self) -> bool:
        return self.lateral not in (None, "Straight")


def motion(principal: str, lateral: str = "Straight", vertical: str = "Flat") -> str:
    """String form of a basic clause, validated.

    Parameters
    ----------
    principal : str
        One of ``PRINCIPAL``.
    lateral : str
        One of ``LATERAL``.
    vertical : str
        One of ``VERTICAL``.

    Returns
    -------
    str
        The label as the CRF and label files use it.

    Examples
    --------
    >>> motion("Walking", vertical="StairUp")
    'Walking,Straight,StairUp'
    """
    return str(Motion(principal, lateral, vertical))


def all_labels(include_lying: bool = False) -> list[str]:
    """All 152 thesis labels (6×5×5 + 2), optionally with the Lying clauses.

    Parameters
    ----------
    include_lying : bool
        Also include the 25 ``Lying`` clauses (needed for HAPT).

    Returns
    -------
    list of str
        Every basic clause, then the auxiliary actions.

    Examples
    --------
    >>> len(all_labels()), len(all_labels(include_lying=True))
    (152, 177)
    >>> all_labels()[-2:]
    ['DoorOpen', 'ButtonPress']
    """
    principals = PRINCIPAL if include_lying else PRINCIPAL[:-1]
    out = [f"{p},{lat},{v}" for p in principals for lat in LATERAL for v in VERTICAL]
    return out + list(AUXILIARY)


def component(labels: np.ndarray | list[str], axis: str) -> np.ndarray:
    """One component (``principal``/``lateral``/``vertical``/``auxiliary``) of each label.

    Auxiliary labels yield ``""`` on the three basic axes and vice versa.

    Parameters
    ----------
    labels : numpy.ndarray or list of str
        Label strings (``""`` for unlabelled frames).
    axis : str
        The component to take.

    Returns
    -------
    numpy.ndarray of object
        The component of each label, ``""`` where it has none.

    Examples
    --------
    >>> component(["Walking,LeftTurn,Flat", "DoorOpen", ""], "lateral").tolist()
    ['LeftTurn', '', '']
    """
    out = []
    for lab in labels:
        if lab == UNLABELLED:
            out.append(UNLABELLED)
            continue
        v = getattr(Motion.parse(lab), axis)
        out.append(v or "")
    return np.array(out, dtype=object)


# HAPT activity ids (README) -> motion labels. Postural transitions map onto the thesis's
# SittingDown (towards a lower posture) and StandingUp (towards a higher one).
HAPT_NAMES = {
    1: "walking",
    2: "walking upstairs",
    3: "walking downstairs",
    4: "sitting",
    5: "standing",
    6: "lying",
    7: "stand-to-sit",
    8: "sit-to-stand",
    9: "sit-to-lie",
    10: "lie-to-sit",
    11: "stand-to-lie",
    12: "lie-to-stand",
}
HAPT_TO_MOTION = {
    1: motion("Walking"),
    2: motion("Walking", vertical="StairUp"),
    3: motion("Walking", vertical="StairDown"),
    4: motion("Sitting"),
    5: motion("Standing"),
    6: motion("Lying"),
    7: motion("SittingDown"),
    8: motion("StandingUp"),
    9: motion("SittingDown"),
    10: motion("StandingUp"),
    11: motion("SittingDown"),
    12: motion("StandingUp"),
}


def hapt_to_motion(codes: np.ndarray) -> np.ndarray:
    """Map HAPT integer labels to motion strings (``-1`` → unlabelled ``""``).

    Parameters
    ----------
    codes : numpy.ndarray
        HAPT activity ids (1-12); other values are unlabelled.

    Returns
    -------
    numpy.ndarray of object
        Motion label strings of the same shape.

    Examples
    --------
    >>> hapt_to_motion([2, 7, -1]).tolist()
    ['Walking,Straight,StairUp', 'SittingDown,Straight,Flat', '']
    """
    lut = np.array([UNLABELLED] * 13, dtype=object)
    for k, v in HAPT_TO_MOTION.items():
        lut[k] = v
    codes = np.asarray(codes, dtype=np.int64)
    out = np.full(codes.shape, UNLABELLED, dtype=object)
    ok = (codes >= 1) & (codes <= 12)
    out[ok] = lut[codes[ok]]
    return out


def write_intervals(intervals: list[tuple[float, float, str]], path: str | Path) -> None:
    """Label file: header ``start_s,end_s,label`` then one labelled interval a row.

    Parameters
    ----------
    intervals : list of tuple of (float, float, str)
        ``(start_s, end_s, label)`` of each labelled interval.
    path : str or pathlib.Path
        The CSV file to write (overwritten).

    Examples
    --------
    >>> import tempfile
    >>> from pathlib import Path
    >>> path = Path(tempfile.mkdtemp()) / "labels.csv"
    >>> write_intervals([(0.0, 2.5, "Standing,Straight,Flat")], path)
    >>> print(path.read_text(), end="")
    start_s,end_s,label
    0.0000,2.5000,"Standing,Straight,Flat"
    """
    from pathlib import Path

    rows = ["start_s,end_s,label"] + [f'{a:.4f},{b:.4f},"{lab}"' for a, b, lab in intervals]
    Path(path).write_text("\n".join(rows) + "\n")


def read_intervals(path: str | Path) -> list[tuple[float, float, str]]:
    """Inverse of :func:`write_intervals` (labels validated).

    Parameters
    ----------
    path : str or pathlib.Path
        A label file with header ``start_s,end_s,label``.

    Returns
    -------
    list of tuple of (float, float, str)
        ``(start_s, end_s, label)`` of each row.

    Examples
    --------
    >>> import tempfile
    >>> from pathlib import Path
    >>> path = Path(tempfile.mkdtemp()) / "labels.csv"
    >>> write_intervals([(1.0, 3.0, "DoorOpen")], path)
    >>> read_intervals(path)
    [(1.0, 3.0, 'DoorOpen')]
    """
    import csv
    from pathlib import Path

    out = []
    with Path(path).open(newline="") as f:
        r = csv.reader(f)
        header = next(r, None)
        if header != ["start_s", "end_s", "label"]:
            raise ValueError(f"{path}: expected header start_s,end_s,label, got {header}")
        for row in r:
            if not row:
                continue
            a, b, lab = float(row[0]), float(row[1]), row[2]
            Motion.parse(lab)
            out.append((a, b, lab))
    return out


def intervals_at(intervals: list[tuple[float, float, str]], t: np.ndarray) -> np.ndarray:
    """Label at each time ``t`` (``""`` outside every interval).

    Parameters
    ----------
    intervals : list of tuple of (float, float, str)
        ``(start_s, end_s, label)``, each half-open ``[start_s, end_s)``; later ones win.
    t : numpy.ndarray
        Times in seconds.

    Returns
    -------
    numpy.ndarray of object
        The label at each time.

    Examples
    --------
    >>> import numpy as np
    >>> intervals_at([(1.0, 2.0, "DoorOpen")], np.array([0.5, 1.0, 2.0])).tolist()
    ['', 'DoorOpen', '']
    """
    out = np.full(len(t), UNLABELLED, dtype=object)
    for a, b, lab in intervals:
        out[(t >= a) & (t < b)] = lab
    return out


# Postural transitions whose CRF label can carry the postures they connect.
TRANSITIONS = ("SittingDown", "StandingUp")
CONTEXT_SEP = "|"


def with_transition_context(labels: np.ndarray | Sequence[str]) -> np.ndarray:
    """Tag each postural-transition frame with the postures it connects.

    A frame of ``SittingDown`` or ``StandingUp`` becomes ``"<label>|<from>><to>"``, with
    the principal components of the nearest labelled non-transition frames before and
    after it (``?`` when there is none; unlabelled frames are skipped). A first-order CRF
    over these finer labels remembers which posture a transition came from and leads to
    (stand-to-sit and lie-to-sit are both "SittingDown"/"StandingUp" otherwise), so the
    transitions' own signatures constrain the static postures around them.
    :func:`strip_context` maps the labels back.

    Parameters
    ----------
    labels : array-like of str
        Frame labels as :func:`motion` writes them (``""`` for unlabelled frames).

    Returns
    -------
    numpy.ndarray of object
        The same labels, the transition frames with their ``|<from>><to>`` context.

    Examples
    --------
    >>> from oil.motion.labels import motion
    >>> lab = [motion("Standing"), motion("SittingDown"), "", motion("Sitting")]
    >>> with_transition_context(lab)[1]
    'SittingDown,Straight,Flat|Standing>Sitting'
    >>> strip_context(with_transition_context(lab)).tolist() == lab
    True
    """
    lab = np.asarray(labels, dtype=object)
    n = len(lab)
    if n == 0:
        return lab.copy()
    principal = np.array([str(x).split(",", 1)[0] for x in lab], dtype=object)
    trans = np.isin(principal, TRANSITIONS)
    anchor = (lab != UNLABELLED) & ~trans
    idx = np.arange(n)
    prev = np.where(anchor, idx, -1)
    np.maximum.accumulate(prev, out=prev)
    nxt = np.where(anchor, idx, n)
    nxt = np.minimum.accumulate(nxt[::-1])[::-1]
    src = np.append(principal, "?")[np.where(prev >= 0, prev, n)]
    dst = np.append(principal, "?")[nxt]
    out = lab.copy()
    out[trans] = lab[trans] + CONTEXT_SEP + src[trans] + ">" + dst[trans]
    return out


def strip_context(labels: np.ndarray | Sequence[str]) -> np.ndarray:
    """Public labels from contextual ones (the inverse of :func:`with_transition_context`).

    Parameters
    ----------
    labels : array-like of str
        Labels, some of them with a ``|<from>><to>`` context.

    Returns
    -------
    numpy.ndarray of object
        The labels without their context.

    Examples
    --------
    >>> strip_context(["StandingUp,Straight,Flat|Lying>Sitting"]).tolist()
    ['StandingUp,Straight,Flat']
    """
    return np.array([str(x).split(CONTEXT_SEP, 1)[0] for x in labels], dtype=object)
