"""Request and response schemas of the HTTP API (pydantic; kept apart from the ORM)."""

from __future__ import annotations

import uuid
from datetime import UTC, datetime
from typing import Annotated, Any, Literal

from pydantic import (
    AfterValidator,
    BaseModel,
    BeforeValidator,
    ConfigDict,
    Field,
    StringConstraints,
    ValidationInfo,
    WithJsonSchema,
    field_validator,
)

from oil.floorplan.limits import CONTROL_CHARS, MAX_NAME_LENGTH, NAME_PATTERN

MAX_SCANS_PER_REQUEST = 10_000
MAX_READINGS_PER_SCAN = 1_000
_EARLIEST = datetime(1970, 1, 1, tzinfo=UTC)
_LATEST = datetime(9000, 1, 1, tzinfo=UTC)


def _to_utc(value: datetime) -> datetime:
    try:
        out = value.replace(tzinfo=UTC) if value.tzinfo is None else value.astimezone(UTC)
    except (OverflowError, ValueError) as exc:  # e.g. 0001-01-01T00:00+14:00
        raise ValueError("timestamp out of range") from exc
    if not _EARLIEST <= out < _LATEST:
        raise ValueError("timestamp must lie between 1970 and 9000 (UTC)")
    return out


def _iso_text(value: object) -> object:
    # Only ISO 8601 text: pydantic would read a bare number as Unix seconds (12345 ->
    # 1970-01-01T03:25:45Z), which no client means (the SDK sends ISO 8601 with "Z").
    if not isinstance(value, str | datetime):
        raise ValueError(
            "a timestamp must be an ISO 8601 string, e.g. 2026-01-05T09:00:00Z, "
            f"not {type(value).__name__}"
        )
    if isinstance(value, str) and value.strip().lstrip("+-").replace(".", "", 1).isdigit():
        raise ValueError("a timestamp must be an ISO 8601 string, not a number in a string")
    return value


#: A timestamp (ISO 8601 text); naive ones are taken as UTC. Always returned in UTC.
UTCTimestamp = Annotated[
    datetime,
    BeforeValidator(_iso_text),
    AfterValidator(_to_utc),
    WithJsonSchema({"type": "string", "format": "date-time", "examples": ["2026-01-05T09:00:00Z"]}),
]
BSSID = Annotated[
    str,
    StringConstraints(pattern=r"^[0-9A-Fa-f]{2}(:[0-9A-Fa-f]{2}){5}$"),
    AfterValidator(str.lower),
]
#: A building, floor or space name as binds name it: the limits of
#: :mod:`oil.floorplan.limits`, which every imported name satisfies.
Name = Annotated[
    str, StringConstraints(min_length=1, max_length=MAX_NAME_LENGTH, pattern=NAME_PATTERN)
]


class _In(BaseModel):
    model_config = ConfigDict(extra="forbid")


class ReadingIn(_In):
    """One access point seen in a scan."""

    bssid: BSSID = Field(
        description="MAC address aa:bb:cc:dd:ee:ff", examples=["00:11:22:33:44:55"]
    )
    rssi: float = Field(ge=-120, le=0, allow_inf_nan=False, description="dBm, in [-120, 0]")
    frequency: int | None = Field(
        default=None, ge=1, le=100_000, description="channel centre frequency, MHz"
    )


class ScanIn(_In):
    id: uuid.UUID | None = Field(
        default=None,
        description="the device's id of this scan: sending it again (same content) is a "
        "replay, not a second scan; omit it and every upload stores the scan anew",
    )
    timestamp: UTCTimestamp
    readings: list[ReadingIn] = Field(min_length=1, max_length=MAX_READINGS_PER_SCAN)

    @field_validator("readings")
    @classmethod
    def _unique_bssids(cls, readings: list[ReadingIn]) -> list[ReadingIn]:
        seen: set[str] = set()
        for i, r in enumerate(readings):
            if r.bssid in seen:
                raise ValueError(f"readings.{i}: duplicate bssid {r.bssid} in one scan")
            seen.add(r.bssid)
        return readings


class DeviceIn(_In):
    client_id: Name = Field(description="the device's own stable identifier")
    model: Annotated[
        str, StringConstraints(max_length=MAX_NAME_LENGTH, pattern=f"^[^{CONTROL_CHARS}]*$")
    ] = "unknown"


class ScanBatchIn(_In):
    device: DeviceIn
    scans: list[ScanIn] = Field(min_length=1, max_length=MAX_SCANS_PER_REQUEST)


class ScanBatchOut(BaseModel):
    count: int
    scan_ids: list[int]
    replayed: int = Field(
        default=0, description="how many of the scans were stored by an earlier request"
    )


class BindIn(_In):
    """An interval bind: "I am in ``space`` since ``start`` until ``end``" (thesis §4)."""

    id: uuid.UUID = Field(description="client-generated UUID; the request is idempotent on it")
    building: Name | None = Field(
        default=None, description="building name; optional when the space name is unique"
    )
    space: Name
    start: UTCTimestamp
    end: UTCTimestamp
    device: DeviceIn
    scans: list[ScanIn] | None = Field(
        default=None,
        min_length=1,
        max_length=MAX_SCANS_PER_REQUEST,
        description="inline scans; omit to use this device's uploaded scans in [start, end]",
    )

    @field_validator("end")
    @classmethod
    def _end_after_start(cls, end: datetime, info: ValidationInfo) -> datetime:
        start = info.data.get("start")
        if start is not None and end < start:
            raise ValueError("end is before start")
        return end


class BindOut(BaseModel):
    id: uuid.UUID
    building: str
    space: str
    space_id: int | None
    start: datetime
    end: datetime
    received_at: datetime
    status: Literal["pending", "accepted", "rejected"]
    cluster: int | None
    orphaned: bool
    device: str
    scan_count: int
    filter_details: dict[str, Any]


class FloorOut(BaseModel):
    name: str
    level: int
    elevation: float
    space_count: int


class BuildingSummary(BaseModel):
    name: str
    plan_version: int
    floor_count: int
    space_count: int
    updated_at: datetime


class BuildingOut(BuildingSummary):
    source_format: str | None
    metadata: dict[str, Any]
    floors: list[FloorOut]


class IssueOut(BaseModel):
    severity: str
    code: str
    message: str
    space: str | None = None
    field: str | None = None


class OrphanOut(BaseModel):
    id: uuid.UUID
    space: str


class ImportOut(BaseModel):
    building: str
    plan_version: int
    format: str | None
    floors: int
    spaces: int
    portals: int
    report: list[IssueOut]
    binds_linked: int
    binds_relinked: int
    orphaned_binds: list[OrphanOut]


class Feature(BaseModel):
    type: Literal["Feature"] = "Feature"
    id: str
    geometry: dict[str, Any]
    properties: dict[str, Any]


class FeatureCollection(BaseModel):
    type: Literal["FeatureCollection"] = "FeatureCollection"
    features: list[Feature]
    properties: dict[str, Any] = Field(default_factory=dict)
