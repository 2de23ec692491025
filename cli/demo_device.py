"""The demo's on-device part: prefetch by what the phone hears, then localize offline.

For a few of the bound rooms, a fresh simulated scan is taken at the room's centroid; the
SDK prefetches the fingerprints (and coverage) of the floors hearing its access points
(``GET /v1/fingerprints/nearby``, §2.3.1) into an on-disk cache and localizes on the
device (``oil.localize``), with the best space's uncertainty region (Voronoi cell, §3.1.1).
"""

from __future__ import annotations

import tempfile
from dataclasses import dataclass
from datetime import timedelta
from typing import Any

import numpy as np

from client import LocalizeResult, OilClient, OilDevice


@dataclass(frozen=True, slots=True)
class DeviceFix:
    truth: str
    result: LocalizeResult
    fetched_floors: int


def localize_on_device(
    user: OilClient,
    aps: Any,
    rooms: list[tuple[Any, Any]],
    *,
    t0: Any,
    rng: np.random.Generator,
    n: int = 3,
) -> list[DeviceFix]:
    """Prefetch + localize a fresh scan in up to ``n`` of ``rooms`` ((floor, space) pairs)."""
    device = OilDevice(user, cache=tempfile.mkdtemp(prefix="oil-demo-cache-"))
    out = []
    for k, (floor, space) in enumerate(rooms[:n]):
        scan = aps.scan(space.centroid, floor.level, t0 + timedelta(hours=1, seconds=k), rng)
        report = device.prefetch(scan)
        out.append(DeviceFix(space.name, device.localize(scan), len(report.fetched)))
    device.close()
    return out


def describe(fix: DeviceFix) -> str:
    r = fix.result
    if r.space is None:
        return f"  in {fix.truth:<12s} → unknown ({r.reason})"
    region = (
        f"; its cell holds {r.region.n} unbound spaces within {r.region.r:.1f} m"
        if r.region is not None
        else ""
    )
    return (
        f"  in {fix.truth:<12s} → {r.space} (floor {r.floor}, p={r.probability:.2f}"
        f"{', weak evidence' if r.unknown else ''}){region}"
    )
