"""Names, levels and elevations a plan may hold (oil.floorplan.limits), enforced at import."""

from __future__ import annotations

import math

import pytest
from shapely.geometry import box

from oil.floorplan.errors import FloorPlanError
from oil.floorplan.limits import MAX_NAME_LENGTH, name_problem
from oil.floorplan.model import Building, Floor, Space, SpaceCategory
from oil.floorplan.validation import exceeds, validate_and_repair


def _plan(*, floor="一楼", space="商店 1", level=0, elevation=0.0, building="商场") -> Building:
    s = Space(space, "SHOP", SpaceCategory.ROOM, (0.5, 0.5), box(0, 0, 1, 1))
    return Building(building, (Floor(floor, level, elevation, (s,)),))


def test_chinese_names_are_accepted():
    res = validate_and_repair(_plan())
    assert [s.name for s in res.building.floors[0].spaces] == ["商店 1"]


@pytest.mark.parametrize(
    ("kind", "name", "accepted"),
    [
        ("space", "F1/商店", True),  # the mall names its spaces {floor}/{unit}
        ("floor", "F1/B", False),
        ("building", "a/b", False),
        ("building", "..", False),
        ("floor", "x..y", False),
        ("space", "", False),
        ("space", " \t ", False),
        ("space", "a\x00b", False),
        ("space", "a\x7fb", False),
        ("space", "a\x85b", False),
        ("space", "x" * MAX_NAME_LENGTH, True),
        ("space", "x" * (MAX_NAME_LENGTH + 1), False),
        ("building", '32 "G"', True),
    ],
)
def test_name_rules(kind, name, accepted):
    assert (name_problem(name, kind) is None) is accepted


@pytest.mark.parametrize(
    ("plan", "field"),
    [
        ({"space": "a\x00b"}, "floors.0.spaces.0.name"),
        ({"space": "x" * 100_000}, "floors.0.spaces.0.name"),
        ({"space": "   "}, "floors.0.spaces.0.name"),
        ({"floor": "F1/x"}, "floors.0.name"),
        ({"floor": ".."}, "floors.0.name"),
        ({"level": 10**20}, "floors.0.level"),
        ({"elevation": math.nan}, "floors.0.elevation"),
        ({"elevation": math.inf}, "floors.0.elevation"),
        ({"building": "a\x01"}, "building.name"),
    ],
)
def test_import_refuses_what_cannot_be_stored_or_named(plan, field):
    with pytest.raises(FloorPlanError) as err:
        validate_and_repair(_plan(**plan))
    assert err.value.field == field


def test_distances_compare_at_the_printed_millimetre():
    # "0.500 m away (tolerance 0.5 m)" was a warning: 0.5004 > 0.5 + 1e-9.
    assert not exceeds(0.5004, 0.5)
    assert exceeds(0.5006, 0.5)
    assert exceeds(0.51, 0.5)
