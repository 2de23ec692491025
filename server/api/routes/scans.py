"""``POST /v1/scans``: a device uploads a batch of raw WiFi scans."""

from __future__ import annotations

from fastapi import APIRouter, Request, status
from starlette.concurrency import run_in_threadpool

from server.api.deps import BearerCredentials, JsonBody, writer_session
from server.api.responses import AUTH, errors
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


@router.post(
    "",
    status_code=status.HTTP_201_CREATED,
    response_model=ScanBatchOut,
    summary="Upload a batch of scans",
    response_description="the batch, stored",
    responses=errors(*AUTH, 413, 415),
)
async def upload_scans(
    request: Request, body: ScanBatchIn, credentials: BearerCredentials
) -> ScanBatchOut:
    """Store a batch of scans of one device (all or nothing)."""
    ids = await run_in_threadpool(_store_scans, request, body, credentials)  # one hop
    return ScanBatchOut(count=len(ids), scan_ids=ids)


def _store_scans(request: Request, body: ScanBatchIn, credentials: BearerCredentials) -> list[int]:
    with writer_session(request, credentials) as (session, user):
        return store_scans(
            session,
            user=user,
            client_id=body.device.client_id,
            model=body.device.model,
            scans=to_scan_data(body.scans),
        )
