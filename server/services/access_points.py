"""A floor's access points, read off its stored fingerprints (the 1 dB counts of §2.3.2).

A space's fingerprint holds, per BSSID, how many of its accepted scans heard the AP at each
1 dB bin (``[first_bin, c_first, ...]`` on :data:`oil.fingerprint.counts.GRID`), and how
many scans there were (``n_scans``); so per space and AP the mean dBm is the counts'
weighted bin centre and the detection rate is their sum over ``n_scans`` — the two
quantities of the detection and signal-strength models (§2.3.1). These summaries are what
a map colours rooms by; the full histograms stay in ``GET /v1/fingerprints``.
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import Any

from sqlalchemy import select
from sqlalchemy.orm import Session

from oil.fingerprint.counts import GRID
from server.models import FloorRow, SpaceFingerprintRow


def _sum_and_total(enc: Sequence[int]) -> tuple[float, int]:
    """(Σ dBm·count, Σ count) of one trimmed count row."""
    lo = GRID.lo + int(enc[0])
    total = 0
    weighted = 0.0
    for i, c in enumerate(enc[1:]):
        total += int(c)
        weighted += (lo + i) * int(c)
    return weighted, total


def _fingerprints(session: Session, floor: FloorRow) -> Sequence[SpaceFingerprintRow]:
    return session.scalars(
        select(SpaceFingerprintRow)
        .where(SpaceFingerprintRow.floor_id == floor.id, SpaceFingerprintRow.removed.is_(False))
        .order_by(SpaceFingerprintRow.space_name)
    ).all()


def floor_access_points(session: Session, *, floor: FloorRow) -> list[dict[str, Any]]:
    """Every BSSID heard in the floor's fingerprints: how many spaces hold it and its mean
    dBm over all their detections; most widespread first, then by BSSID."""
    spaces: dict[str, int] = {}
    sums: dict[str, tuple[float, int]] = {}
    for fp in _fingerprints(session, floor):
        for bssid, enc in (fp.aps or {}).items():
            w, n = _sum_and_total(enc)
            if n == 0:
                continue
            spaces[bssid] = spaces.get(bssid, 0) + 1
            sw, sn = sums.get(bssid, (0.0, 0))
            sums[bssid] = (sw + w, sn + n)
    return sorted(
        (
            {"bssid": b, "spaces": spaces[b], "mean_dbm": round(sums[b][0] / sums[b][1], 2)}
            for b in spaces
        ),
        key=lambda a: (-a["spaces"], a["bssid"]),
    )


def access_point_spaces(session: Session, *, floor: FloorRow, bssid: str) -> list[dict[str, Any]]:
    """The spaces of the floor whose fingerprints hold ``bssid``: mean dBm, detections,
    scans and detection rate (space name order)."""
    out = []
    for fp in _fingerprints(session, floor):
        enc = (fp.aps or {}).get(bssid)
        if enc is None:
            continue
        w, n = _sum_and_total(enc)
        if n == 0:
            continue
        scans = max(int(fp.n_scans or 0), n)
        out.append(
            {
                "space": fp.space_name,
                "mean_dbm": round(w / n, 2),
                "detection_rate": round(n / scans, 4),
                "detections": n,
                "n_scans": scans,
            }
        )
    return out
