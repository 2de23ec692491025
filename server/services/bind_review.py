"""Bind review for administrators: filtered binds with keyset pagination, per-space
counts by status, and the rows the review shows (filter reason, score, override).

Pages are ordered by the bind's server id, newest first; the cursor is the last id of a
page (opaque to clients: ``base64url("b<id>")``), so a page never repeats or skips a
bind however many binds arrive meanwhile (new ones have larger ids: they are on page 1).
"""

from __future__ import annotations

import base64
import binascii
from dataclasses import dataclass
from datetime import datetime
from typing import Any

from sqlalchemy import Select, func, select
from sqlalchemy.orm import Session

from server.errors import InvalidInput, NotFound
from server.models import (
    BindRow,
    BindScanRow,
    BuildingRow,
    DeviceRow,
    FloorRow,
    SpaceRow,
    UserRow,
)


@dataclass(frozen=True, slots=True)
class BindQuery:
    """The filters of ``GET /v1/admin/binds`` (None: not filtered)."""

    building: str | None = None
    floor: str | None = None
    space: str | None = None
    status: str | None = None
    orphaned: bool | None = None
    since: datetime | None = None
    until: datetime | None = None


def encode_cursor(bind_id: int) -> str:
    return base64.urlsafe_b64encode(f"b{bind_id}".encode()).decode().rstrip("=")


def decode_cursor(cursor: str) -> int:
    """The bind id a cursor stands for (422 ``query.cursor`` if it is not one of ours)."""
    try:
        raw = base64.urlsafe_b64decode(cursor + "=" * (-len(cursor) % 4)).decode("ascii")
        if not raw.startswith("b") or not raw[1:].isdigit() or len(raw) > 20:
            raise ValueError(raw)
        return int(raw[1:])
    except (ValueError, UnicodeDecodeError, binascii.Error):
        raise InvalidInput("not a cursor this endpoint handed out", field="query.cursor") from None


def _filtered(session: Session, query: BindQuery) -> Select[Any]:
    q = select(BindRow.id)
    if query.floor is not None and query.building is None:
        raise InvalidInput("floor needs building", field="query.floor")
    if query.building is not None:
        b = session.scalar(select(BuildingRow).where(BuildingRow.name == query.building))
        if b is None:
            raise NotFound(f"unknown building {query.building!r}", field="query.building")
        q = q.where(BindRow.building_id == b.id)
        if query.floor is not None:
            f = session.scalar(
                select(FloorRow).where(FloorRow.building_id == b.id, FloorRow.name == query.floor)
            )
            if f is None:
                raise NotFound(f"unknown floor {query.floor!r}", field="query.floor")
            q = q.join(SpaceRow, SpaceRow.id == BindRow.space_id).where(SpaceRow.floor_id == f.id)
    if query.space is not None:
        q = q.where(BindRow.space_name == query.space)
    if query.status is not None:
        q = q.where(BindRow.status == query.status)
    if query.orphaned is not None:
        q = q.where(BindRow.orphaned.is_(query.orphaned))
    if query.since is not None:
        q = q.where(BindRow.start_time >= query.since)
    if query.until is not None:
        q = q.where(BindRow.start_time < query.until)
    return q


def list_binds(
    session: Session, *, query: BindQuery, limit: int, cursor: str | None
) -> tuple[list[dict[str, Any]], str | None]:
    """One page of the filtered binds, newest first, and the next page's cursor."""
    if query.since is not None and query.until is not None and query.until < query.since:
        raise InvalidInput("until is before since", field="query.until")
    q = _filtered(session, query)
    if cursor is not None:
        q = q.where(BindRow.id < decode_cursor(cursor))
    ids = list(session.scalars(q.order_by(BindRow.id.desc()).limit(limit + 1)))
    more = len(ids) > limit
    ids = ids[:limit]
    rows = bind_rows(session, ids)
    return rows, (encode_cursor(ids[-1]) if more and ids else None)


def bind_rows(session: Session, ids: list[int]) -> list[dict[str, Any]]:
    """The review rows of these binds, in the order of ``ids`` (three queries in all)."""
    if not ids:
        return []
    q = (
        select(BindRow, BuildingRow.name, FloorRow.name, UserRow.name, DeviceRow)
        .join(BuildingRow, BuildingRow.id == BindRow.building_id)
        .join(UserRow, UserRow.id == BindRow.user_id)
        .join(DeviceRow, DeviceRow.id == BindRow.device_id)
        .outerjoin(SpaceRow, SpaceRow.id == BindRow.space_id)
        .outerjoin(FloorRow, FloorRow.id == SpaceRow.floor_id)
        .where(BindRow.id.in_(ids))
    )
    got = {r[0].id: r for r in session.execute(q).all()}
    counts = dict(
        session.execute(
            select(BindScanRow.bind_id, func.count())
            .where(BindScanRow.bind_id.in_(ids))
            .group_by(BindScanRow.bind_id)
        ).all()
    )
    return [_row(*got[i], scan_count=int(counts.get(i, 0))) for i in ids if i in got]


def _row(
    bind: BindRow,
    building: str,
    floor: str | None,
    user: str,
    device: DeviceRow,
    *,
    scan_count: int,
) -> dict[str, Any]:
    details = bind.filter_details or {}
    score = details.get("score")
    examined = "reason" in details
    return {
        "id": bind.client_uuid,
        "building": building,
        "floor": floor,
        "space": bind.space_name,
        "status": bind.status,
        "reason": details.get("reason"),
        "score": float(score) if isinstance(score, int | float) else None,
        "cluster": bind.cluster,
        "override": bind.override or "auto",
        "filter_status": details.get("filter_status", bind.status if examined else None),
        "user": user,
        "device": device.client_id,
        "device_model": device.model,
        "start": bind.start_time,
        "end": bind.end_time,
        "received_at": bind.received_at,
        "scan_count": scan_count,
        "orphaned": bind.orphaned,
    }


def find_bind(session: Session, *, client_uuid: Any) -> BindRow:
    bind = session.scalar(select(BindRow).where(BindRow.client_uuid == client_uuid))
    if bind is None:
        raise NotFound(f"no bind {client_uuid}", field="path.bind_id")
    return bind


def bind_stats(session: Session, *, floor: FloorRow) -> list[dict[str, Any]]:
    """Per space of the floor (name order): binds by status, overrides, rejection ratio."""
    spaces = list(
        session.execute(
            select(SpaceRow.id, SpaceRow.name)
            .where(SpaceRow.floor_id == floor.id)
            .order_by(SpaceRow.name)
        ).all()
    )
    counts: dict[int, dict[str, int]] = {sid: {} for sid, _ in spaces}
    for sid, status, overridden, n in session.execute(
        select(BindRow.space_id, BindRow.status, BindRow.override.is_not(None), func.count())
        .join(SpaceRow, SpaceRow.id == BindRow.space_id)
        .where(SpaceRow.floor_id == floor.id)
        .group_by(BindRow.space_id, BindRow.status, BindRow.override.is_not(None))
    ).all():
        c = counts[sid]  # type: ignore[index]  # (not NULL: joined on it)
        c[status] = c.get(status, 0) + int(n)
        if overridden:
            c["overridden"] = c.get("overridden", 0) + int(n)
    out = []
    for sid, name in spaces:
        c = counts[sid]
        acc, rej, pen = c.get("accepted", 0), c.get("rejected", 0), c.get("pending", 0)
        out.append(
            {
                "space": name,
                "accepted": acc,
                "rejected": rej,
                "pending": pen,
                "total": acc + rej + pen,
                "overridden": c.get("overridden", 0),
                "rejection_ratio": rej / (acc + rej) if acc + rej else None,
            }
        )
    return out
