"""Hypothesis: storing a plan and reading it back is lossless; re-import orphans exactly
the binds whose space disappeared and re-links them when it comes back."""

from __future__ import annotations

import itertools
import uuid
from datetime import UTC, datetime, timedelta

import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st
from shapely.geometry import Polygon
from sqlalchemy import select

from oil.floorplan.model import Building, Floor, Portal, PortalKind, Space, SpaceCategory
from server.auth import create_token
from server.models import BindRow, UserRow
from server.services.binds import BindRequest
from server.services.buildings import load_building
from server.services.ingest import import_building, ingest_bind
from server.services.scans import ReadingData, ScanData

pytestmark = pytest.mark.usefixtures("no_derived_hooks")
_names = itertools.count()
T0 = datetime(2026, 1, 5, tzinfo=UTC)
CATS = list(SpaceCategory)


@st.composite
def buildings(draw) -> Building:
    n_floors = draw(st.integers(1, 3))
    floors = []
    for fl in range(n_floors):
        n = draw(st.integers(1, 6))
        widths = draw(st.lists(st.floats(0.5, 9.0, allow_nan=False), min_size=n, max_size=n))
        spaces, x = [], 0.0
        for i, w in enumerate(widths):
            poly = Polygon([(x, 0), (x + w, 0), (x + w, 4.0), (x, 4.0)])
            c = poly.centroid
            point_only = draw(st.booleans()) and i > 0
            spaces.append(
                Space(
                    name=f"F{fl}-S{i}",
                    type_code=draw(st.sampled_from(["OFF", "CORR", "LOBBY", "ELEC", "XYZ"])),
                    category=draw(st.sampled_from(CATS)),
                    centroid=(c.x, c.y),
                    polygon=None if point_only else poly,
                )
            )
            x += w
        portals = tuple(
            Portal(a.name, b.name, PortalKind.IMPLICIT, edge_index=1, min_param=0.0, max_param=1.0)
            for a, b in itertools.pairwise(spaces)
            if a.polygon is not None and b.polygon is not None
        )
        floors.append(
            Floor(
                name=f"L{fl}", level=fl, elevation=3.0 * fl, spaces=tuple(spaces), portals=portals
            )
        )
    return Building(name="h", floors=tuple(floors))


def _same(a: Building, b: Building) -> None:
    assert [(f.name, f.level, f.elevation) for f in a.floors] == [
        (f.name, f.level, f.elevation) for f in b.floors
    ]
    for fa, fb in zip(a.floors, b.floors, strict=True):
        assert fa.portals == fb.portals
        for sa, sb in zip(fa.spaces, fb.spaces, strict=True):
            assert (sa.name, sa.type_code, sa.category, sa.centroid) == (
                sb.name,
                sb.type_code,
                sb.category,
                sb.centroid,
            )
            assert (sa.polygon is None) == (sb.polygon is None)
            if sa.polygon is not None:
                assert sa.polygon.equals_exact(sb.polygon, 0.0)


@settings(max_examples=15, deadline=None, suppress_health_check=list(HealthCheck))
@given(plan=buildings())
def test_store_and_load_is_lossless(session, plan):
    name = f"b{next(_names)}"
    import_building(session, pipeline=None, name=name, building=plan)
    _same(plan, load_building(session, name=name))


@settings(max_examples=10, deadline=None, suppress_health_check=list(HealthCheck))
@given(plan=buildings(), data=st.data())
def test_reimport_orphans_exactly_the_vanished_spaces(session, plan, data):
    name = f"b{next(_names)}"
    import_building(session, pipeline=None, name=name, building=plan)
    user = session.scalar(select(UserRow).where(UserRow.name == "prop"))
    if user is None:
        create_token(session, name="prop", role="user")
        user = session.scalar(select(UserRow).where(UserRow.name == "prop"))
    names = list(plan.spaces())
    scan = (ScanData(T0, (ReadingData("00:11:22:33:44:55", -50.0),)),)
    for n in names:
        ingest_bind(
            session,
            pipeline=None,
            user=user,
            request=BindRequest(
                client_uuid=uuid.uuid4(),
                building=name,
                space=n,
                start=T0,
                end=T0 + timedelta(seconds=1),
                client_id="d",
                model="m",
                scans=scan,
            ),
            max_seconds=3600,
        )
    keep = set(data.draw(st.lists(st.sampled_from(names), unique=True, min_size=1)))
    floors = []
    for f in plan.floors:
        spaces = tuple(s for s in f.spaces if s.name in keep)
        if spaces:
            floors.append(
                Floor(
                    f.name,
                    f.level,
                    f.elevation,
                    spaces,
                    tuple(p for p in f.portals if p.source in keep and p.target in keep),
                )
            )
    smaller = Building(name="h", floors=tuple(floors))
    out = import_building(session, pipeline=None, name=name, building=smaller)
    assert sorted(s for _, s in out.orphaned_binds) == sorted(set(names) - keep)
    assert out.binds_linked == len(keep)
    back = import_building(session, pipeline=None, name=name, building=plan)
    assert back.orphaned_binds == [] and back.binds_relinked == len(set(names) - keep)
    rows = session.scalars(
        select(BindRow).join(BindRow.building).where(BindRow.building.has(name=name))
    ).all()
    assert all(r.space_id is not None and not r.orphaned for r in rows)
