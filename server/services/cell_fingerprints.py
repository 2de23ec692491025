"""A floor's cell fingerprints, derived from its survey walks (issue 13 §3).

The science is :mod:`oil.fingerprint.cells`, called as the mall evaluation calls it
(``oil.eval.mall``): the floor's cells are :func:`~oil.fingerprint.cells.area_cells` of
the stored route network and plan (a ``spacing`` m grid within ``radius`` m of a route
edge); each survey's scans are placed along its path by
:func:`~oil.fingerprint.cells.place_scans` at the time their fresh readings were heard
(the scan's time less the median age of its readings at most ``max_age`` s old); the
fingerprints are :func:`~oil.fingerprint.cells.fit_cell_fingerprints`, and the WiFi
emission's parameters (``emission``: beta, eps, kappa, alpha) are
:func:`~oil.matching.emission.fit_emission` on the held-out half of the walks, the mall's
fit (the defaults, said in ``fitted``, below two walks). The parameters are
:class:`server.settings.CellSettings` (``OIL_CELLS_*``, the mall's defaults).

Built after commit, never on a read: an upload (or a plan import) only makes the floor's
stored document stale — its ``survey_version`` (bumped in the upload's transaction) or the
building's plan version differs from what the document was built from, a durable "dirty"
mark — and the background builder (:mod:`server.services.cell_builds`) rebuilds it from
the raw surveys and stores it with the next ``version``, in both wire forms (1: every
``mu`` entry; 2: compact, see :mod:`oil.fingerprint.cells`). Reads serve the last stored
document; a device caches it by that version (its ETag). The floor's cells and the
building's route network are kept per process by plan version, as the organic pipeline
keeps its plan memo (:mod:`server.organic.plan`).
"""

from __future__ import annotations

import threading
import time
from collections import OrderedDict
from collections.abc import Callable
from dataclasses import dataclass
from typing import Any

import numpy as np
from sqlalchemy import select
from sqlalchemy.orm import Session

from oil.fingerprint.cells import RouteCells, area_cells, fit_cell_fingerprints, place_scans
from oil.matching.emission import fit_emission
from oil.routes.network import RouteNetwork
from server.errors import Conflict, NotFound
from server.models import BuildingRow, FloorRow, ReadingRow, RouteNetworkRow, ScanRow
from server.services import wire_json
from server.services.buildings import load_building
from server.settings import CellSettings
from server.survey_models import CellFingerprintRow, SurveyRow, SurveyScanRow

#: A placed scan: its BSSIDs, RSSI (dBm) and when it was heard (s after the survey start).
Scan = tuple[tuple[str, ...], np.ndarray, float]


@dataclass(frozen=True, eq=False)
class Walk:
    """One stored survey as :func:`oil.fingerprint.cells.place_scans` takes it.

    Parameters
    ----------
    survey_id : int
        The survey's row id.
    scans : list of (tuple of str, numpy.ndarray, float)
        Its scans with fresh readings, each heard ``t`` s after the survey's start.
    way_t, way_xy : numpy.ndarray
        (W,) waypoint times (s after the start) and (W, 2) positions (m).

    Examples
    --------
    >>> w = Walk(1, [(("aa",), np.array([-50.0]), 3.0), (("aa",), np.array([-60.0]), 9.0)],
    ...          np.array([0.0, 5.0]), np.zeros((2, 2)))
    >>> len(w.placed())  # heard after the path's end: not placed
    1
    """

    survey_id: int
    scans: list[Scan]
    way_t: np.ndarray
    way_xy: np.ndarray

    def placed(self) -> list[Scan]:
        """The scans heard within the path's time span (those the fingerprints use)."""
        return [s for s in self.scans if self.way_t[0] <= s[2] <= self.way_t[-1]]


def heard_offset(ages: np.ndarray, max_age: float) -> float | None:
    """How long before its timestamp a scan was heard: the median age of its readings at
    most ``max_age`` s old (None: every reading is older).

    Parameters
    ----------
    ages : numpy.ndarray
        The readings' ages (s; 0 when the device gave none).
    max_age : float
        Older readings are stale (the mall's ``fresh_scans``).

    Returns
    -------
    float or None

    Examples
    --------
    >>> heard_offset(np.array([0.5, 1.5, 30.0]), 8.0), heard_offset(np.array([9.0]), 8.0)
    (1.0, None)
    """
    fresh = ages[ages <= max_age]
    return float(np.median(fresh)) if len(fresh) else None


def survey_walks(
    session: Session,
    *,
    floor_id: int | None = None,
    survey_id: int | None = None,
    max_age: float,
) -> list[Walk]:
    """The stored surveys of a floor (or one survey) as walks, in upload order; each scan
    keeps only its readings at most ``max_age`` s old (scans left empty are dropped).

    Parameters
    ----------
    session : Session
        Any session.
    floor_id, survey_id : int, optional
        The floor whose surveys, or the one survey, to read.
    max_age : float
        Readings older than this (s) at scan time are dropped.

    Returns
    -------
    list of Walk

    Examples
    --------
    >>> survey_walks(session, floor_id=3, max_age=8.0)  # doctest: +SKIP
    """
    where = SurveyRow.floor_id == floor_id if survey_id is None else SurveyRow.id == survey_id
    surveys = session.execute(
        select(SurveyRow.id, SurveyRow.start_time, SurveyRow.waypoints)
        .where(where)
        .order_by(SurveyRow.id)
    ).all()
    heads = session.execute(
        select(SurveyScanRow.survey_id, ScanRow.id, ScanRow.timestamp, SurveyScanRow.seen)
        .join(SurveyRow, SurveyRow.id == SurveyScanRow.survey_id)
        .join(ScanRow, ScanRow.id == SurveyScanRow.scan_id)
        .where(where)
        .order_by(SurveyScanRow.survey_id, ScanRow.timestamp, ScanRow.id)
    ).all()
    readings = session.execute(
        select(ReadingRow.scan_id, ReadingRow.bssid, ReadingRow.rssi)
        .join(SurveyScanRow, SurveyScanRow.scan_id == ReadingRow.scan_id)
        .join(SurveyRow, SurveyRow.id == SurveyScanRow.survey_id)
        .where(where)
        .order_by(ReadingRow.scan_id, ReadingRow.id)
    ).all()
    r_scan = np.array([r[0] for r in readings], dtype=np.int64)
    r_bssid = np.array([r[1] for r in readings], dtype=object)
    r_rssi = np.array([r[2] for r in readings], dtype=float)
    ids, first = np.unique(r_scan, return_index=True)  # one scan's readings are consecutive
    ends = [*first[1:].tolist(), len(r_scan)]
    bounds = dict(zip(ids.tolist(), zip(first.tolist(), ends, strict=True), strict=True))
    scans: dict[int, list[Scan]] = {sid: [] for sid, _, _ in surveys}
    start = {sid: t0 for sid, t0, _ in surveys}
    for sv, scan_id, ts, seen in heads:
        if scan_id not in bounds:
            continue
        i, j = bounds[scan_id]
        bssids = r_bssid[i:j]
        ages = np.array([(seen or {}).get(b, 0.0) for b in bssids], float)
        off = heard_offset(ages, max_age)
        if off is not None:
            keep = ages <= max_age
            t = (ts - start[sv]).total_seconds() - off
            scans[sv].append((tuple(bssids[keep].tolist()), r_rssi[i:j][keep], t))
    return [
        Walk(sid, scans[sid], np.array([w[0] for w in way], float), np.array([w[1:] for w in way]))
        for sid, _, way in surveys
    ]


class _Memo:
    """A small per-process LRU of values keyed by plan version (thread-safe)."""

    def __init__(self, size: int = 16) -> None:
        self.size = size
        self._items: OrderedDict[tuple[Any, ...], Any] = OrderedDict()
        self._lock = threading.Lock()

    def get(self, key: tuple[Any, ...], make: Callable[[], Any]) -> Any:
        with self._lock:
            if key in self._items:
                self._items.move_to_end(key)
                return self._items[key]
        value = make()
        with self._lock:
            self._items[key] = value
            while len(self._items) > self.size:
                self._items.popitem(last=False)
        return value


_CELLS = _Memo()


def floor_cells(
    session: Session, *, building: BuildingRow, floor: FloorRow, cells: CellSettings
) -> RouteCells:
    """The floor's cells from the stored plan and route network (kept by plan version)."""

    def make() -> RouteCells:
        net_row = session.get(RouteNetworkRow, building.id)
        if net_row is None or net_row.error is not None:
            raise Conflict(
                f"building {building.name!r} has no route network to cut into cells",
                field="query.building",
                code="no-route-network",
            )
        net = RouteNetwork.from_geojson(net_row.geojson)
        plan = load_building(session, name=building.name)
        fl = next(f for f in plan.floors if f.name == floor.name)
        return area_cells(net, fl, spacing=cells.spacing, radius=cells.radius)

    # Row ids and versions repeat across databases (a restore, another deployment's file,
    # tests), so the key also names the database and the building's creation time.
    db = session.get_bind().engine.url.render_as_string(hide_password=True)
    key = (db, building.id, building.created_at, floor.id, building.plan_version, cells.spacing,
           cells.radius)  # fmt: skip
    cells_of: RouteCells = _CELLS.get(key, make)
    return cells_of


def build_document(
    session: Session,
    *,
    building: BuildingRow,
    floor: FloorRow,
    cells: CellSettings,
    version: int,
) -> tuple[dict[str, Any], dict[str, Any], dict[str, Any]]:
    """The floor's cell fingerprints from its surveys: the wire document in form 1 and in
    the compact form 2, and a summary of the build."""
    t0 = time.perf_counter()
    rc = floor_cells(session, building=building, floor=floor, cells=cells)
    walks = survey_walks(session, floor_id=floor.id, max_age=cells.max_age)
    placed = place_scans(
        [(w.scans, w.way_t, w.way_xy) for w in walks], min_readings=cells.min_readings
    )
    m = cells.path_loss_weight if cells.prior == "path_loss" else cells.prior_weight
    fp = fit_cell_fingerprints(
        rc, placed, bandwidth=cells.bandwidth, prior_weight=m, version=version, prior=cells.prior
    )
    emission = fit_emission(
        rc,
        [(w.scans, w.way_t, w.way_xy) for w in walks],
        bandwidth=cells.bandwidth,
        prior_weight=m,
        prior=cells.prior,
    )
    summary = {
        "surveys": len(walks),
        "scans": len(placed.xy),
        "cells": rc.n,
        "aps": len(placed.ap_ids),
        "emission": emission.fitted,
        "fit_s": round(time.perf_counter() - t0, 4),
    }
    extra = {
        "building": building.name,
        "plan_version": building.plan_version,
        "grid": {"kind": "area", "spacing": cells.spacing, "radius": cells.radius},
        "surveys": summary["surveys"],
        "scans": summary["scans"],
        "emission": emission.to_wire(),
    }
    compact = fp.to_wire(compact=True, step=cells.wire_step, arrays=True)
    return {**fp.to_wire(arrays=True), **extra}, {**compact, **extra}, summary


def gzip_json(doc: dict[str, Any]) -> bytes:
    """A document as stored and sent: compact JSON (as ``json.dumps`` with
    ``separators=(",", ":")`` writes it, its integer arrays as lists), gzip level 6.

    The integer arrays (a mall floor's form 1 has 5.4 million means) are written by numpy
    (:mod:`server.services.wire_json`), not item by item: the builder runs in a thread of
    the process that serves requests, and neither the encoding nor the compression holds
    the GIL for long.
    """
    return wire_json.gzip_dumps(doc)


@dataclass(frozen=True, slots=True)
class CellState:
    """A floor's cell-fingerprint state, without the document: enough for an ETag."""

    survey_version: int
    version: int
    fresh: bool  #: the stored document is built from the current surveys and plan
    built: bool  #: a document is stored (possibly stale)
    compact: bool  #: the stored document has the compact form too
    error: str | None  #: the last build's refusal (e.g. no route network), if any
    build_s: float | None  #: what the last build took (s)


def cell_state(session: Session, *, building: BuildingRow, floor: FloorRow) -> CellState:
    """The floor's state (404 before any survey); reads no document."""
    c = CellFingerprintRow
    row = session.execute(
        select(
            c.survey_version,
            c.version,
            c.built_survey_version,
            c.built_plan_version,
            c.doc_gz.is_not(None),
            c.doc_compact_gz.is_not(None),
            c.summary,
        ).where(c.floor_id == floor.id)
    ).first()
    if row is None or row[0] == 0:
        raise NotFound(
            f"no survey walks on floor {floor.name!r} of {building.name!r} yet",
            field="query.floor",
            code="no-surveys",
        )
    sv, v, built_sv, built_pv, has_doc, has_compact, summary = row
    summary = summary or {}
    return CellState(
        survey_version=int(sv),
        version=int(v),
        fresh=built_sv == sv and built_pv == building.plan_version,
        built=bool(has_doc),
        compact=bool(has_compact),
        error=summary.get("error"),
        build_s=summary.get("build_s"),
    )


def stored_document(session: Session, *, floor: FloorRow, compact: bool) -> bytes | None:
    """The floor's stored document (gzip-compressed JSON) in form 2 (``compact``) or 1;
    None if none is stored in that form."""
    c = CellFingerprintRow
    col = c.doc_compact_gz if compact else c.doc_gz
    gz: bytes | None = session.scalar(select(col).where(c.floor_id == floor.id))
    return gz
