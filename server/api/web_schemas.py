"""Schemas of the endpoints the web map needs: who am I, bind review, positions, access
points (pydantic; kept apart from the ORM, like :mod:`server.api.schemas`)."""

from __future__ import annotations

import uuid
from datetime import datetime
from typing import Any, Literal

from pydantic import BaseModel, Field

from server.api.schemas import BSSID, ImportOut, Name, UTCTimestamp, _In

MAX_POSITIONS_PER_REQUEST = 1000

Status = Literal["pending", "accepted", "rejected"]
Override = Literal["accept", "reject", "auto"]


# --------------------------------------------------------------------------- me, devices
class DeviceOut(BaseModel):
    id: int = Field(description="the server's device id (the `{device_id}` of paths)")
    client_id: str
    model: str
    positions_consent: bool = Field(description="the owner opted in to position reports")
    created_at: datetime


class MeOut(BaseModel):
    id: int
    name: str
    role: Literal["admin", "user"]
    devices: list[DeviceOut]


class DeviceRegisterIn(_In):
    client_id: Name = Field(description="the device's own stable identifier")
    model: str = Field(default="unknown", max_length=200, pattern=r"^[^\x00-\x1f]*$")


class ConsentIn(_In):
    consent: bool = Field(
        description="true: store this device's position reports; false: stop, and delete "
        "the ones stored"
    )


class DeletedOut(BaseModel):
    deleted: int = Field(description="how many positions were deleted")


# --------------------------------------------------------------------------- bind review
class AdminBindOut(BaseModel):
    id: uuid.UUID
    building: str
    floor: str | None = Field(description="null when the bind is orphaned")
    space: str
    status: Status
    reason: str | None = Field(description="the filter's reason (its details)")
    score: float | None = Field(description="the filter's score, if its method gives one")
    cluster: int | None
    override: Override
    filter_status: Status | None = Field(
        description="what the automatic filter decided (null: never examined)"
    )
    user: str
    device: str
    device_model: str
    start: datetime
    end: datetime
    received_at: datetime
    scan_count: int
    orphaned: bool


class AdminBindPage(BaseModel):
    items: list[AdminBindOut]
    next_cursor: str | None = Field(description="pass as `cursor` for the next page; null: last")
    limit: int


class OverrideIn(_In):
    override: Override = Field(
        description="accept/reject: a manual status the filter never changes; auto: the "
        "filter decides again"
    )


class OverrideOut(BaseModel):
    bind: AdminBindOut
    fingerprint_version: int = Field(description="the building's fingerprint version after")
    fingerprints_changed: list[str]
    coverage_changed: bool


class SpaceBindStats(BaseModel):
    space: str
    accepted: int
    rejected: int
    pending: int
    total: int
    overridden: int
    rejection_ratio: float | None = Field(description="rejected / (accepted + rejected)")


class BindStatsOut(BaseModel):
    building: str
    floor: str
    spaces: list[SpaceBindStats]


class DryRunImportOut(ImportOut):
    dry_run: bool = Field(description="true: nothing was stored")


# --------------------------------------------------------------------------- positions
class PositionIn(_In):
    id: uuid.UUID | None = Field(
        default=None,
        description="the device's own id of the report: a repeat of it is a replay (the "
        "first stored copy's id is answered), so a retried batch stores nothing twice",
    )
    building: Name
    floor: Name
    space: Name | None = None
    x: float = Field(allow_inf_nan=False, ge=-1e6, le=1e6, description="metres, local frame")
    y: float = Field(allow_inf_nan=False, ge=-1e6, le=1e6, description="metres, local frame")
    probability: float | None = Field(default=None, ge=0, le=1, allow_inf_nan=False)
    uncertainty_m: float | None = Field(
        default=None, ge=0, le=1e5, allow_inf_nan=False, description="radius, metres"
    )
    time: UTCTimestamp
    source: Literal["wifi", "matched"] = Field(
        default="wifi", description="wifi: the localizer; matched: the trajectory matcher"
    )


class PositionBatchIn(_In):
    device_id: int = Field(ge=1, le=2**31 - 1)
    positions: list[PositionIn] = Field(min_length=1, max_length=MAX_POSITIONS_PER_REQUEST)


class PositionBatchOut(BaseModel):
    stored: int
    ids: list[int]


class PositionOut(BaseModel):
    id: int
    time: datetime
    x: float
    y: float
    space: str | None
    probability: float | None
    uncertainty_m: float | None
    source: Literal["wifi", "matched"]


class DevicePositions(BaseModel):
    device_id: int
    client_id: str
    model: str
    user: str
    latest: PositionOut
    trail: list[PositionOut] = Field(description="oldest first; the latest last")


class FloorPositionsOut(BaseModel):
    building: str
    floor: str
    since: datetime
    devices: list[DevicePositions]


class TrackOut(BaseModel):
    type: Literal["FeatureCollection"] = "FeatureCollection"
    properties: dict[str, Any]
    features: list[dict[str, Any]]


# --------------------------------------------------------------------------- access points
class AccessPointOut(BaseModel):
    bssid: str
    spaces: int = Field(description="fingerprinted spaces of the floor that hold it")
    mean_dbm: float = Field(description="mean over every detection on the floor, dBm")


class FloorAccessPointsOut(BaseModel):
    building: str
    floor: str
    fingerprint_version: int
    access_points: list[AccessPointOut]


class SpaceSignalOut(BaseModel):
    space: str
    mean_dbm: float
    detection_rate: float = Field(description="detections / n_scans, in [0, 1]")
    detections: int
    n_scans: int


class AccessPointSpacesOut(BaseModel):
    building: str
    floor: str
    bssid: BSSID
    fingerprint_version: int
    spaces: list[SpaceSignalOut]


__all__ = [
    "AccessPointOut",
    "AccessPointSpacesOut",
    "AdminBindOut",
    "AdminBindPage",
    "BindStatsOut",
    "ConsentIn",
    "DeletedOut",
    "DeviceOut",
    "DevicePositions",
    "DeviceRegisterIn",
    "DryRunImportOut",
    "FloorAccessPointsOut",
    "FloorPositionsOut",
    "MeOut",
    "OverrideIn",
    "OverrideOut",
    "PositionBatchIn",
    "PositionBatchOut",
    "PositionIn",
    "PositionOut",
    "SpaceBindStats",
    "SpaceSignalOut",
    "TrackOut",
]
