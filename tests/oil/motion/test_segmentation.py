import numpy as np
import pytest

from oil.motion.segmentation import SegmentationConfig, runs, segment

W = "Walking,Straight,Flat"
L = "Walking,LeftTurn,Flat"
S = "Standing,Straight,Flat"
UP = "Standing,Straight,ElevatorUp"


def test_runs():
    assert runs(np.array([W, W, L, W], dtype=object)) == [(W, 0, 2), (L, 2, 3), (W, 3, 4)]
    assert runs(np.array([], dtype=object)) == []


def test_merge_and_timing():
    labs = np.array([W] * 9 + [L] * 3 + [W] * 9, dtype=object)
    segs = segment(labs)
    assert [s.label for s in segs] == [W, L, W]
    assert segs[1].start_s == pytest.approx(3.0) and segs[1].duration_s == pytest.approx(1.0)
    assert segs[1].direction == "LeftTurn"


def test_implausibly_short_lift_merged():
    labs = np.array([S] * 12 + [UP] * 6 + [S] * 12, dtype=object)  # a 2-second lift ride
    segs = segment(labs)
    assert [s.label for s in segs] == [S]
    assert segs[0].duration_s == pytest.approx(10.0)
    long_ride = np.array([S] * 6 + [UP] * 30 + [S] * 6, dtype=object)
    assert [s.label for s in segment(long_ride)] == [S, UP, S]


def test_single_frame_blip_merged_into_longer_neighbour():
    labs = np.array([W] * 10 + [S] + [W] * 3, dtype=object)
    assert [s.label for s in segment(labs)] == [W]


def test_long_walk_split():
    labs = np.array([W] * (3 * 40), dtype=object)  # 40 s
    segs = segment(labs)
    assert len(segs) == 3
    assert all(s.duration_s <= 15.0 + 1e-9 for s in segs)
    assert segs[0].start_s == 0 and segs[-1].end_s == pytest.approx(40.0)
    assert len(segment(labs, cfg=SegmentationConfig(max_walk_s=50))) == 1


def test_yaw_change_and_unlabelled():
    labs = np.array([W] * 6 + [L] * 6 + [""] * 3, dtype=object)
    yaw = np.r_[np.zeros(6), np.full(6, np.pi / 4), np.zeros(3)]  # 45°/s for 2 s
    segs = segment(labs, yaw_rate=yaw)
    assert [s.label for s in segs] == [W, L]
    assert segs[1].yaw_change_deg == pytest.approx(90.0)
