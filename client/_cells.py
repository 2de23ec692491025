"""Survey walks and per-cell fingerprints on the SDK side (issue 13 §3).

:class:`Survey` is what ``POST /v1/surveys`` answers; :class:`CellFingerprintSet` is a
floor's ``GET /v1/fingerprints/cells`` document, parsed into the
:class:`oil.fingerprint.cells.CellFingerprints` the device's WiFi emission
(:class:`oil.matching.wifi.CellWiFiModel`) takes, with what the server built it from.
"""

from __future__ import annotations

import uuid
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from datetime import datetime
from typing import TYPE_CHECKING, Any

from client._models import JSONObject, _ts, iso

if TYPE_CHECKING:
    from oil.fingerprint.cells import CellFingerprints
    from oil.matching.emission import EmissionParams
    from oil.matching.wifi import CellWiFiModel


#: ``Accept`` of a cell-fingerprint read: the compact wire form 2 first, form 1 (a server
#: before form 2) otherwise; :class:`CellFingerprintSet` reads both.
CELLS_ACCEPT = "application/vnd.oil.cell-fingerprints.v2+json, application/json;q=0.5"

#: A waypoint of a survey walk: when, and where (the floor's local metres).
Waypoint = tuple[datetime, float, float]


def waypoints_json(waypoints: Sequence[Waypoint]) -> list[dict[str, object]]:
    """Waypoints as the API takes them.

    Parameters
    ----------
    waypoints : sequence of (datetime, float, float)
        ``(time, x, y)``, times increasing.

    Returns
    -------
    list of dict

    Examples
    --------
    >>> waypoints_json([(datetime(2026, 1, 5, 9, 0), 1.0, 2.0)])
    [{'time': '2026-01-05T09:00:00Z', 'x': 1.0, 'y': 2.0}]
    """
    return [{"time": iso(t), "x": float(x), "y": float(y)} for t, x, y in waypoints]


def with_ages(
    scans: list[dict[str, object]], ages: Sequence[Mapping[str, float] | None] | None
) -> list[dict[str, object]]:
    """Scans' JSON with each reading's ``age`` (s before its scan) where ``ages`` has one.

    Parameters
    ----------
    scans : list of dict
        The scans' JSON (``readings`` lists of ``{bssid, rssi}``).
    ages : sequence of (mapping of str to float) or None, optional
        Per scan, ``{bssid: age}``; None: no ages.

    Returns
    -------
    list of dict

    Examples
    --------
    >>> s = [{"timestamp": "2026-01-05T09:00:00Z", "readings": [{"bssid": "aa", "rssi": -60.0}]}]
    >>> with_ages(s, [{"aa": 1.5}])[0]["readings"]
    [{'bssid': 'aa', 'rssi': -60.0, 'age': 1.5}]
    """
    if ages is None:
        return scans
    if len(ages) != len(scans):
        raise ValueError(f"{len(ages)} ages for {len(scans)} scans")
    for s, a in zip(scans, ages, strict=True):
        if not a:
            continue
        readings: Any = s["readings"]
        s["readings"] = [
            {**r, "age": float(a[r["bssid"]])} if r["bssid"] in a else r for r in readings
        ]
    return scans


@dataclass(frozen=True, slots=True)
class Survey:
    """A stored survey walk as the server reports it.

    Parameters
    ----------
    id : uuid.UUID
        The survey's id (chosen by the device: a replay names the same survey).
    building, floor : str
        Where it was walked.
    start, end : datetime
        The walk's span (waypoints and scans).
    waypoints, scan_count, placed_scans : int
        Its waypoints, scans, and the scans the floor's cell fingerprints learn from.
    floor_surveys : int
        The floor's survey count after it.
    replayed : bool, default=False
        True when the server answered an earlier identical request.

    Examples
    --------
    >>> s = Survey.from_json({"id": "6d5f8a4e-0000-4000-8000-000000000001", "building": "b",
    ...     "floor": "F1", "start": "2026-01-05T09:00:00Z", "end": "2026-01-05T09:00:30Z",
    ...     "waypoints": 4, "scan_count": 15, "placed_scans": 14, "floor_surveys": 3})
    >>> s.floor, s.placed_scans, (s.end - s.start).total_seconds()
    ('F1', 14, 30.0)
    """

    id: uuid.UUID
    building: str
    floor: str
    start: datetime
    end: datetime
    waypoints: int
    scan_count: int
    placed_scans: int
    floor_surveys: int
    replayed: bool = False

    @classmethod
    def from_json(cls, data: JSONObject, *, replayed: bool = False) -> Survey:
        d: Any = data
        return cls(
            id=uuid.UUID(str(d["id"])),
            building=str(d["building"]),
            floor=str(d["floor"]),
            start=_ts(d["start"]),
            end=_ts(d["end"]),
            waypoints=int(d["waypoints"]),
            scan_count=int(d["scan_count"]),
            placed_scans=int(d["placed_scans"]),
            floor_surveys=int(d["floor_surveys"]),
            replayed=replayed,
        )


@dataclass(frozen=True, eq=False)
class CellFingerprintSet:
    """A floor's cell fingerprints as served (``GET /v1/fingerprints/cells``).

    Parameters
    ----------
    doc : mapping
        The server's document (the ``cell_fingerprints`` wire form, 1 or the compact 2,
        and what it was built from: ``building``, ``plan_version``, ``grid``, ``surveys``,
        ``scans``; and the WiFi emission's parameters, ``emission``).

    Examples
    --------
    >>> doc = {"kind": "cell_fingerprints", "building": "b", "floor": "F1", "version": 2,
    ...        "plan_version": 1, "bandwidth": 1.5, "ap_ids": ["aa"], "xy": [[0, 0], [3, 0]],
    ...        "weight": [1.0, 0.5], "indptr": [0, 1, 2], "indices": [0, 0],
    ...        "mu_dB10": [400, 250], "grid": {"kind": "area", "spacing": 1.5, "radius": 6.0},
    ...        "surveys": 1, "scans": 4}
    >>> cs = CellFingerprintSet.from_json(doc)
    >>> cs.version, cs.n_cells, cs.fingerprints.mu.ravel().tolist()
    (2, 2, [40.0, 25.0])
    """

    doc: Mapping[str, Any]
    fingerprints: CellFingerprints = field(init=False, repr=False)

    def __post_init__(self) -> None:
        from oil.fingerprint.cells import CellFingerprints

        object.__setattr__(self, "fingerprints", CellFingerprints.from_wire(dict(self.doc)))

    @classmethod
    def from_json(cls, data: JSONObject) -> CellFingerprintSet:
        return cls(dict(data))

    def to_json(self) -> dict[str, Any]:
        return dict(self.doc)

    @property
    def building(self) -> str:
        return str(self.doc.get("building", ""))

    @property
    def floor(self) -> str:
        return str(self.doc["floor"])

    @property
    def version(self) -> int:
        return int(self.doc["version"])

    @property
    def plan_version(self) -> int:
        return int(self.doc.get("plan_version", 0))

    @property
    def n_cells(self) -> int:
        return len(self.fingerprints.xy)

    @property
    def grid(self) -> Mapping[str, Any]:
        """How the cells were cut: ``{"kind": "area", "spacing": m, "radius": m}``."""
        return dict(self.doc.get("grid") or {})

    @property
    def emission(self) -> EmissionParams:
        """The WiFi emission's parameters served with the fingerprints (fitted on the
        held-out half of the survey walks, :func:`oil.matching.emission.fit_emission`);
        a document without them (an older server or cache): the defaults."""
        from oil.matching.emission import EmissionParams

        return EmissionParams.from_wire(self.doc.get("emission"))

    def wifi_model(
        self,
        beta: float | None = None,
        eps: float | None = None,
        *,
        kappa: float | None = None,
        alpha: float | None = None,
    ) -> CellWiFiModel:
        """The WiFi emission over these cells (:class:`oil.matching.wifi.CellWiFiModel`)
        with the served parameters (:attr:`emission`) unless given.

        Parameters
        ----------
        beta : float, optional
            Inverse temperature (default: the served one).
        eps : float, optional
            The emission's outlier floor (default: the served one).
        kappa, alpha : float, optional
            The survey-support variance (default: the served ones).

        Returns
        -------
        CellWiFiModel

        Examples
        --------
        >>> import numpy as np
        >>> doc = {"kind": "cell_fingerprints", "floor": "F1", "version": 1, "bandwidth": 1.5,
        ...        "ap_ids": ["aa"], "xy": [[0, 0], [9, 0]], "weight": [1, 1],
        ...        "indptr": [0, 1, 2], "indices": [0, 0], "mu_dB10": [600, 100],
        ...        "emission": {"beta": 0.02, "eps": 0.001, "kappa": 0.1, "alpha": 5.0,
        ...                     "fitted": "held_out", "walks": 4}}
        >>> m = CellFingerprintSet.from_json(doc).wifi_model(beta=0.01)
        >>> m.beta, m.eps, m.kappa, m.alpha  # beta as given, the rest as served
        (0.01, 0.001, 0.1, 5.0)
        >>> m.n_cells, m.log_emission(m.batch([(["aa"], np.array([-42.0]))])).argmax()
        (2, np.int64(0))
        >>> del doc["emission"]  # an older document: the defaults
        >>> CellFingerprintSet.from_json(doc).wifi_model().kappa
        0.0
        """
        from oil.matching.wifi import CellWiFiModel

        p = self.emission
        return CellWiFiModel(
            self.fingerprints,
            p.beta if beta is None else beta,
            p.eps if eps is None else eps,
            kappa=p.kappa if kappa is None else kappa,
            alpha=p.alpha if alpha is None else alpha,
            noise=p.ap_noise,  # per-AP weights, when the emission carries them
        )
