"""Request and response schemas of survey walks (``POST /v1/surveys``, issue 13 §3)."""

from __future__ import annotations

import uuid
from datetime import datetime

from pydantic import BaseModel, Field

from server.api.schemas import (
    MAX_SCANS_PER_REQUEST,
    DeviceIn,
    Name,
    ReadingIn,
    ScanIn,
    UTCTimestamp,
    _In,
)

#: Most waypoints one survey may carry (one a second for almost three hours).
MAX_WAYPOINTS = 10_000
#: Coordinates beyond this (m) are refused before any floor is looked up.
MAX_COORDINATE = 1e7


class WaypointIn(_In):
    """Where the surveyor was at ``time`` (the floor's local metres)."""

    time: UTCTimestamp
    x: float = Field(ge=-MAX_COORDINATE, le=MAX_COORDINATE, allow_inf_nan=False)
    y: float = Field(ge=-MAX_COORDINATE, le=MAX_COORDINATE, allow_inf_nan=False)


class SurveyReadingIn(ReadingIn):
    """A reading of a survey scan, optionally with its age."""

    age: float | None = Field(
        default=None,
        ge=0,
        le=3600,
        allow_inf_nan=False,
        description="seconds before the scan's timestamp the AP was last heard (Android's "
        "ScanResult.timestamp); readings older than OIL_CELLS_MAX_AGE are not used",
    )


class SurveyScanIn(ScanIn):
    readings: list[SurveyReadingIn] = Field(min_length=1, max_length=1_000)  # type: ignore[assignment]


class SurveyIn(_In):
    """A survey walk: a timed path over one floor and the scans taken along it."""

    id: uuid.UUID = Field(description="client-generated UUID; the request is idempotent on it")
    building: Name
    floor: Name
    device: DeviceIn
    waypoints: list[WaypointIn] = Field(
        min_length=2,
        max_length=MAX_WAYPOINTS,
        description="the path: times increasing, positions within the floor; between "
        "waypoints the surveyor walked straight at a steady pace",
    )
    scans: list[SurveyScanIn] = Field(
        min_length=1,
        max_length=MAX_SCANS_PER_REQUEST,
        description="the scans taken on the way; those heard outside the path's time span "
        "are stored but not placed",
    )


class SurveyOut(BaseModel):
    id: uuid.UUID
    building: str
    floor: str
    device: str
    start: datetime
    end: datetime
    waypoints: int = Field(description="how many waypoints the path has")
    scan_count: int
    placed_scans: int = Field(
        description="scans heard within the path's time span with a fresh reading: those "
        "the floor's cell fingerprints learn from"
    )
    floor_surveys: int = Field(description="the floor's survey count (its survey version)")
    received_at: datetime
