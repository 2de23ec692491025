"""SQLAlchemy 2 typed ORM: the stored state of the OIL service.

Raw data (buildings' plans, users, devices, scans, binds) is primary. Everything later
issues derive from it (fingerprints, coverage, route networks, Voronoi cells) goes into
tables that can be dropped and rebuilt from the raw scans and binds.

Tables::

    buildings ─< floors ─< spaces ─< portals (source/target space)
    users ─< api_tokens
    users ─< devices ─< scans ─< scan_readings
    devices ─< positions (opt-in per device: ``devices.positions_consent``)
    users ─< binds >─ spaces (nullable: survives re-import by ``space_name``)
    binds ─< bind_scans >─ scans

Geometry is stored portably (SQLite and PostgreSQL alike): a space's polygon as GeoJSON
text in metres in the building's local frame, plus its centroid and bounding box as floats.
"""

from __future__ import annotations

import uuid
from datetime import datetime
from enum import StrEnum
from typing import Any

from sqlalchemy import (
    JSON,
    Boolean,
    CheckConstraint,
    Float,
    ForeignKey,
    Index,
    Integer,
    String,
    Text,
    UniqueConstraint,
    Uuid,
)
from sqlalchemy.orm import Mapped, mapped_column, relationship

# The declarative base and column types live in server/model_base.py (shared with
# server/survey_models.py); re-exported here, where the rest of the server imports them.
from server.model_base import NAMING_CONVENTION, Base, UTCDateTime, table, utcnow


class Role(StrEnum):
    ADMIN = "admin"
    USER = "user"


class BindStatus(StrEnum):
    PENDING = "pending"
    ACCEPTED = "accepted"
    REJECTED = "rejected"


class BindOverride(StrEnum):
    """An administrator's manual decision on a bind (``auto``: the filter decides)."""

    ACCEPT = "accept"
    REJECT = "reject"
    AUTO = "auto"


class PositionSource(StrEnum):
    WIFI = "wifi"  #: the device's WiFi localizer
    MATCHED = "matched"  #: the on-device trajectory matcher's output


# --------------------------------------------------------------------------- floor plans


class BuildingRow(Base):
    __tablename__ = "buildings"

    id: Mapped[int] = mapped_column(Integer, primary_key=True)
    name: Mapped[str] = mapped_column(String(200), unique=True)
    plan_version: Mapped[int] = mapped_column(Integer, default=0)
    source_format: Mapped[str | None] = mapped_column(String(32))
    metadata_json: Mapped[dict[str, Any]] = mapped_column(JSON, default=dict)
    created_at: Mapped[datetime] = mapped_column(UTCDateTime(), default=utcnow)
    updated_at: Mapped[datetime] = mapped_column(UTCDateTime(), default=utcnow)

    floors: Mapped[list[FloorRow]] = relationship(
        back_populates="building", cascade="all, delete-orphan", order_by="FloorRow.level"
    )


class FloorRow(Base):
    __tablename__ = "floors"
    __table_args__ = (UniqueConstraint("building_id", "name"),)

    id: Mapped[int] = mapped_column(Integer, primary_key=True)
    building_id: Mapped[int] = mapped_column(
        ForeignKey("buildings.id", ondelete="CASCADE"), index=True
    )
    name: Mapped[str] = mapped_column(String(200))
    level: Mapped[int] = mapped_column(Integer)
    elevation: Mapped[float] = mapped_column(Float, default=0.0)

    building: Mapped[BuildingRow] = relationship(back_populates="floors")
    spaces: Mapped[list[SpaceRow]] = relationship(
        back_populates="floor", cascade="all, delete-orphan", order_by="SpaceRow.id"
    )


class SpaceRow(Base):
    __tablename__ = "spaces"
    __table_args__ = (UniqueConstraint("building_id", "name"),)

    id: Mapped[int] = mapped_column(Integer, primary_key=True)
    building_id: Mapped[int] = mapped_column(ForeignKey("buildings.id", ondelete="CASCADE"))
    floor_id: Mapped[int] = mapped_column(ForeignKey("floors.id", ondelete="CASCADE"), index=True)
    name: Mapped[str] = mapped_column(String(200))
    type_code: Mapped[str] = mapped_column(String(64))
    category: Mapped[str] = mapped_column(String(16))
    #: Exterior (and holes) as a GeoJSON Polygon, metres, local frame; None: point-only space.
    polygon_geojson: Mapped[str | None] = mapped_column(Text)
    centroid_x: Mapped[float] = mapped_column(Float)
    centroid_y: Mapped[float] = mapped_column(Float)
    min_x: Mapped[float | None] = mapped_column(Float)
    min_y: Mapped[float | None] = mapped_column(Float)
    max_x: Mapped[float | None] = mapped_column(Float)
    max_y: Mapped[float | None] = mapped_column(Float)
    #: Triangulation as indices into the contour points (thesis XML ``<triangle>``).
    triangles: Mapped[list[list[int]]] = mapped_column(JSON, default=list)

    floor: Mapped[FloorRow] = relationship(back_populates="spaces")


class PortalRow(Base):
    __tablename__ = "portals"
    __table_args__ = (
        CheckConstraint("portal_class IN ('horizontal', 'vertical')", name="portal_class"),
        CheckConstraint(
            "kind IN ('explicit', 'implicit', 'stair', 'elevator')", name="portal_kind"
        ),
        CheckConstraint("direction IS NULL OR direction IN ('up', 'down')", name="direction"),
    )

    id: Mapped[int] = mapped_column(Integer, primary_key=True)
    building_id: Mapped[int] = mapped_column(
        ForeignKey("buildings.id", ondelete="CASCADE"), index=True
    )
    floor_id: Mapped[int] = mapped_column(ForeignKey("floors.id", ondelete="CASCADE"))
    source_id: Mapped[int] = mapped_column(ForeignKey("spaces.id", ondelete="CASCADE"), index=True)
    target_id: Mapped[int] = mapped_column(ForeignKey("spaces.id", ondelete="CASCADE"), index=True)
    portal_class: Mapped[str] = mapped_column(String(16))
    kind: Mapped[str] = mapped_column(String(16))
    direction: Mapped[str | None] = mapped_column(String(8))
    edge_index: Mapped[int | None] = mapped_column(Integer)
    param: Mapped[float | None] = mapped_column(Float)
    min_param: Mapped[float | None] = mapped_column(Float)
    max_param: Mapped[float | None] = mapped_column(Float)

    source: Mapped[SpaceRow] = relationship(foreign_keys=[source_id])
    target: Mapped[SpaceRow] = relationship(foreign_keys=[target_id])


# --------------------------------------------------------------------------- users, auth


class UserRow(Base):
    __tablename__ = "users"
    __table_args__ = (CheckConstraint("role IN ('admin', 'user')", name="role"),)

    id: Mapped[int] = mapped_column(Integer, primary_key=True)
    name: Mapped[str] = mapped_column(String(200), unique=True)
    role: Mapped[str] = mapped_column(String(16))
    created_at: Mapped[datetime] = mapped_column(UTCDateTime(), default=utcnow)


class ApiTokenRow(Base):
    """A bearer token, stored only as the SHA-256 hex digest of the clear token.

    ``token_id`` is its public name (shown to admins, given to ``oil admin revoke-token``):
    8 random characters of ``[a-z0-9]`` that a token made since revision 0011 also
    carries in clear (``oil_<token_id>_<secret>``); it is not part of the secret, so it
    authenticates nothing. ``expires_at`` None: never expires. ``last_used_at`` is
    updated at most once per ``OIL_TOKEN_TOUCH_SECONDS`` (server/auth.py).
    """

    __tablename__ = "api_tokens"

    id: Mapped[int] = mapped_column(Integer, primary_key=True)
    user_id: Mapped[int] = mapped_column(ForeignKey("users.id", ondelete="CASCADE"), index=True)
    token_hash: Mapped[str] = mapped_column(String(64), unique=True)
    token_id: Mapped[str] = mapped_column(String(16), unique=True)
    label: Mapped[str | None] = mapped_column(String(200))
    created_at: Mapped[datetime] = mapped_column(UTCDateTime(), default=utcnow)
    expires_at: Mapped[datetime | None] = mapped_column(UTCDateTime())
    last_used_at: Mapped[datetime | None] = mapped_column(UTCDateTime())
    revoked: Mapped[bool] = mapped_column(Boolean, default=False)
    revoked_at: Mapped[datetime | None] = mapped_column(UTCDateTime())

    user: Mapped[UserRow] = relationship()


class DeviceRow(Base):
    __tablename__ = "devices"
    __table_args__ = (UniqueConstraint("user_id", "client_id"),)

    id: Mapped[int] = mapped_column(Integer, primary_key=True)
    user_id: Mapped[int] = mapped_column(ForeignKey("users.id", ondelete="CASCADE"))
    client_id: Mapped[str] = mapped_column(String(200))
    model: Mapped[str] = mapped_column(String(200), default="unknown")
    created_at: Mapped[datetime] = mapped_column(UTCDateTime(), default=utcnow)
    #: The owner's opt-in to storing this device's position reports (personal data).
    positions_consent: Mapped[bool] = mapped_column(Boolean, default=False)


# --------------------------------------------------------------------------- raw data


class ScanRow(Base):
    """One WiFi scan as the device reported it. Raw scans are never deleted.

    ``client_uuid`` (migration 0005): the device's own id of the scan, which makes an
    upload idempotent; ``digest`` fingerprints its content (timestamp and readings) so a
    reused id with other content is told apart from a replay. Both NULL for scans sent
    without an id.
    """

    __tablename__ = "scans"
    __table_args__ = (Index("ix_scans_device_id_timestamp", "device_id", "timestamp"),)

    id: Mapped[int] = mapped_column(Integer, primary_key=True)
    device_id: Mapped[int] = mapped_column(ForeignKey("devices.id", ondelete="CASCADE"))
    timestamp: Mapped[datetime] = mapped_column(UTCDateTime())
    received_at: Mapped[datetime] = mapped_column(UTCDateTime(), default=utcnow)
    client_uuid: Mapped[uuid.UUID | None] = mapped_column(Uuid(), unique=True, index=True)
    digest: Mapped[str | None] = mapped_column(String(64))

    readings: Mapped[list[ReadingRow]] = relationship(
        back_populates="scan", cascade="all, delete-orphan", order_by="ReadingRow.id"
    )


class ReadingRow(Base):
    __tablename__ = "scan_readings"
    __table_args__ = (CheckConstraint("rssi >= -120 AND rssi <= 0", name="rssi_range"),)

    id: Mapped[int] = mapped_column(Integer, primary_key=True)
    scan_id: Mapped[int] = mapped_column(ForeignKey("scans.id", ondelete="CASCADE"), index=True)
    bssid: Mapped[str] = mapped_column(String(17), index=True)
    rssi: Mapped[float] = mapped_column(Float)
    frequency: Mapped[int | None] = mapped_column(Integer)

    scan: Mapped[ScanRow] = relationship(back_populates="readings")


class BindRow(Base):
    """An interval bind: "I am in ``space_name`` since ``start`` until ``end``".

    ``space_id`` is re-linked by ``space_name`` on every floor-plan re-import; a bind whose
    space disappeared keeps its name, gets ``space_id = NULL`` and ``orphaned = True``.
    """

    __tablename__ = "binds"
    __table_args__ = (
        CheckConstraint("status IN ('pending', 'accepted', 'rejected')", name="status"),
        CheckConstraint("end_time >= start_time", name="interval"),
        CheckConstraint("override IS NULL OR override IN ('accept', 'reject')", name="override"),
        Index("ix_binds_space_id_status", "space_id", "status"),
        Index("ix_binds_building_id_status_version", "building_id", "status_version"),
    )

    id: Mapped[int] = mapped_column(Integer, primary_key=True)
    client_uuid: Mapped[uuid.UUID] = mapped_column(Uuid(), unique=True)
    user_id: Mapped[int] = mapped_column(ForeignKey("users.id", ondelete="CASCADE"), index=True)
    device_id: Mapped[int] = mapped_column(ForeignKey("devices.id", ondelete="CASCADE"))
    building_id: Mapped[int] = mapped_column(ForeignKey("buildings.id"), index=True)
    space_id: Mapped[int | None] = mapped_column(ForeignKey("spaces.id", ondelete="SET NULL"))
    space_name: Mapped[str] = mapped_column(String(200))
    start_time: Mapped[datetime] = mapped_column(UTCDateTime())
    end_time: Mapped[datetime] = mapped_column(UTCDateTime())
    received_at: Mapped[datetime] = mapped_column(UTCDateTime(), default=utcnow)
    status: Mapped[str] = mapped_column(String(16), default=BindStatus.PENDING.value)
    cluster: Mapped[int | None] = mapped_column(Integer)
    filter_details: Mapped[dict[str, Any]] = mapped_column(JSON, default=dict)
    orphaned: Mapped[bool] = mapped_column(Boolean, default=False)
    #: Building fingerprint version of the transaction that last changed this bind's
    #: status (migration 0003; the accepted-bind cache's delta key, services/organic.py).
    status_version: Mapped[int | None] = mapped_column(Integer)
    #: An administrator's override (``accept``/``reject``; NULL: the filter decides). The
    #: filter never changes an overridden bind's status (server/organic/examine.py).
    override: Mapped[str | None] = mapped_column(String(8))

    building: Mapped[BuildingRow] = relationship()
    space: Mapped[SpaceRow | None] = relationship()
    scans: Mapped[list[ScanRow]] = relationship(
        secondary="bind_scans", order_by="ScanRow.timestamp"
    )


class BindScanRow(Base):
    """A scan of a bind. A scan belongs to at most one bind (the unique index on
    ``scan_id``, migration 0005): the first bind to claim it keeps it."""

    __tablename__ = "bind_scans"

    bind_id: Mapped[int] = mapped_column(
        ForeignKey("binds.id", ondelete="CASCADE"), primary_key=True
    )
    scan_id: Mapped[int] = mapped_column(
        ForeignKey("scans.id", ondelete="CASCADE"), primary_key=True, index=True, unique=True
    )


class PositionRow(Base):
    """A device's own location estimate, reported with its owner's consent (personal
    data: purged after ``OIL_POSITION_RETENTION_HOURS``, deletable by the owner)."""

    __tablename__ = "positions"
    __table_args__ = (
        CheckConstraint("source IN ('wifi', 'matched')", name="source"),
        Index("ix_positions_device_id_time", "device_id", "time"),
        Index("ix_positions_floor_id_device_id_time", "floor_id", "device_id", "time"),
        Index("ix_positions_time", "time"),
    )

    id: Mapped[int] = mapped_column(Integer, primary_key=True)
    device_id: Mapped[int] = mapped_column(ForeignKey("devices.id", ondelete="CASCADE"))
    building_id: Mapped[int] = mapped_column(ForeignKey("buildings.id", ondelete="CASCADE"))
    floor_id: Mapped[int] = mapped_column(ForeignKey("floors.id", ondelete="CASCADE"))
    space_name: Mapped[str | None] = mapped_column(String(200))
    x: Mapped[float] = mapped_column(Float)
    y: Mapped[float] = mapped_column(Float)
    probability: Mapped[float | None] = mapped_column(Float)
    uncertainty_m: Mapped[float | None] = mapped_column(Float)
    time: Mapped[datetime] = mapped_column(UTCDateTime())
    source: Mapped[str] = mapped_column(String(16), default=PositionSource.WIFI.value)
    received_at: Mapped[datetime] = mapped_column(UTCDateTime(), default=utcnow)
    #: The device's own id of the report (migration 0007): a repeat is a replay.
    client_uuid: Mapped[uuid.UUID | None] = mapped_column(Uuid(), unique=True, index=True)


# --------------------------------------------------------------------------- derived state
# (issues 3-5: fingerprints, coverage, route networks; rebuilt from binds and plans, see
# server/services/organic.py, fingerprints.py, coverage.py, routes.py; migration 0002)


class BindFeatureRow(Base):
    """A bind's signal summary: mean RSSI per AP (§3.2.1) and its 1 dB counts per AP."""

    __tablename__ = "bind_features"

    bind_id: Mapped[int] = mapped_column(
        ForeignKey("binds.id", ondelete="CASCADE"), primary_key=True
    )
    n_scans: Mapped[int] = mapped_column(Integer)
    #: ``{bssid: mean dBm}`` over the bind's scans.
    mean: Mapped[dict[str, float]] = mapped_column(JSON, default=dict)
    #: ``{bssid: [first_bin, c0, c1, ...]}`` on the default RSSI grid (wire-form trimming).
    counts: Mapped[dict[str, list[int]]] = mapped_column(JSON, default=dict)


class OrganicBuildingStateRow(Base):
    """Per-building fingerprint version counter; its row is the bind transaction's lock."""

    __tablename__ = "organic_building_state"

    building_id: Mapped[int] = mapped_column(
        ForeignKey("buildings.id", ondelete="CASCADE"), primary_key=True
    )
    fingerprint_version: Mapped[int] = mapped_column(Integer, default=0)
    updated_at: Mapped[datetime] = mapped_column(UTCDateTime(), default=utcnow)


class OrganicFloorStateRow(Base):
    """Per-floor versions; the floor's discrete Voronoi diagram is in
    :class:`OrganicVoronoiCellRow` (§3.1.1)."""

    __tablename__ = "organic_floor_state"

    floor_id: Mapped[int] = mapped_column(
        ForeignKey("floors.id", ondelete="CASCADE"), primary_key=True
    )
    building_id: Mapped[int] = mapped_column(
        ForeignKey("buildings.id", ondelete="CASCADE"), index=True
    )
    #: The building fingerprint version at which a space of this floor last changed.
    fingerprint_version: Mapped[int] = mapped_column(Integer, default=0)
    coverage_version: Mapped[int] = mapped_column(Integer, default=0)
    updated_at: Mapped[datetime] = mapped_column(UTCDateTime(), default=utcnow)


class OrganicVoronoiCellRow(Base):
    """One accessible space of a floor in the floor's discrete Voronoi diagram (§3.1.1):
    whether it is bound (a site) and the site whose cell holds it (None: no site yet). One
    row per space, so a change of the diagram writes only the spaces whose cell changed."""

    __tablename__ = "organic_voronoi_cells"

    floor_id: Mapped[int] = mapped_column(
        ForeignKey("floors.id", ondelete="CASCADE"), primary_key=True
    )
    space: Mapped[str] = mapped_column(String(200), primary_key=True)
    site: Mapped[str | None] = mapped_column(String(200), nullable=True)
    bound: Mapped[bool] = mapped_column(Boolean, default=False)


class SpaceFingerprintRow(Base):
    """A space's fingerprint, rebuilt from its accepted binds; ``version`` = the building
    fingerprint version at which it last changed; ``removed`` rows are tombstones."""

    __tablename__ = "space_fingerprints"
    __table_args__ = (
        UniqueConstraint("building_id", "space_name"),
        Index("ix_space_fingerprints_building_id_version", "building_id", "version"),
    )

    id: Mapped[int] = mapped_column(Integer, primary_key=True)
    building_id: Mapped[int] = mapped_column(ForeignKey("buildings.id", ondelete="CASCADE"))
    space_name: Mapped[str] = mapped_column(String(200))
    space_id: Mapped[int | None] = mapped_column(
        ForeignKey("spaces.id", ondelete="SET NULL"), index=True
    )
    floor_id: Mapped[int | None] = mapped_column(
        ForeignKey("floors.id", ondelete="SET NULL"), index=True
    )
    floor_name: Mapped[str | None] = mapped_column(String(200))
    version: Mapped[int] = mapped_column(Integer)
    removed: Mapped[bool] = mapped_column(Boolean, default=False)
    n_scans: Mapped[int] = mapped_column(Integer, default=0)
    n_binds: Mapped[int] = mapped_column(Integer, default=0)
    centroid_x: Mapped[float | None] = mapped_column(Float)
    centroid_y: Mapped[float | None] = mapped_column(Float)
    #: ``{bssid: [first_bin, c0, ...]}``: the wire form's trimmed counts.
    aps: Mapped[dict[str, list[int]]] = mapped_column(JSON, default=dict)
    updated_at: Mapped[datetime] = mapped_column(UTCDateTime(), default=utcnow)


class FingerprintApRow(Base):
    """Inverted index AP → fingerprinted spaces (``GET /v1/fingerprints/nearby``)."""

    __tablename__ = "fingerprint_aps"

    fingerprint_id: Mapped[int] = mapped_column(
        ForeignKey("space_fingerprints.id", ondelete="CASCADE"), primary_key=True
    )
    bssid: Mapped[str] = mapped_column(String(17), primary_key=True, index=True)


class RouteNetworkRow(Base):
    """A building's route network (GeoJSON), built on every floor-plan import."""

    __tablename__ = "route_networks"

    building_id: Mapped[int] = mapped_column(
        ForeignKey("buildings.id", ondelete="CASCADE"), primary_key=True
    )
    plan_version: Mapped[int] = mapped_column(Integer)
    geojson: Mapped[dict[str, Any]] = mapped_column(JSON)
    summary: Mapped[dict[str, Any]] = mapped_column(JSON, default=dict)
    build_s: Mapped[float] = mapped_column(Float, default=0.0)
    error: Mapped[str | None] = mapped_column(Text)
    created_at: Mapped[datetime] = mapped_column(UTCDateTime(), default=utcnow)


# Survey walks and cell fingerprints live in their own module; importing it here puts
# their tables into ``Base.metadata`` wherever the models are loaded.
from server import survey_models as _survey_models  # noqa: E402, F401

__all__ = ["NAMING_CONVENTION", "Base", "UTCDateTime", "table", "utcnow"]
