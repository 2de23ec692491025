"""Frames → unit motions for the trajectory matcher (thesis §6.2, §8.2.6).

Consecutive frames with the same label are concatenated into one motion with start, end,
duration and direction. Motions shorter than a plausible minimum for their kind (for
example a two-second lift ride) are merged into a neighbour, and straight walks longer
than ``max_walk_s`` (15 s, §8.2.6) are split into near-equal pieces so that each can be
matched to an express or local edge.
"""

from __future__ import annotations

import itertools
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from oil.motion.labels import UNLABELLED, Motion


@dataclass(frozen=True)
class UnitMotion:
    """One unit motion. ``direction``: the lateral component (turns) or vertical one.

    Attributes
    ----------
    label : str
        The motion label string.
    start_s, end_s : float
        Start and end time (s).
    direction : str
        The turn, the vertical motion, the auxiliary action, or ``"Straight"``.
    yaw_change_deg : float or None
        Heading change over the motion (degrees, left positive), when known.

    Examples
    --------
    >>> m = UnitMotion("Walking,LeftTurn,Flat", 2.0, 3.5, "LeftTurn")
    >>> m.duration_s, m.motion.is_turn
    (1.5, True)
    """

    label: str
    start_s: float
    end_s: float
    direction: str
    yaw_change_deg: float | None = None

    @property
    def duration_s(self) -> float:
        return self.end_s - self.start_s

    @property
    def motion(self) -> Motion:
        return Motion.parse(self.label)


@dataclass(frozen=True)
class SegmentationConfig:
    """Minimum plausible durations (s) per motion kind, and the §8.2.6 walk split.

    Attributes
    ----------
    min_elevator_s, min_stairs_s : float
        Shortest lift ride and stair climb (s).
    min_turn_s, min_uturn_s : float
        Shortest turn and U-turn (s).
    min_other_s : float
        Shortest other motion (s).
    max_walk_s : float
        Straight flat walks longer than this are split into near-equal pieces (s).
    kinds : dict of str to float
        Per-label minimum overriding the above.

    Examples
    --------
    >>> cfg = SegmentationConfig(kinds={"DoorOpen": 1.5})
    >>> cfg.minimum("Walking,Straight,ElevatorUp"), cfg.minimum("DoorOpen")
    (4.0, 1.5)
    """

    min_elevator_s: float = 4.0
    min_stairs_s: float = 2.0
    min_turn_s: float = 0.6
    min_uturn_s: float = 1.0
    min_other_s: float = 0.6
    max_walk_s: float = 15.0  # §8.2.6: "a threshold of 15 seconds (about 20 meters)"
    kinds: dict[str, float] = field(default_factory=dict)

    def minimum(self, label: str) -> float:
        if label in self.kinds:
            return float(self.kinds[label])
        m = Motion.parse(label)
        if m.vertical in ("ElevatorUp", "ElevatorDown"):
            return self.min_elevator_s
        if m.vertical in ("StairUp", "StairDown"):
            return self.min_stairs_s
        if m.lateral in ("LeftUTurn", "RightUTurn"):
            return self.min_uturn_s
        if m.lateral in ("LeftTurn", "RightTurn"):
            return self.min_turn_s
        return self.min_other_s


def _direction(label: str) -> str:
    m = Motion.parse(label)
    if m.auxiliary:
        return m.auxiliary
    # without an auxiliary action, lateral and vertical are set (Motion validates them)
    if m.lateral is not None and m.lateral != "Straight":
        return m.lateral
    if m.vertical is not None and m.vertical != "Flat":
        return m.vertical
    return "Straight"


def runs(labels: np.ndarray) -> list[tuple[str, int, int]]:
    """Maximal runs ``(label, start_frame, end_frame_exclusive)``.

    Parameters
    ----------
    labels : numpy.ndarray
        Per-frame labels.

    Returns
    -------
    list of tuple of (str, int, int)
        The runs of equal labels in order.

    Examples
    --------
    >>> runs(["a", "a", "b", "b", "b", "a"])
    [('a', 0, 2), ('b', 2, 5), ('a', 5, 6)]
    """
    labels = np.asarray(labels, dtype=object)
    if len(labels) == 0:
        return []
    change = np.flatnonzero(labels[1:] != labels[:-1]) + 1
    starts = np.concatenate([[0], change])
    ends = np.concatenate([change, [len(labels)]])
    return [(str(labels[a]), int(a), int(b)) for a, b in zip(starts, ends, strict=True)]


def segment(
    labels: np.ndarray,
    frame_t: np.ndarray | None = None,
    frame_s: float = 1 / 3,
    yaw_rate: np.ndarray | None = None,
    cfg: SegmentationConfig | None = None,
) -> list[UnitMotion]:
    """Unit motions from frame labels, too-short ones merged into the longer neighbour.

    Parameters
    ----------
    labels : numpy.ndarray
        Per-frame motion labels (unlabelled dropped); ``frame_t``: their centres (s, default
        from 0), ``frame_s``: frame length, ``yaw_rate`` (rad/s) fills ``yaw_change_deg``,
        ``cfg`` (:class:`SegmentationConfig`): minimum durations and the walk split.

    Returns
    -------
    list of UnitMotion

    Examples
    --------
    >>> w, t = "Walking,Straight,Flat", "Walking,LeftTurn,Flat"  # t for 1 frame, then 6
    >>> [(m.direction, round(m.end_s, 2)) for m in segment([w] * 30 + [t] + [w] * 30 + [t] * 6)]
    [('Straight', 10.0), ('Straight', 20.33), ('LeftTurn', 22.33)]
    """
    cfg = cfg or SegmentationConfig()
    labels = np.asarray(labels, dtype=object)
    n = len(labels)
    if frame_t is None:
        frame_t = (np.arange(n) + 0.5) * frame_s
    segs: list[list[Any]] = [[lab, a, b] for lab, a, b in runs(labels) if lab != UNLABELLED]
    while len(segs) > 1:
        ratio = [(b - a) * frame_s / max(cfg.minimum(lab), 1e-9) for lab, a, b in segs]
        k = int(np.argmin(ratio))
        if ratio[k] >= 1.0:
            break
        left = segs[k - 1] if k > 0 and segs[k - 1][2] == segs[k][1] else None
        right = segs[k + 1] if k + 1 < len(segs) and segs[k + 1][1] == segs[k][2] else None
        if left is None and right is None:
            segs.pop(k)
            continue
        if left is not None and (right is None or left[2] - left[1] >= right[2] - right[1]):
            left[2] = segs[k][2]  # into the longer neighbour (the left one on a tie)
        else:
            assert right is not None  # not both None (handled above)
            right[1] = segs[k][1]
        segs.pop(k)
        # re-join equal neighbours created by the merge
        joined: list[list[Any]] = []
        for s in segs:
            if joined and joined[-1][0] == s[0] and joined[-1][2] == s[1]:
                joined[-1][2] = s[2]
            else:
                joined.append(s)
        segs = joined
    out: list[UnitMotion] = []
    csum = None
    if yaw_rate is not None:
        csum = np.concatenate([[0.0], np.cumsum(np.asarray(yaw_rate) * frame_s)])
    for lab, a, b in segs:
        t0 = float(frame_t[a] - frame_s / 2)
        t1 = float(frame_t[b - 1] + frame_s / 2)
        m = Motion.parse(lab)
        pieces = 1
        if m.principal == "Walking" and m.lateral == "Straight" and m.vertical == "Flat":
            pieces = max(1, int(np.ceil((t1 - t0) / cfg.max_walk_s - 1e-9)))
        bounds = np.linspace(a, b, pieces + 1).round().astype(int)
        for pa, pb in itertools.pairwise(bounds):
            yaw = None if csum is None else float(np.degrees(csum[pb] - csum[pa]))
            out.append(
                UnitMotion(
                    lab,
                    float(frame_t[pa] - frame_s / 2),
                    float(frame_t[pb - 1] + frame_s / 2),
                    _direction(lab),
                    yaw,
                )
            )
    return out
