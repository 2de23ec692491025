"""``POST /v1/scans``: a device uploads a batch of raw WiFi scans."""

from __future__ import annotations

from fastapi import APIRouter, status

from server.api.deps import CurrentUser, JsonBody, SessionDep
from server.api.schemas import ScanBatchIn, ScanBatchOut, ScanIn
from server.services.scans import ReadingData, ScanData, store_scans

router = APIRouter(prefix="/v1/scans", tags=["scans"], dependencies=[JsonBody])


def to_scan_data(scans: list[ScanIn]) -> list[ScanData]:
    return [
        ScanData(
            timestamp=s.timestamp,
            readings=tuple(ReadingData(r.bssid, r.rssi, r.frequency) for r in s.readings),
        )
        for s in scans
    ]


@router.post("", status_code=status.HTTP_201_CREATED, response_model=ScanBatchOut)
def upload_scans(body: ScanBatchIn, session: SessionDep, user: CurrentUser) -> ScanBatchOut:
    """Store a batch of scans of one device (all or nothing)."""
    ids = store_scans(
        session,
        user=user,
        client_id=body.device.client_id,
        model=body.device.model,
        scans=to_scan_data(body.scans),
    )
    return ScanBatchOut(count=len(ids), scan_ids=ids)
