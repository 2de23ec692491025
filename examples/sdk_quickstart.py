"""OIL SDK quickstart: bind where you are, prefetch what you hear, localize on the device.

Run against a server (``make demo`` starts one and prints a user token)::

    python examples/sdk_quickstart.py --server http://127.0.0.1:8000 --token oil_...

``tests/client/test_quickstart.py`` runs :func:`quickstart` against the in-process app.
"""

from __future__ import annotations

import argparse
import tempfile
from datetime import UTC, datetime, timedelta
from pathlib import Path

from client import LocalizeResult, OilClient, OilDevice, Reading, Scan

#: What this phone hears standing in the room (BSSID -> dBm).
HEARD = {"aa:bb:cc:00:00:01": -48.0, "aa:bb:cc:00:00:02": -63.0, "aa:bb:cc:00:00:03": -77.0}


def scans_here(start: datetime, n: int = 3) -> list[Scan]:
    """``n`` scans, 5 s apart, of what the phone hears (1 dB of jitter)."""
    return [
        Scan(
            start + timedelta(seconds=5 * i),
            tuple(Reading(b, v + (i % 2)) for b, v in HEARD.items()),
        )
        for i in range(n)
    ]


def quickstart(client: OilClient, *, cache: Path) -> LocalizeResult:
    """The round trip: read the building, bind a room, prefetch, localize offline."""
    building = client.buildings()[0]
    floor = client.floors(building.name)[0]
    room = next(s for s in client.spaces(building.name, floor.name) if s.category == "room")
    print(f"{building.name}: {building.floor_count} floors, {building.space_count} spaces")

    # 1. "I am in this room since T1 until T2", with the scans taken meanwhile.
    start = datetime.now(UTC) - timedelta(minutes=1)
    scans = scans_here(start)
    bind = client.submit_bind(
        room.name, start, scans[-1].timestamp, scans=scans, building=building.name
    )
    print(f"bind {bind.id} in {bind.space}: {bind.status}")

    # 2. On the device: prefetch the floors this scan hears (thesis §2.3.1) ...
    device = OilDevice(client, cache=cache)
    report = device.prefetch(HEARD)
    print(f"prefetched fingerprints of {report.fetched} (offline: {report.offline})")

    # 3. ... and localize with no network: best space, posterior, uncertainty region.
    result = device.localize(HEARD)
    region = result.region
    print(
        f"you are in {result.space} (p = {result.probability:.2f}) on floor {result.floor}"
        + (f"; {region.n} unbound spaces share its cell" if region else "")
    )
    # 4. Prompting (Algorithm 1, §3.1.2): a prompt to show the user, or None.
    prompt = device.prompt(result)
    print(f"prompt: {prompt.kind if prompt else None}")
    device.close()
    return result


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--server", default="http://127.0.0.1:8000")
    ap.add_argument("--token", required=True, help="a user token (oil admin create-token)")
    a = ap.parse_args()
    with (
        OilClient(base_url=a.server, token=a.token, device_model="quickstart") as client,
        tempfile.TemporaryDirectory(prefix="oil-quickstart-") as cache,
    ):
        quickstart(client, cache=Path(cache))


if __name__ == "__main__":
    main()
