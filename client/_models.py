"""Plain, frozen data classes for what the SDK sends and receives."""

from __future__ import annotations

import uuid
from dataclasses import dataclass, field
from datetime import UTC, datetime
from typing import Any


def _ts(value: str | datetime) -> datetime:
    if isinstance(value, datetime):
        return value if value.tzinfo else value.replace(tzinfo=UTC)
    return datetime.fromisoformat(value)


def iso(t: datetime) -> str:
    """ISO 8601 in UTC with a ``Z`` (naive datetimes are taken as UTC)."""
    t = t.replace(tzinfo=UTC) if t.tzinfo is None else t.astimezone(UTC)
    return t.isoformat().replace("+00:00", "Z")


@dataclass(frozen=True, slots=True)
class Reading:
    """One access point in a scan: BSSID, RSSI in dBm, frequency in MHz (optional)."""

    bssid: str
    rssi: float
    frequency: int | None = None

    def to_json(self) -> dict[str, Any]:
        out: dict[str, Any] = {"bssid": self.bssid, "rssi": float(self.rssi)}
        if self.frequency is not None:
            out["frequency"] = int(self.frequency)
        return out


@dataclass(frozen=True, slots=True)
class Scan:
    """A WiFi scan: when, and what was seen."""

    timestamp: datetime
    readings: tuple[Reading, ...]

    def to_json(self) -> dict[str, Any]:
        return {"timestamp": iso(self.timestamp), "readings": [r.to_json() for r in self.readings]}


@dataclass(frozen=True, slots=True)
class Bind:
    """A stored interval bind as the server reports it."""

    id: uuid.UUID
    building: str
    space: str
    start: datetime
    end: datetime
    status: str
    scan_count: int
    orphaned: bool = False
    cluster: int | None = None
    space_id: int | None = None
    device: str = ""
    received_at: datetime | None = None
    replayed: bool = False  #: True when the server answered an earlier identical request
    filter_details: dict[str, Any] = field(default_factory=dict)

    @classmethod
    def from_json(cls, d: dict[str, Any], *, replayed: bool = False) -> Bind:
        return cls(
            id=uuid.UUID(d["id"]),
            building=d["building"],
            space=d["space"],
            start=_ts(d["start"]),
            end=_ts(d["end"]),
            status=d["status"],
            scan_count=int(d["scan_count"]),
            orphaned=bool(d.get("orphaned", False)),
            cluster=d.get("cluster"),
            space_id=d.get("space_id"),
            device=d.get("device", ""),
            received_at=_ts(d["received_at"]) if d.get("received_at") else None,
            replayed=replayed,
            filter_details=dict(d.get("filter_details") or {}),
        )


@dataclass(frozen=True, slots=True)
class Floor:
    name: str
    level: int
    elevation: float
    space_count: int

    @classmethod
    def from_json(cls, d: dict[str, Any]) -> Floor:
        return cls(d["name"], int(d["level"]), float(d["elevation"]), int(d["space_count"]))


@dataclass(frozen=True, slots=True)
class Building:
    name: str
    plan_version: int
    floor_count: int
    space_count: int
    floors: tuple[Floor, ...] = ()
    source_format: str | None = None
    metadata: dict[str, Any] = field(default_factory=dict)

    @classmethod
    def from_json(cls, d: dict[str, Any]) -> Building:
        return cls(
            name=d["name"],
            plan_version=int(d["plan_version"]),
            floor_count=int(d["floor_count"]),
            space_count=int(d["space_count"]),
            floors=tuple(Floor.from_json(f) for f in d.get("floors", ())),
            source_format=d.get("source_format"),
            metadata=dict(d.get("metadata") or {}),
        )


@dataclass(frozen=True, slots=True)
class Space:
    """A space of a floor: polygon ring(s) in local metres (None for point-only spaces)."""

    name: str
    type_code: str
    category: str
    centroid: tuple[float, float]
    floor: str
    polygon: tuple[tuple[tuple[float, float], ...], ...] | None = None

    @classmethod
    def from_feature(cls, f: dict[str, Any]) -> Space:
        p, g = f["properties"], f["geometry"]
        rings = None
        if g and g.get("type") == "Polygon":
            rings = tuple(
                tuple((float(x), float(y)) for x, y, *_ in ring) for ring in g["coordinates"]
            )
        cx, cy = p["centroid"]
        return cls(
            p["name"], p["type_code"], p["category"], (float(cx), float(cy)), p["floor"], rings
        )


@dataclass(frozen=True, slots=True)
class ValidationIssue:
    severity: str
    code: str
    message: str
    space: str | None = None
    field: str | None = None


@dataclass(frozen=True, slots=True)
class ImportReport:
    """What a floor-plan import did: counts, repairs, and binds orphaned by it."""

    building: str
    plan_version: int
    format: str | None
    floors: int
    spaces: int
    portals: int
    issues: tuple[ValidationIssue, ...]
    binds_linked: int
    binds_relinked: int
    orphaned_binds: tuple[tuple[str, str], ...]  #: (bind id, space name)

    @classmethod
    def from_json(cls, d: dict[str, Any]) -> ImportReport:
        return cls(
            building=d["building"],
            plan_version=int(d["plan_version"]),
            format=d.get("format"),
            floors=int(d["floors"]),
            spaces=int(d["spaces"]),
            portals=int(d["portals"]),
            issues=tuple(
                ValidationIssue(
                    **{k: i.get(k) for k in ("severity", "code", "message", "space", "field")}
                )
                for i in d.get("report", ())
            ),
            binds_linked=int(d["binds_linked"]),
            binds_relinked=int(d["binds_relinked"]),
            orphaned_binds=tuple((o["id"], o["space"]) for o in d.get("orphaned_binds", ())),
        )


@dataclass(frozen=True, slots=True)
class RSSITransform:
    """``rssi_on_fingerprint_scale = beta * rssi + alpha`` for one device model (Eq. 4.4).

    ``calibrated`` False: the server had too little overlap for this model (identity).
    """

    beta: float = 1.0
    alpha: float = 0.0
    calibrated: bool = True
    n_pairs: int = 0

    def apply(self, rssi: float) -> float:
        return self.beta * float(rssi) + self.alpha

    @property
    def is_identity(self) -> bool:
        return self.beta == 1.0 and self.alpha == 0.0


IDENTITY = RSSITransform(calibrated=False)


@dataclass(frozen=True, slots=True)
class Calibration:
    """A building's per-device-model transforms onto its fingerprint scale
    (``GET /v1/buildings/{b}/calibration``), at the building's fingerprint ``version``."""

    building: str
    version: int
    models: dict[str, RSSITransform] = field(default_factory=dict)

    def for_model(self, model: str) -> RSSITransform:
        """The transform of ``model`` (identity if unknown to the server or uncalibrated)."""
        t = self.models.get(model)
        return t if t is not None and t.calibrated else IDENTITY

    @classmethod
    def from_json(cls, d: dict[str, Any]) -> Calibration:
        return cls(
            building=d["building"],
            version=int(d.get("version", 0)),
            models={
                m: RSSITransform(
                    float(t["beta"]),
                    float(t["alpha"]),
                    bool(t.get("calibrated", True)),
                    int(t.get("n_pairs", 0)),
                )
                for m, t in (d.get("models") or {}).items()
            },
        )
