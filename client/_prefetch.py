"""Prefetch (thesis §2.3.1): keep the fingerprints of what the device hears now.

"The OIL client maintains a set of fingerprints adaptively, by receiving new fingerprints
from the server based on similarity to the fingerprint at the current location, and by
removing stale cached entries." :func:`prefetch` sends the BSSIDs of the current scan to
``GET /v1/fingerprints/nearby``, which answers with the fingerprinted spaces sharing them
and the floors they are on (with versions). For the ``max_floors`` floors sharing the most
access points it fetches only what changed — nothing when the cached version is current,
a ``since`` delta otherwise — plus their coverage (ETag-revalidated), marks them relevant,
and evicts stale and distant entries to keep the cache bounded. With no network it does
nothing and says so: localization keeps working from the cache.
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass, field
from typing import TYPE_CHECKING, Any

from client._exceptions import TransportError

if TYPE_CHECKING:
    from client._client import OilClient


@dataclass
class PrefetchReport:
    """What one prefetch did."""

    offline: bool = False
    floors: list[tuple[str, str]] = field(default_factory=list)  #: the relevant floors
    fetched: list[tuple[str, str]] = field(default_factory=list)  #: fingerprints transferred
    up_to_date: list[tuple[str, str]] = field(default_factory=list)
    evicted: list[tuple[str, str, str | None]] = field(default_factory=list)
    spaces: int = 0  #: nearby spaces the server reported


def prefetch(
    client: OilClient,
    scan: Mapping[str, float],
    *,
    max_floors: int = 3,
    min_shared: int = 1,
    coverage: bool = True,
) -> PrefetchReport:
    """Bring the cache up to date for the floors that hear ``scan``'s access points."""
    report = PrefetchReport()
    bssids = sorted(scan)
    if not bssids:
        return report
    try:
        near = client._request(
            "GET",
            "/v1/fingerprints/nearby",
            params=[("bssid", b) for b in bssids[:500]],
            retries=client.max_retries,
        ).json()
    except TransportError:
        report.offline = True
        return report
    report.spaces = len(near.get("spaces", []))
    floors = [
        f
        for f in near.get("floors", [])
        if f.get("floor") is not None and int(f.get("max_shared", 0)) >= min_shared
    ][:max_floors]
    cache = client.cache
    for f in floors:
        b, fl, version = f["building"], f["floor"], int(f["version"])
        report.floors.append((b, fl))
        try:
            if cache.version("fingerprints", b, fl) == version:
                cache.touch("fingerprints", b, fl, relevant=True)
                report.up_to_date.append((b, fl))
            else:
                client.fingerprints(b, fl)
                report.fetched.append((b, fl))
            if coverage:
                client.coverage(b, fl)
                cache.touch("coverage", b, fl, relevant=True)
        except TransportError:
            report.offline = True
            break
    report.evicted = cache.evict(keep=set(report.floors))
    return report


def scan_bssids(scan: Any) -> dict[str, float]:
    from client._localizer import scan_mapping

    return scan_mapping(scan)
