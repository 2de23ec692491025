"""import_building: concurrency, versions, stable ids, point-only spaces."""

from __future__ import annotations

import threading
from dataclasses import replace

import pytest
from sqlalchemy import select

from server.db import make_sessionmaker
from server.errors import InvalidInput
from server.models import BuildingRow, SpaceRow
from server.problems import domain_status
from server.services.buildings import load_building
from server.services.ingest import import_building

pytestmark = pytest.mark.usefixtures("no_derived_hooks")


def test_concurrent_first_imports_both_succeed(engine, tiny_building):
    factory = make_sessionmaker(engine)
    errors: list[BaseException] = []
    barrier = threading.Barrier(2)

    def work() -> None:
        try:
            barrier.wait(5)
            with factory() as s:
                import_building(s, pipeline=None, name="race", building=tiny_building)
        except BaseException as exc:  # noqa: BLE001 - collected for the assertion
            errors.append(exc)

    threads = [threading.Thread(target=work) for _ in range(2)]
    for t in threads:
        t.start()
    for t in threads:
        t.join(30)
    assert not any(t.is_alive() for t in threads), "a thread never finished"
    assert errors == []
    with factory() as s:
        (b,) = s.scalars(select(BuildingRow)).all()
        assert b.plan_version == 2
        assert len(s.scalars(select(SpaceRow)).all()) == 8


def test_surviving_spaces_keep_their_ids_and_moves_follow(session, tiny_building):
    import_building(session, pipeline=None, name="t", building=tiny_building)
    ids = dict(session.execute(select(SpaceRow.name, SpaceRow.id)).all())
    f1, f2 = tiny_building.floors
    moved = replace(f2, spaces=f2.spaces + (f1.spaces[0],))  # 1-A moves to floor 2
    plan = replace(
        tiny_building, floors=(replace(f1, spaces=f1.spaces[1:], portals=f1.portals[1:]), moved)
    )
    out = import_building(session, pipeline=None, name="t", building=plan)
    assert out.building.plan_version == 2
    ids2 = dict(session.execute(select(SpaceRow.name, SpaceRow.id)).all())
    assert ids2 == ids
    back = load_building(session, name="t")
    assert "1-A" in back.floor("2").space_names


def test_invalid_polygon_is_422_naming_the_space(session, tiny_building):
    from shapely.geometry import Polygon

    bow = Polygon([(0, 0), (2, 2), (2, 0), (0, 2)])  # self-intersecting
    f1 = tiny_building.floors[0]
    bad = replace(f1, spaces=(replace(f1.spaces[0], polygon=bow),) + f1.spaces[1:])
    with pytest.raises(InvalidInput) as e:
        import_building(
            session, pipeline=None, name="t", building=replace(tiny_building, floors=(bad,))
        )
    assert domain_status(e.value) == 422 and "1-A" in e.value.detail
    assert e.value.field == "floors.0.spaces.0.polygon"
    assert session.scalars(select(BuildingRow)).all() == []
