"""ORM of survey walks and cell fingerprints (migration 0009; kept apart from
:mod:`server.models`, which stays under the file-length bound).

Tables::

    users ─< surveys >─ floors (nullable: survives re-import by ``floor_name``)
    surveys ─< survey_scans >─ scans
    floors ─ cell_fingerprints (derived: rebuilt from the floor's surveys and plan)
"""

from __future__ import annotations

import uuid
from datetime import datetime
from typing import Any

from sqlalchemy import (
    JSON,
    CheckConstraint,
    ForeignKey,
    Index,
    Integer,
    LargeBinary,
    String,
    Uuid,
)
from sqlalchemy.orm import Mapped, mapped_column

from server.model_base import Base, UTCDateTime, utcnow


class SurveyRow(Base):
    """A survey walk: a timed path over one floor and the scans taken along it.

    ``waypoints`` is ``[[t, x, y], ...]`` with ``t`` in seconds after ``start_time``
    (increasing), ``x, y`` in the floor's local metres; ``digest`` is the SHA-256 of the
    request's content, so a repeat of the same ``client_uuid`` is told apart from a reuse.
    """

    __tablename__ = "surveys"
    __table_args__ = (
        CheckConstraint("end_time >= start_time", name="interval"),
        Index("ix_surveys_building_id_floor_name", "building_id", "floor_name"),
    )

    id: Mapped[int] = mapped_column(Integer, primary_key=True)
    client_uuid: Mapped[uuid.UUID] = mapped_column(Uuid(), unique=True)
    user_id: Mapped[int] = mapped_column(ForeignKey("users.id", ondelete="CASCADE"), index=True)
    device_id: Mapped[int] = mapped_column(ForeignKey("devices.id", ondelete="CASCADE"))
    building_id: Mapped[int] = mapped_column(ForeignKey("buildings.id", ondelete="CASCADE"))
    floor_id: Mapped[int | None] = mapped_column(
        ForeignKey("floors.id", ondelete="SET NULL"), index=True
    )
    floor_name: Mapped[str] = mapped_column(String(200))
    start_time: Mapped[datetime] = mapped_column(UTCDateTime())
    end_time: Mapped[datetime] = mapped_column(UTCDateTime())
    waypoints: Mapped[list[list[float]]] = mapped_column(JSON)
    n_scans: Mapped[int] = mapped_column(Integer)
    digest: Mapped[str] = mapped_column(String(64))
    received_at: Mapped[datetime] = mapped_column(UTCDateTime(), default=utcnow)


class SurveyScanRow(Base):
    """A scan of a survey (a scan belongs to at most one survey), with its readings' ages
    ``{bssid: seconds before the scan's timestamp}`` when the device gave them."""

    __tablename__ = "survey_scans"

    survey_id: Mapped[int] = mapped_column(
        ForeignKey("surveys.id", ondelete="CASCADE"), primary_key=True
    )
    scan_id: Mapped[int] = mapped_column(
        ForeignKey("scans.id", ondelete="CASCADE"), primary_key=True, index=True, unique=True
    )
    seen: Mapped[dict[str, float] | None] = mapped_column(JSON)


class CellFingerprintRow(Base):
    """A floor's cell fingerprints (derived) and its survey counter.

    ``survey_version`` is bumped by every survey of the floor (in the upload's
    transaction); ``doc_gz`` is the wire form (gzip-compressed JSON) built from the floor's
    surveys at ``built_survey_version`` on plan ``built_plan_version``; it carries
    ``version``, which every rebuild bumps. The document is stale (the floor is "dirty",
    durably: a background builder finds it after a crash) when either differs from the
    current one.
    """

    __tablename__ = "cell_fingerprints"

    floor_id: Mapped[int] = mapped_column(
        ForeignKey("floors.id", ondelete="CASCADE"), primary_key=True
    )
    building_id: Mapped[int] = mapped_column(
        ForeignKey("buildings.id", ondelete="CASCADE"), index=True
    )
    survey_version: Mapped[int] = mapped_column(Integer, default=0)
    version: Mapped[int] = mapped_column(Integer, default=0)
    built_survey_version: Mapped[int | None] = mapped_column(Integer)
    built_plan_version: Mapped[int | None] = mapped_column(Integer)
    #: The wire document as gzip-compressed JSON (served as stored: a mall floor's dense
    #: means are tens of MB of JSON, about 30 times less compressed).
    doc_gz: Mapped[bytes | None] = mapped_column(LargeBinary)
    #: The same document in the compact wire form 2 (``Accept`` negotiated; migration 0010).
    doc_compact_gz: Mapped[bytes | None] = mapped_column(LargeBinary)
    #: The background build's claim (:mod:`server.services.cell_builds`): who builds the
    #: floor and until when the claim holds (then a crashed builder's: taken over).
    build_owner: Mapped[str | None] = mapped_column(String(200))
    build_until: Mapped[datetime | None] = mapped_column(UTCDateTime())
    #: What the last build saw and cost: surveys, scans placed, cells, APs, seconds.
    summary: Mapped[dict[str, Any]] = mapped_column(JSON, default=dict)
    updated_at: Mapped[datetime] = mapped_column(UTCDateTime(), default=utcnow)
