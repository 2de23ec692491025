"""The organic state rows: per building and per floor, their versions and locks.

``organic_building_state.fingerprint_version`` moves in every transaction that changes
any accepted set of the building (handed out in commit order: the row stays locked until
commit); ``organic_floor_state`` holds a floor's fingerprint and coverage versions and its
Voronoi diagram, and its row is the bind transaction's serialisation point.
"""

from __future__ import annotations

from sqlalchemy import bindparam, select, update
from sqlalchemy.exc import IntegrityError
from sqlalchemy.orm import Session
from sqlalchemy.orm.util import identity_key

from server.models import FloorRow, OrganicBuildingStateRow, OrganicFloorStateRow, table, utcnow


def building_state(
    session: Session, *, building_id: int, lock: bool = False
) -> OrganicBuildingStateRow:
    """The building's organic state row, created if missing; ``lock`` takes it FOR UPDATE
    (the per-building serialisation point of the bind transaction on PostgreSQL)."""
    q = select(OrganicBuildingStateRow).where(OrganicBuildingStateRow.building_id == building_id)
    if lock:
        q = q.with_for_update()
    row = session.scalar(q)
    if row is not None:
        return row
    try:
        with session.begin_nested():
            session.add(OrganicBuildingStateRow(building_id=building_id, fingerprint_version=0))
    except IntegrityError:
        pass  # created concurrently: fine
    row = session.scalar(q.execution_options(populate_existing=True))
    assert row is not None
    return row


def floor_state(session: Session, *, floor: FloorRow, lock: bool = False) -> OrganicFloorStateRow:
    """The floor's organic state row, created if missing; ``lock`` takes it FOR UPDATE
    (the bind transaction's serialisation point: binds of one floor — hence of one space
    and its neighbours — are filtered one after the other; other floors run in parallel)."""
    q = select(OrganicFloorStateRow).where(OrganicFloorStateRow.floor_id == floor.id)
    if lock:
        q = q.with_for_update()
    elif (row := session.get(OrganicFloorStateRow, floor.id)) is not None:
        return row
    row = session.scalar(q)
    if row is not None:
        return row
    try:
        with session.begin_nested():
            session.add(
                OrganicFloorStateRow(
                    floor_id=floor.id,
                    building_id=floor.building_id,
                    fingerprint_version=0,
                    coverage_version=0,
                )
            )
    except IntegrityError:
        pass  # created concurrently: fine
    row = session.scalar(q.execution_options(populate_existing=True))
    assert row is not None
    return row


_Q_LOCK_FLOOR = (
    select(OrganicFloorStateRow.floor_id)
    .where(OrganicFloorStateRow.floor_id == bindparam("fid"))
    .with_for_update()
)


def lock_floor_state(session: Session, *, floor_id: int) -> None:
    """Take the floor's state row ``FOR UPDATE`` (created if missing) without loading it
    (its Voronoi cells are read only when coverage changes)."""
    if session.connection().scalar(_Q_LOCK_FLOOR, {"fid": floor_id}) is None:
        floor = session.get(FloorRow, floor_id)
        assert floor is not None
        floor_state(session, floor=floor, lock=True)


_FST = table(OrganicFloorStateRow)
_Q_FLOOR_VERSION = (
    update(_FST)
    .where(_FST.c.floor_id == bindparam("fid"))
    .values(fingerprint_version=bindparam("v"), updated_at=bindparam("now"))
)


def set_floor_fingerprint_version(session: Session, *, floor_id: int, version: int) -> None:
    """The floor's fingerprint version (the building version of its last change)."""
    row = session.identity_map.get(identity_key(OrganicFloorStateRow, floor_id))
    if row is not None:
        row.fingerprint_version = version
        return
    session.connection().execute(_Q_FLOOR_VERSION, {"fid": floor_id, "v": version, "now": utcnow()})


_BST = table(OrganicBuildingStateRow)
#: Prebuilt Core statements (bound parameters, compiled once; no ORM bulk-update path).
_Q_NEXT_VERSION = (
    update(_BST)
    .where(_BST.c.building_id == bindparam("bid"))
    .values(fingerprint_version=_BST.c.fingerprint_version + 1, updated_at=bindparam("now"))
    .returning(_BST.c.fingerprint_version)
)


def next_fingerprint_version(session: Session, *, building_id: int) -> int:
    """Increment and return the building's fingerprint version. The row stays locked until
    commit, so versions are handed out in commit order (``since`` deltas never miss one)."""
    params = {"bid": building_id, "now": utcnow()}
    v = session.connection().execute(_Q_NEXT_VERSION, params).scalar_one_or_none()
    if v is None:  # first time for this building
        building_state(session, building_id=building_id)
        v = session.connection().execute(_Q_NEXT_VERSION, params).scalar_one()
    obj = session.identity_map.get(identity_key(OrganicBuildingStateRow, building_id))
    if obj is not None:
        session.expire(obj)
    return int(v)
