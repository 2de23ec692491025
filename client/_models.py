"""Plain, frozen data classes for what the SDK sends and receives.

Each model reads the server's JSON with ``from_json`` (and the wire models write it back
with ``to_json``, for the device cache); nothing public hands out a raw dict.
"""

from __future__ import annotations

import uuid
from collections.abc import Mapping
from dataclasses import dataclass, field
from datetime import UTC, datetime
from typing import Any, Generic, TypeVar

T = TypeVar("T")

#: A JSON object as ``json.loads`` returns it.
JSONObject = Mapping[str, object]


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
    """One access point in a scan: BSSID, RSSI in dBm, frequency in MHz (optional).

    Parameters
    ----------
    bssid : str
        The access point's MAC address.
    rssi : float
        Received signal strength (dBm).
    frequency : int or None, default=None
        Channel frequency (MHz), when the device reports it.

    Examples
    --------
    >>> Reading("aa:bb:cc:dd:ee:01", -61, 2412).to_json()
    {'bssid': 'aa:bb:cc:dd:ee:01', 'rssi': -61.0, 'frequency': 2412}
    """

    bssid: str
    rssi: float
    frequency: int | None = None

    def to_json(self) -> dict[str, object]:
        out: dict[str, object] = {"bssid": self.bssid, "rssi": float(self.rssi)}
        if self.frequency is not None:
            out["frequency"] = int(self.frequency)
        return out


@dataclass(frozen=True, slots=True)
class Scan:
    """A WiFi scan: when, and what was seen; ``id``: the device's id of the scan (the
    SDK assigns one before the first upload when it is None).

    Parameters
    ----------
    timestamp : datetime
        When the scan was taken (naive: UTC).
    readings : tuple of Reading
        The access points heard.
    id : uuid.UUID or None, default=None
        The device's id of the scan, which makes its upload idempotent.

    Examples
    --------
    >>> s = Scan(datetime(2026, 1, 2, 9, 30), (Reading("aa:bb:cc:dd:ee:01", -61),))
    >>> s.to_json()["timestamp"], s.to_json()["readings"]
    ('2026-01-02T09:30:00Z', [{'bssid': 'aa:bb:cc:dd:ee:01', 'rssi': -61.0}])
    """

    timestamp: datetime
    readings: tuple[Reading, ...]
    id: uuid.UUID | None = None

    def to_json(self) -> dict[str, object]:
        out: dict[str, object] = {
            "timestamp": iso(self.timestamp),
            "readings": [r.to_json() for r in self.readings],
        }
        if self.id is not None:
            out["id"] = str(self.id)
        return out


@dataclass(frozen=True, slots=True)
class Bind:
    """A stored interval bind as the server reports it.

    Parameters
    ----------
    id : uuid.UUID
        The bind's id (chosen by the device: a replayed write names the same bind).
    building, space : str
        Where the user said they were.
    start, end : datetime
        The bind's interval.
    status : str
        The bind filter's decision: ``pending``, ``accepted`` or ``rejected``.
    scan_count : int
        Scans in the interval.
    orphaned : bool, default=False
        The space disappeared from a later plan (the bind keeps its name; ``space_id``
        is then None).
    cluster : int or None, default=None
        The bind filter's cluster of the bind, if assigned.
    space_id : int or None, default=None
        The server's id of the space.
    device : str, default=""
        The device model that made it.
    received_at : datetime or None, default=None
        When the server stored it.
    replayed : bool, default=False
        The server answered an earlier identical request (nothing new was stored).
    filter_details : mapping, default={}
        The bind filter's reasons and scores.

    Examples
    --------
    >>> b = Bind.from_json({"id": "6f1c2d3e-0000-4000-8000-000000000001", "building": "32",
    ...                     "space": "32-G918", "start": "2026-01-02T09:30:00Z",
    ...                     "end": "2026-01-02T09:31:00Z", "status": "accepted",
    ...                     "scan_count": 12})
    >>> b.space, b.status, (b.end - b.start).total_seconds(), b.replayed
    ('32-G918', 'accepted', 60.0, False)
    """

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
    filter_details: Mapping[str, object] = field(default_factory=dict)

    @classmethod
    def from_json(cls, data: JSONObject, *, replayed: bool = False) -> Bind:
        d: Any = data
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
    """A floor of a building as the server lists it.

    Parameters
    ----------
    name : str
        The floor's name in the plan (e.g. ``"9"``).
    level : int
        Its level in the building (the floors are listed in this order).
    elevation : float
        The floor's elevation (m).
    space_count : int
        Spaces on the floor.

    Examples
    --------
    >>> Floor.from_json({"name": "9", "level": 9, "elevation": 31.5, "space_count": 40})
    Floor(name='9', level=9, elevation=31.5, space_count=40)
    """

    name: str
    level: int
    elevation: float
    space_count: int

    @classmethod
    def from_json(cls, data: JSONObject) -> Floor:
        d: Any = data
        return cls(d["name"], int(d["level"]), float(d["elevation"]), int(d["space_count"]))


@dataclass(frozen=True, slots=True)
class Building:
    """A building as the server lists it: its plan's version and its floors.

    Parameters
    ----------
    name : str
        The building's name (its key in every call).
    plan_version : int
        Version of the floor plan (a new upload increments it).
    floor_count, space_count : int
        Floors and spaces in the plan.
    floors : tuple of Floor, default=()
        The floors (when the server includes them).
    source_format : str or None, default=None
        The format the plan was imported from.
    metadata : mapping, default={}
        Free-form metadata stored with the plan.

    Examples
    --------
    >>> b = Building.from_json({"name": "32", "plan_version": 2, "floor_count": 1,
    ...                         "space_count": 40, "floors": [{"name": "9", "level": 9,
    ...                         "elevation": 31.5, "space_count": 40}]})
    >>> b.name, b.plan_version, [f.name for f in b.floors]
    ('32', 2, ['9'])
    """

    name: str
    plan_version: int
    floor_count: int
    space_count: int
    floors: tuple[Floor, ...] = ()
    source_format: str | None = None
    metadata: Mapping[str, object] = field(default_factory=dict)

    @classmethod
    def from_json(cls, data: JSONObject) -> Building:
        d: Any = data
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
    """A space of a floor: polygon ring(s) in local metres (None for point-only spaces).

    Parameters
    ----------
    name : str
        The space's name in the plan (e.g. ``"32-G918"``).
    type_code : str
        The plan's room type code.
    category : str
        The space's category (office, corridor, ...).
    centroid : tuple of float
        ``(x, y)`` of its centroid (m).
    floor : str
        The floor it is on.
    polygon : tuple of rings or None, default=None
        Its outline, rings of ``(x, y)`` points; None for a point-only space.

    Examples
    --------
    >>> s = Space.from_feature({"type": "Feature", "properties": {"name": "32-G918",
    ...     "type_code": "OFF", "category": "office", "centroid": [1.0, 1.5], "floor": "9"},
    ...     "geometry": {"type": "Polygon", "coordinates": [[[0, 0], [2, 0], [2, 3], [0, 0]]]}})
    >>> s.name, s.centroid, s.polygon[0][:2]
    ('32-G918', (1.0, 1.5), ((0.0, 0.0), (2.0, 0.0)))
    """

    name: str
    type_code: str
    category: str
    centroid: tuple[float, float]
    floor: str
    polygon: tuple[tuple[tuple[float, float], ...], ...] | None = None

    @classmethod
    def from_feature(cls, feature: JSONObject) -> Space:
        f: Any = feature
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
    """A problem a floor-plan import found (and repaired or reported).

    Parameters
    ----------
    severity : str
        ``"error"``, ``"warning"`` or ``"info"``.
    code : str
        A stable machine-readable code of the issue.
    message : str
        What is wrong, for a person.
    space : str or None, default=None
        The space concerned, if any.
    field : str or None, default=None
        The field concerned, if any.

    Examples
    --------
    >>> i = ValidationIssue("warning", "self_intersection", "ring repaired", space="32-G918")
    >>> i.severity, i.space, i.field
    ('warning', '32-G918', None)
    """

    severity: str
    code: str
    message: str
    space: str | None = None
    field: str | None = None


@dataclass(frozen=True, slots=True)
class ImportReport:
    """What a floor-plan import did: counts, repairs, and binds orphaned by it.

    Parameters
    ----------
    building : str
        The building imported.
    plan_version : int
        The plan's new version.
    format : str or None
        The source format detected.
    floors, spaces, portals : int
        What the new plan holds.
    issues : tuple of ValidationIssue
        What validation found.
    binds_linked, binds_relinked : int
        Binds tied to a space of the new plan (relinked: moved to a new space id).
    orphaned_binds : tuple of (str, str)
        ``(bind id, space name)`` of binds whose space the new plan lacks.

    Examples
    --------
    >>> r = ImportReport.from_json({"building": "32", "plan_version": 2, "floors": 1,
    ...     "spaces": 40, "portals": 12, "binds_linked": 5, "binds_relinked": 1,
    ...     "report": [{"severity": "warning", "code": "dup", "message": "duplicate name"}],
    ...     "orphaned_binds": [{"id": "b1", "space": "32-G999"}]})
    >>> r.plan_version, r.issues[0].code, r.orphaned_binds
    (2, 'dup', (('b1', '32-G999'),))
    """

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
    def from_json(cls, data: JSONObject) -> ImportReport:
        d: Any = data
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

    Parameters
    ----------
    beta : float, default=1.0
        Slope of the map.
    alpha : float, default=0.0
        Offset of the map (dB).
    calibrated : bool, default=True
        Whether the server fitted it from enough data.
    n_pairs : int, default=0
        The paired observations it was fitted on.

    Examples
    --------
    >>> t = RSSITransform(beta=0.9, alpha=-4.0, n_pairs=120)
    >>> t.apply(-60), t.is_identity, RSSITransform().is_identity
    (-58.0, False, True)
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
    (``GET /v1/buildings/{b}/calibration``), at the building's fingerprint ``version``.

    Parameters
    ----------
    building : str
        The building.
    version : int
        The fingerprint version the transforms were fitted at.
    models : mapping of str to RSSITransform, default={}
        Per device model, its transform.

    Examples
    --------
    >>> c = Calibration.from_json({"building": "32", "version": 4, "models": {
    ...     "Pixel 7": {"beta": 1.0, "alpha": 3.0, "n_pairs": 80},
    ...     "Nexus": {"beta": 1.0, "alpha": 9.0, "calibrated": False}}})
    >>> c.for_model("Pixel 7").apply(-70), c.for_model("Nexus").is_identity
    (-67.0, True)
    """

    building: str
    version: int
    models: Mapping[str, RSSITransform] = field(default_factory=dict)

    def for_model(self, model: str) -> RSSITransform:
        """The transform of ``model`` (identity if unknown to the server or uncalibrated)."""
        t = self.models.get(model)
        return t if t is not None and t.calibrated else IDENTITY

    def to_json(self) -> dict[str, object]:
        """The server's JSON form (what :meth:`from_json` reads)."""
        return {
            "building": self.building,
            "version": self.version,
            "models": {
                m: {
                    "beta": t.beta,
                    "alpha": t.alpha,
                    "calibrated": t.calibrated,
                    "n_pairs": t.n_pairs,
                }
                for m, t in self.models.items()
            },
        }

    @classmethod
    def from_json(cls, data: JSONObject) -> Calibration:
        d: Any = data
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


@dataclass(frozen=True, slots=True)
class Fetched(Generic[T]):
    """A versioned download: the parsed ``value``, its ``version`` and the ``etag`` to
    revalidate it with (``If-None-Match``).

    Parameters
    ----------
    value : T
        The parsed document.
    version : int
        Its version on the server.
    etag : str or None, default=None
        The HTTP entity tag to send as ``If-None-Match`` next time.

    Examples
    --------
    >>> f = Fetched(EMPTY_FINGERPRINTS, version=0, etag='"fp-0"')
    >>> f.version, f.etag, len(f.value.spaces)
    (0, '"fp-0"', 0)
    """

    value: T
    version: int
    etag: str | None = None


@dataclass(frozen=True, slots=True)
class FingerprintSpace:
    """One space's fingerprint in the ``oil.fingerprints`` wire form (counts encoding):
    per AP ``(first_bin, c0, c1, ...)``, run-length trimmed RSSI-bin counts.

    Parameters
    ----------
    id : str
        The space's key.
    version : int
        The fingerprint version it last changed at.
    n_scans : int
        Scans aggregated into it.
    aps : mapping of str to tuple of int
        Per BSSID, ``(first_bin, c0, c1, ...)``.
    position : tuple of float or None, default=None
        Its ``(x, y)`` (m), when known.
    pos_sum : tuple of float, default=(0.0, 0.0, 0.0)
        Running sums ``(sum x, sum y, weight)`` of the scans' positions.
    building, floor : str or None, default=None
        Where the space is.

    Examples
    --------
    >>> s = FingerprintSpace.from_json({"id": "32-G918", "version": 3, "n_scans": 4,
    ...                                 "aps": {"aa": [50, 1, 3]}, "position": [2, 5]})
    >>> s.aps["aa"], s.position, FingerprintSpace.from_json(s.to_json()) == s
    ((50, 1, 3), (2.0, 5.0), True)
    """

    id: str
    version: int
    n_scans: int
    aps: Mapping[str, tuple[int, ...]]
    position: tuple[float, float] | None = None
    pos_sum: tuple[float, float, float] = (0.0, 0.0, 0.0)
    building: str | None = None
    floor: str | None = None

    @classmethod
    def from_json(cls, data: JSONObject) -> FingerprintSpace:
        d: Any = data
        pos = d.get("position")
        ps = d.get("pos_sum") or (0.0, 0.0, 0.0)
        return cls(
            id=str(d["id"]),
            version=int(d["version"]),
            n_scans=int(d["n_scans"]),
            aps={str(a): tuple(int(v) for v in c) for a, c in d["aps"].items()},
            position=(float(pos[0]), float(pos[1])) if pos is not None else None,
            pos_sum=(float(ps[0]), float(ps[1]), float(ps[2])),
            building=d.get("building"),
            floor=d.get("floor"),
        )

    def to_json(self) -> dict[str, object]:
        return {
            "id": self.id,
            "version": self.version,
            "n_scans": self.n_scans,
            "position": list(self.position) if self.position is not None else None,
            "pos_sum": list(self.pos_sum),
            "building": self.building,
            "floor": self.floor,
            "aps": {a: list(c) for a, c in self.aps.items()},
        }


@dataclass(frozen=True, slots=True)
class FingerprintSet:
    """A scope's fingerprints (``GET /v1/fingerprints``): a full snapshot (``since`` 0)
    or the changes after version ``since`` with the spaces ``removed`` since then.

    Parameters
    ----------
    version : int
        The scope's fingerprint version.
    since : int
        0 for a snapshot, else the version the delta starts after.
    grid : tuple of int
        ``(lo, hi)`` dBm of the RSSI bins.
    spaces : tuple of FingerprintSpace
        The spaces (changed ones, in a delta).
    removed : tuple of str, default=()
        Spaces removed since ``since`` (deltas only).

    Examples
    --------
    >>> a = FingerprintSpace("a", 1, 2, {"aa": (50, 2)})
    >>> b = FingerprintSpace("b", 2, 1, {"bb": (40, 1)})
    >>> snap = FingerprintSet(1, 0, (-110, 0), (a,))
    >>> new = snap.merged(FingerprintSet(2, 1, (-110, 0), (b,), removed=("a",)))
    >>> new.version, [s.id for s in new.spaces]
    (2, ['b'])
    """

    version: int
    since: int
    grid: tuple[int, int]  #: (lo, hi) dBm of the RSSI bins
    spaces: tuple[FingerprintSpace, ...]
    removed: tuple[str, ...] = ()

    FORMAT = "oil.fingerprints"
    FORMAT_VERSION = 1

    @classmethod
    def from_json(cls, data: JSONObject) -> FingerprintSet:
        d: Any = data
        if d.get("format", cls.FORMAT) != cls.FORMAT or d.get("encoding", "counts") != "counts":
            raise ValueError("not an oil.fingerprints document in the counts encoding")
        g = d.get("grid") or {"lo": -110, "hi": 0}
        return cls(
            version=int(d.get("version", 0)),
            since=int(d.get("since", 0)),
            grid=(int(g["lo"]), int(g["hi"])),
            spaces=tuple(FingerprintSpace.from_json(s) for s in d.get("spaces", ())),
            removed=tuple(str(r) for r in d.get("removed", ())),
        )

    def to_json(self) -> dict[str, object]:
        """The wire document (``oil.fingerprint.wire.from_wire`` reads it)."""
        return {
            "format": self.FORMAT,
            "format_version": self.FORMAT_VERSION,
            "version": self.version,
            "since": self.since,
            "grid": {"lo": self.grid[0], "hi": self.grid[1]},
            "encoding": "counts",
            "spaces": [s.to_json() for s in self.spaces],
            "removed": list(self.removed),
        }

    def merged(self, delta: FingerprintSet) -> FingerprintSet:
        """This snapshot brought up to date by ``delta`` (a snapshot replaces it; a delta
        replaces its spaces wholesale and drops the removed ones).

        Raises ``ValueError`` for a delta from a version newer than this one (a gap: fetch
        a snapshot instead).
        """
        if delta.since == 0:
            return delta
        if delta.since > self.version:
            raise ValueError(
                f"delta since {delta.since} cannot apply to a snapshot at {self.version}"
            )
        spaces = {s.id: s for s in self.spaces}
        spaces.update((s.id, s) for s in delta.spaces)
        for sid in delta.removed:
            spaces.pop(sid, None)
        return FingerprintSet(
            version=max(self.version, delta.version),
            since=0,
            grid=self.grid,
            spaces=tuple(spaces[k] for k in sorted(spaces)),
        )


EMPTY_FINGERPRINTS = FingerprintSet(version=0, since=0, grid=(-110, 0), spaces=())


@dataclass(frozen=True, slots=True)
class ReferenceScanSet:
    """A scope's reference scans (``GET /v1/fingerprints/scans``): the individual scans of
    its accepted binds, readings only, in compressed sparse rows.

    Scan ``i`` was taken in ``spaces[space[i]]``; its readings are ``aps[ap[j]]`` at
    ``rssi[j]`` dBm for ``j`` in ``range(ptr[i], ptr[i + 1])``. ``version`` is the scope's
    fingerprint version (the two change together).

    Parameters
    ----------
    version : int
        The scope's fingerprint version.
    aps : tuple of str
        The AP ids (BSSIDs) the scans hear.
    spaces : tuple of str
        The space keys the scans were taken in.
    space : tuple of int
        Per scan, its index into ``spaces``.
    ptr : tuple of int
        Row pointers: scan ``i``'s readings are ``ptr[i]:ptr[i + 1]`` (``len(space) + 1``
        entries, from 0 to ``len(ap)``).
    ap : tuple of int
        Per reading, its index into ``aps``.
    rssi : tuple of float
        Per reading, dBm.

    Raises
    ------
    ValueError
        If the rows or the indices are inconsistent.

    Examples
    --------
    >>> rs = ReferenceScanSet.from_json(
    ...     {"version": 3, "aps": ["aa", "bb"], "spaces": ["k"], "space": [0, 0],
    ...      "ptr": [0, 2, 3], "ap": [0, 1, 1], "rssi": [-50, -70, -65]}
    ... )
    >>> len(rs), rs.readings(1)
    (2, {'bb': -65.0})
    """

    version: int
    aps: tuple[str, ...]
    spaces: tuple[str, ...]
    space: tuple[int, ...]
    ptr: tuple[int, ...]
    ap: tuple[int, ...]
    rssi: tuple[float, ...]

    FORMAT = "oil.reference_scans"
    FORMAT_VERSION = 1

    def __post_init__(self) -> None:
        n, nnz = len(self.space), len(self.ap)
        if len(self.ptr) != n + 1 or self.ptr[0] != 0 or self.ptr[-1] != nnz:
            raise ValueError("reference scans: ptr must run from 0 to len(ap), one per scan")
        if len(self.rssi) != nnz or any(
            b < a for a, b in zip(self.ptr, self.ptr[1:], strict=False)
        ):
            raise ValueError("reference scans: rssi must match ap, ptr must not decrease")
        for name, idx, size in (("space", self.space, self.spaces), ("ap", self.ap, self.aps)):
            if idx and (min(idx) < 0 or max(idx) >= len(size)):
                raise ValueError(f"reference scans: {name} index out of range")

    @classmethod
    def from_json(cls, data: JSONObject) -> ReferenceScanSet:
        d: Any = data
        if d.get("format", cls.FORMAT) != cls.FORMAT:
            raise ValueError("not an oil.reference_scans document")
        return cls(
            version=int(d.get("version", 0)),
            aps=tuple(str(a).lower() for a in d.get("aps", ())),
            spaces=tuple(str(s) for s in d.get("spaces", ())),
            space=tuple(int(i) for i in d.get("space", ())),
            ptr=tuple(int(i) for i in d.get("ptr", (0,))),
            ap=tuple(int(i) for i in d.get("ap", ())),
            rssi=tuple(float(v) for v in d.get("rssi", ())),
        )

    def to_json(self) -> dict[str, object]:
        return {
            "format": self.FORMAT,
            "format_version": self.FORMAT_VERSION,
            "version": self.version,
            "aps": list(self.aps),
            "spaces": list(self.spaces),
            "space": list(self.space),
            "ptr": list(self.ptr),
            "ap": list(self.ap),
            "rssi": list(self.rssi),
        }

    def __len__(self) -> int:
        return len(self.space)

    def readings(self, i: int) -> dict[str, float]:
        """Scan ``i``'s readings ``{bssid: dBm}``."""
        lo, hi = self.ptr[i], self.ptr[i + 1]
        return {self.aps[a]: v for a, v in zip(self.ap[lo:hi], self.rssi[lo:hi], strict=True)}


EMPTY_REFERENCE_SCANS = ReferenceScanSet(0, (), (), (), (0,), (), ())


@dataclass(frozen=True, slots=True)
class UncertaintyRegion:
    """The Voronoi cell of a bound space (§3.1.1): its site, n(b), r(b) (Eq. 3.1) and
    the unbound members, nearest first.

    Parameters
    ----------
    site : str
        The bound space the cell belongs to.
    centroid : tuple of float
        The site's ``(x, y)`` (m).
    n : int
        Spaces in the cell, n(b).
    r : float
        The cell's radius r(b) (m), the farthest member's distance.
    unbound : tuple of str
        The unbound spaces of the cell, nearest first.
    coverage_version : int
        The coverage version it belongs to.

    Examples
    --------
    >>> u = UncertaintyRegion("32-G918", (2.0, 5.0), 3, 6.5, ("32-G920", "32-G922"), 7)
    >>> u.n, u.unbound[0]
    (3, '32-G920')
    """

    site: str
    centroid: tuple[float, float]
    n: int
    r: float
    unbound: tuple[str, ...]
    coverage_version: int


@dataclass(frozen=True, slots=True)
class Coverage:
    """A floor's Voronoi coverage (``GET .../floors/{f}/coverage``): one cell per bound
    space, and the site each space falls to.

    Parameters
    ----------
    building, floor : str
        The floor.
    version : int
        The coverage version.
    plan_version : int
        The plan version it was computed on.
    spaces, bound : int
        Spaces on the floor, and those with accepted binds.
    coverage : float
        ``bound / spaces``.
    cells : tuple of UncertaintyRegion
        One cell per bound space.
    unassigned : tuple of str
        Spaces no cell reaches.
    site_of : mapping of str to str or None
        Per space, the site of its cell.

    Examples
    --------
    >>> c = Coverage.from_json({"building": "32", "floor": "9", "version": 7, "spaces": 3,
    ...     "bound": 1, "coverage": 0.33, "cells": [{"site": "A", "centroid": [0, 0],
    ...     "n": 2, "r": 4.0, "unbound": ["B"]}], "unassigned": ["C"],
    ...     "site_of": {"A": "A", "B": "A", "C": None}})
    >>> c.region("B").site, c.region("C"), c.region("B").coverage_version
    ('A', None, 7)
    """

    building: str
    floor: str
    version: int
    plan_version: int
    spaces: int
    bound: int
    coverage: float  #: the fraction of the floor's spaces that are bound
    cells: tuple[UncertaintyRegion, ...]
    unassigned: tuple[str, ...]
    site_of: Mapping[str, str | None]
    _by_site: Mapping[str, UncertaintyRegion] = field(
        init=False, repr=False, compare=False, default_factory=dict
    )

    def __post_init__(self) -> None:
        object.__setattr__(self, "_by_site", {c.site: c for c in self.cells})

    @classmethod
    def from_json(cls, data: JSONObject) -> Coverage:
        d: Any = data
        version = int(d.get("version", 0))
        return cls(
            building=str(d["building"]),
            floor=str(d["floor"]),
            version=version,
            plan_version=int(d.get("plan_version", 0)),
            spaces=int(d.get("spaces", 0)),
            bound=int(d.get("bound", 0)),
            coverage=float(d.get("coverage", 0.0)),
            cells=tuple(
                UncertaintyRegion(
                    site=str(c["site"]),
                    centroid=(float(c["centroid"][0]), float(c["centroid"][1])),
                    n=int(c["n"]),
                    r=float(c["r"]),
                    unbound=tuple(str(u) for u in c.get("unbound", ())),
                    coverage_version=version,
                )
                for c in d.get("cells", ())
            ),
            unassigned=tuple(str(u) for u in d.get("unassigned", ())),
            site_of={str(k): (None if v is None else str(v)) for k, v in d["site_of"].items()},
        )

    def to_json(self) -> dict[str, object]:
        """The server's JSON form (what :meth:`from_json` reads)."""
        return {
            "building": self.building,
            "floor": self.floor,
            "version": self.version,
            "plan_version": self.plan_version,
            "spaces": self.spaces,
            "bound": self.bound,
            "coverage": self.coverage,
            "cells": [
                {
                    "site": c.site,
                    "centroid": list(c.centroid),
                    "n": c.n,
                    "r": c.r,
                    "unbound": list(c.unbound),
                }
                for c in self.cells
            ],
            "unassigned": list(self.unassigned),
            "site_of": dict(self.site_of),
        }

    def region(self, space: str) -> UncertaintyRegion | None:
        """The cell ``space`` falls in (its own when bound), or None."""
        site = self.site_of.get(space, space)
        return None if site is None else self._by_site.get(site)


@dataclass(frozen=True, slots=True)
class NearbySpace:
    """A fingerprinted space that heard some of the asked access points.

    Parameters
    ----------
    building : str
        Its building.
    floor : str or None
        Its floor.
    space : str
        The space's key.
    shared : int
        How many of the asked access points it holds.
    version : int
        The space's fingerprint version.
    floor_version : int
        Its floor's fingerprint version.

    Examples
    --------
    >>> NearbySpace("32", "9", "32-G918", shared=4, version=3, floor_version=5).shared
    4
    """

    building: str
    floor: str | None
    space: str
    shared: int  #: how many of the asked access points it holds
    version: int
    floor_version: int


@dataclass(frozen=True, slots=True)
class NearbyFloor:
    """A floor holding nearby spaces, with its fingerprint version (what to prefetch).

    Parameters
    ----------
    building : str
        Its building.
    floor : str or None
        The floor.
    version : int
        The floor's fingerprint version.
    spaces : int
        Its spaces that share asked access points.
    max_shared : int
        The most asked access points any of them holds.

    Examples
    --------
    >>> NearbyFloor("32", "9", version=5, spaces=2, max_shared=4)
    NearbyFloor(building='32', floor='9', version=5, spaces=2, max_shared=4)
    """

    building: str
    floor: str | None
    version: int
    spaces: int
    max_shared: int


@dataclass(frozen=True, slots=True)
class Nearby:
    """``GET /v1/fingerprints/nearby``: spaces sharing the asked APs, most shared first,
    and their floors ranked by shared APs.

    Parameters
    ----------
    bssids : int
        How many access points were asked about.
    spaces : tuple of NearbySpace
        The spaces, most shared first.
    floors : tuple of NearbyFloor
        Their floors, ranked by shared access points.

    Examples
    --------
    >>> n = Nearby.from_json({"bssids": 5, "spaces": [{"building": "32", "floor": "9",
    ...     "space": "32-G918", "shared": 4, "version": 3}], "floors": [{"building": "32",
    ...     "floor": "9", "version": 5, "spaces": 1, "max_shared": 4}]})
    >>> n.spaces[0].space, n.floors[0].version
    ('32-G918', 5)
    """

    bssids: int
    spaces: tuple[NearbySpace, ...]
    floors: tuple[NearbyFloor, ...]

    @classmethod
    def from_json(cls, data: JSONObject) -> Nearby:
        d: Any = data
        return cls(
            bssids=int(d.get("bssids", 0)),
            spaces=tuple(
                NearbySpace(
                    str(s["building"]),
                    s.get("floor"),
                    str(s["space"]),
                    int(s["shared"]),
                    int(s["version"]),
                    int(s.get("floor_version", 0)),
                )
                for s in d.get("spaces", ())
            ),
            floors=tuple(
                NearbyFloor(
                    str(f["building"]),
                    f.get("floor"),
                    int(f["version"]),
                    int(f.get("spaces", 0)),
                    int(f.get("max_shared", 0)),
                )
                for f in d.get("floors", ())
            ),
        )
