"""Response models of the derived-state documents (fingerprints, cell fingerprints, nearby,
coverage, route networks, reclassify, the floor-plan export, health).

Their routes build the JSON themselves (cached, ETagged documents); these models are the
contract the OpenAPI document states for them and that the schema-conformance fuzz test
checks the answers against. Members not listed may be added later (``extra`` allowed).
"""

from __future__ import annotations

from typing import Any, Literal

from pydantic import BaseModel, ConfigDict, Field


class _Doc(BaseModel):
    model_config = ConfigDict(extra="allow")


class HealthOut(_Doc):
    status: Literal["ok"] = Field(examples=["ok"])


class ReadyOut(_Doc):
    """The database answered within the readiness bound."""

    status: Literal["ready"] = Field(examples=["ready"])
    database: Literal["ok"] = Field(examples=["ok"])


class SpaceFingerprint(_Doc):
    """One space's fingerprint in the counts encoding of :mod:`oil.fingerprint.wire`."""

    id: str = Field(description="the space's name")
    version: int
    n_scans: int
    n_binds: int | None = None
    position: list[float] | None = Field(description="centroid [x, y], local metres")
    pos_sum: list[float]
    building: str
    floor: str | None
    aps: dict[str, Any] = Field(description="per BSSID: the trimmed signal-strength counts")


class ReferenceScansOut(_Doc):
    """An ``oil.reference_scans`` document: the accepted binds' scans (compressed rows)."""

    format: str = Field(examples=["oil.reference_scans"])
    format_version: int
    version: int = Field(description="the scope's fingerprint version")
    building: str
    floor: str | None
    per_space: int = Field(description="at most this many scans per space (the latest)")
    aps: list[str] = Field(description="the BSSIDs the readings index")
    spaces: list[str] = Field(description="the space names the scans index")
    space: list[int] = Field(description="per scan: its space (an index into spaces)")
    ptr: list[int] = Field(description="scan i's readings are ap/rssi[ptr[i]:ptr[i+1]]")
    ap: list[int] = Field(description="per reading: its AP (an index into aps)")
    rssi: list[int] = Field(description="per reading: dBm, rounded to whole dB")


class FingerprintsOut(_Doc):
    """An ``oil.fingerprints`` wire document of a building or one floor."""

    model_config = ConfigDict(
        extra="allow",
        json_schema_extra={
            "examples": [
                {
                    "format": "oil.fingerprints",
                    "format_version": 2,
                    "version": 7,
                    "since": 0,
                    "grid": {"lo": -120, "hi": 0},
                    "encoding": "counts",
                    "building": "32",
                    "floor": None,
                    "spaces": [],
                    "removed": [],
                }
            ]
        },
    )

    format: str
    format_version: int
    version: int = Field(description="the scope's fingerprint version")
    since: int = Field(description="the version this delta starts after (0: a snapshot)")
    grid: dict[str, float]
    encoding: str
    building: str
    floor: str | None
    spaces: list[SpaceFingerprint]
    removed: list[str] = Field(description="spaces whose fingerprint was removed after since")


class NearbySpace(_Doc):
    building: str
    floor: str | None
    space: str
    shared: int = Field(description="how many of the given BSSIDs the space's fingerprint has")
    version: int
    floor_version: int


class NearbyFloor(_Doc):
    building: str
    floor: str | None
    version: int = Field(description="the floor's fingerprint version")
    spaces: int
    max_shared: int


class NearbyOut(_Doc):
    """What a client should prefetch for the access points it hears (§2.3.1)."""

    bssids: int = Field(description="distinct BSSIDs asked for")
    spaces: list[NearbySpace]
    floors: list[NearbyFloor] = Field(description="floors by most shared APs first")


class CoverageCell(_Doc):
    site: str = Field(description="a bound space")
    centroid: list[float]
    n: int = Field(description="unbound spaces in its Voronoi cell, n(b)")
    r: float = Field(description="the cell's radius r(b), Eq. 3.1")
    unbound: list[str] = Field(description="the cell's unbound spaces, nearest first")


class CoverageOut(_Doc):
    """A floor's discrete Voronoi diagram over its bound spaces (§3.1.1)."""

    building: str
    floor: str
    version: int
    plan_version: int
    spaces: int
    bound: int
    coverage: float = Field(description="bound / spaces")
    cells: list[CoverageCell]
    unassigned: list[str]
    site_of: dict[str, str | None]


class CellGrid(_Doc):
    kind: Literal["area"] = Field(description="oil.fingerprint.cells.area_cells")
    spacing: float = Field(description="grid step, m")
    radius: float = Field(description="cells lie within this distance of a route edge, m")


class CellEmission(_Doc):
    """The floor's WiFi emission parameters (``oil.matching.emission.EmissionParams``),
    fitted with the fingerprints on the held-out half of the survey walks."""

    beta: float = Field(description="inverse temperature, per dB^2")
    eps: float = Field(description="the emission's outlier floor")
    kappa: float = Field(description="survey-support variance factor (0: none)")
    alpha: float = Field(description="weight of the support variance's log")
    fitted: Literal["held_out", "too_few_walks", "no_held_out_scans", "default"] = Field(
        description="held_out, or why these are the defaults"
    )
    walks: int = Field(description="survey walks the fit saw")


class CellPathLoss(_Doc):
    """Each fitted AP's log-distance model (``oil.fingerprint.path_loss``): the cells are
    shrunk towards ``max(intercept + slope * log10(|xy - source_xy| + 1), 0)`` for the APs
    listed (indices into ``ap_ids``), towards ``prior_dB10`` for the others."""

    aps: list[int]
    source_xy: list[list[float]]
    intercept: list[float]
    slope: list[float]


class CellFingerprintsOut(_Doc):
    """A floor's per-cell fingerprints (``oil.fingerprint.cells.CellFingerprints`` wire
    form): cell ``i`` at ``xy[i]`` has the mean scan ``max(rssi + 100, 0)`` over ``ap_ids``
    in tenths of a dB, as compressed sparse rows (``indptr``, ``indices``, ``mu_dB10``).
    Form 2 (``wire`` 2, ``Accept: application/vnd.oil.cell-fingerprints.v2+json``) sends
    the m-estimate's parts instead: ``prior_dB10`` (the floor's mean scan), ``prior_weight``
    m and, per AP (``colptr``), the cells where its local mean is non-zero and those means in
    units of ``step_dB``, both delta-coded down the column (``cell_deltas``,
    ``local_deltas``); ``mu = (weight * local + m * prior) / (weight + m)``."""

    kind: Literal["cell_fingerprints"]
    building: str
    floor: str
    version: int = Field(description="bumped by every rebuild (the ETag names it)")
    plan_version: int
    grid: CellGrid = Field(description="how the cells were cut (to rebuild them on a device)")
    bandwidth: float = Field(description="the fingerprint kernel, m")
    surveys: int = Field(description="survey walks learned from")
    scans: int = Field(description="scans placed along them")
    emission: CellEmission | None = Field(
        default=None, description="the WiFi emission's parameters (absent: the defaults)"
    )
    ap_ids: list[str]
    xy: list[list[float]] = Field(description="per cell: [x, y], local metres")
    weight: list[float] = Field(description="per cell: its support (sum of kernel weights)")
    path_loss: CellPathLoss | None = Field(
        default=None, description="OIL_CELLS_PRIOR=path_loss: the prior's per-AP models"
    )
    indptr: list[int] | None = Field(default=None, description="form 1: the rows")
    indices: list[int] | None = Field(default=None, description="form 1: the rows' APs")
    mu_dB10: list[int] | None = Field(default=None, description="form 1: the rows' means")
    wire: Literal[2] | None = Field(default=None, description="2: the compact form")
    prior_weight: float | None = Field(default=None, description="form 2: m")
    prior_dB10: list[int] | None = Field(default=None, description="form 2: per AP")
    step_dB: float | None = Field(default=None, description="form 2: the local means' unit")
    colptr: list[int] | None = Field(default=None, description="form 2: the APs' columns")
    cell_deltas: list[int] | None = Field(default=None, description="form 2: the cells")
    local_deltas: list[int] | None = Field(default=None, description="form 2: their means")


class GeoFeature(_Doc):
    type: Literal["Feature"]
    id: str | int | None = None
    geometry: dict[str, Any] | None
    properties: dict[str, Any] | None


class GeoFeatureCollection(_Doc):
    """A GeoJSON FeatureCollection in the building's local frame (metres)."""

    type: Literal["FeatureCollection"]
    features: list[GeoFeature]


class ReclassifyOut(_Doc):
    """What a re-run of the erroneous-bind filter over a building changed."""

    model_config = ConfigDict(
        extra="allow",
        json_schema_extra={
            "examples": [
                {
                    "building": "32",
                    "spaces_examined": 12,
                    "binds": 140,
                    "changed": 3,
                    "statuses": {"accepted": 131, "rejected": 9},
                    "fingerprints_changed": 2,
                    "fingerprint_version": 41,
                    "coverage_floors_changed": 1,
                    "method": "contrast",
                }
            ]
        },
    )

    building: str
    spaces_examined: int
    binds: int
    changed: int = Field(description="binds whose status changed")
    statuses: dict[str, int]
    fingerprints_changed: int
    fingerprint_version: int | None
    coverage_floors_changed: int
    method: str
