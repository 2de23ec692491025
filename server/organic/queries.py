"""The bind pipeline's SQL statements, built once (bound parameters, compiled once)."""

from __future__ import annotations

from sqlalchemy import Integer, bindparam, func, select, update

from server.models import (
    BindFeatureRow,
    BindRow,
    FloorRow,
    OrganicBuildingStateRow,
    PortalRow,
    SpaceRow,
    table,
)

# ------------------------------------------------------------------------ the plan
PLAN_SPACES = select(
    SpaceRow.id, SpaceRow.name, SpaceRow.floor_id, SpaceRow.centroid_x, SpaceRow.centroid_y
).where(SpaceRow.building_id == bindparam("bid"))
PLAN_LINKS = select(PortalRow.source_id, PortalRow.target_id).where(
    PortalRow.building_id == bindparam("bid"), PortalRow.portal_class == "horizontal"
)
FLOORS = select(FloorRow.id).where(FloorRow.building_id == bindparam("bid")).order_by(FloorRow.id)
FLOOR_NAMES = select(FloorRow.id, FloorRow.name).where(FloorRow.building_id == bindparam("bid"))
SPACES = select(SpaceRow).where(SpaceRow.id.in_(bindparam("ids", expanding=True)))
SPACE_FLOORS = select(SpaceRow.id, SpaceRow.floor_id).where(
    SpaceRow.building_id == bindparam("bid")
)

# ------------------------------------------------------------------------ binds
MEANS = select(BindFeatureRow.bind_id, BindFeatureRow.mean).where(
    BindFeatureRow.bind_id.in_(bindparam("ids", expanding=True))
)
#: A space's binds, newest first, at most ``w`` (the filter's window).
SPACE_BINDS = (
    select(BindRow.id, BindRow.status, BindRow.cluster, BindRow.client_uuid, BindRow.override)
    .where(BindRow.space_id == bindparam("sid"))
    .order_by(BindRow.id.desc())
    .limit(bindparam("w", type_=Integer))
)
ACCEPTED = (
    select(BindRow.space_id, BindRow.id, BindRow.client_uuid)
    .where(BindRow.space_id.in_(bindparam("ids", expanding=True)), BindRow.status == "accepted")
    .order_by(BindRow.id.desc())
)
#: Contrast context, per floor of the building: that floor's ``lim`` most recent accepted
#: binds outside the space (one index walk per floor, stopping at ``lim``: bounded per bind
#: however large the database grows).
CONTEXT = (
    select(BindRow.id, BindRow.client_uuid)
    .join(SpaceRow, SpaceRow.id == BindRow.space_id)
    .where(
        SpaceRow.floor_id == bindparam("fid"),
        BindRow.status == "accepted",
        BindRow.space_id != bindparam("ex"),
    )
    .order_by(BindRow.id.desc())
    .limit(bindparam("lim"))
)
WITH_BINDS = (
    select(BindRow.space_id)
    .where(BindRow.space_id.in_(bindparam("ids", expanding=True)))
    .distinct()
)
ACCEPTED_BEFORE = (
    select(BindRow.id)
    .where(
        BindRow.space_id == bindparam("sid"),
        BindRow.id < bindparam("below"),
        BindRow.status == "accepted",
    )
    .limit(1)
)

ANY_ACCEPTED = (
    select(BindRow.id)
    .where(BindRow.space_id == bindparam("sid"), BindRow.status == "accepted")
    .limit(1)
)

# ------------------------------------------------------------------------ statuses
_BT = table(BindRow)
SET_STATUS = (
    update(_BT)
    .where(_BT.c.id == bindparam("b_id"))
    .values(
        status=bindparam("b_status"),
        cluster=bindparam("b_cluster"),
        filter_details=bindparam("b_details"),
    )
)
#: The new bind's status written with its stamp (one UPDATE instead of two).
SET_STATUS_STAMPED = SET_STATUS.values(status_version=bindparam("b_version"))
STAMP = (
    update(_BT)
    .where(_BT.c.id.in_(bindparam("ids", expanding=True)))
    .values(status_version=bindparam("v"))
)

# ------------------------------------------------------------------------ the cache
VERSION = select(OrganicBuildingStateRow.fingerprint_version).where(
    OrganicBuildingStateRow.building_id == bindparam("bid")
)
CACHE_FULL = (
    select(BindRow.id, BindRow.space_id, BindRow.status, BindFeatureRow.mean)
    .outerjoin(BindFeatureRow, BindFeatureRow.bind_id == BindRow.id)
    .where(
        BindRow.building_id == bindparam("bid"),
        BindRow.status == "accepted",
        BindRow.space_id.is_not(None),
    )
)
CACHE_COUNT = select(func.count()).where(
    BindRow.building_id == bindparam("bid"), BindRow.status == "accepted"
)
CACHE_DELTA = (
    select(BindRow.id, BindRow.space_id, BindRow.status, BindFeatureRow.mean)
    .outerjoin(BindFeatureRow, BindFeatureRow.bind_id == BindRow.id)
    .where(BindRow.building_id == bindparam("bid"), BindRow.status_version > bindparam("v"))
)
#: A space's binds without their vectors (newest first, at most ``w``, as SPACE_BINDS).
OWN = (
    select(BindRow.id, BindRow.status, BindRow.cluster, BindRow.override)
    .where(BindRow.space_id == bindparam("sid"))
    .order_by(BindRow.id.desc())
    .limit(bindparam("w", type_=Integer))
)
