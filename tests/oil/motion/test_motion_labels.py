import numpy as np
import pytest
from hypothesis import given
from hypothesis import strategies as st

from oil.motion.labels import (
    AUXILIARY,
    LATERAL,
    PRINCIPAL,
    VERTICAL,
    Motion,
    all_labels,
    component,
    hapt_to_motion,
    intervals_at,
    read_intervals,
    write_intervals,
)


@given(st.sampled_from(PRINCIPAL), st.sampled_from(LATERAL), st.sampled_from(VERTICAL))
def test_factorised_round_trip(p, lat, v):
    m = Motion(p, lat, v)
    assert Motion.parse(str(m)) == m
    assert Motion.parse(f"({p}, {lat}, {v})") == m


def test_auxiliary_exclusive():
    assert str(Motion(auxiliary="DoorOpen")) == "DoorOpen"
    assert Motion.parse("ButtonPress").auxiliary == "ButtonPress"
    with pytest.raises(ValueError, match="excludes"):
        Motion("Walking", "Straight", "Flat", auxiliary="DoorOpen")
    with pytest.raises(ValueError):
        Motion("Flying", "Straight", "Flat")


def test_thesis_label_count():
    assert len(all_labels()) == 6 * 5 * 5 + 2 == 152  # §6.4.1
    assert set(AUXILIARY) <= set(all_labels())


def test_components():
    labs = ["Walking,LeftTurn,StairUp", "DoorOpen", ""]
    assert list(component(labs, "lateral")) == ["LeftTurn", "", ""]
    assert list(component(labs, "auxiliary")) == ["", "DoorOpen", ""]


def test_hapt_mapping():
    out = hapt_to_motion(np.array([-1, 1, 2, 3, 4, 5, 6, 7, 8, 9, 10, 11, 12]))
    assert out[0] == ""
    assert out[2] == "Walking,Straight,StairUp" and out[3] == "Walking,Straight,StairDown"
    assert out[7] == out[9] == out[11] == "SittingDown,Straight,Flat"  # towards lower posture
    assert out[8] == out[10] == out[12] == "StandingUp,Straight,Flat"
    assert out[6] == "Lying,Straight,Flat"


def test_intervals_round_trip(tmp_path):
    iv = [(0.0, 1.5, "Walking,Straight,Flat"), (1.5, 2.0, "DoorOpen")]
    write_intervals(iv, tmp_path / "x.labels.csv")
    assert read_intervals(tmp_path / "x.labels.csv") == iv
    assert list(intervals_at(iv, np.array([0.1, 1.7, 3.0]))) == [
        "Walking,Straight,Flat",
        "DoorOpen",
        "",
    ]
