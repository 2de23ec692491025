"""Status writes of one transaction: written by primary key, remembered for the stamp.

Every status a transaction writes is logged in its :class:`StatusWrites` and stamped
with the building fingerprint version it takes (``binds.status_version``, migration
0003), which is how other processes' caches find what changed. The new bind's first
examination usually changes only its own row, which no other transaction can see (nor
lock), so that write is held back (``deferred``) and written once, with its stamp.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any

from sqlalchemy.orm import Session
from sqlalchemy.orm.attributes import set_committed_value
from sqlalchemy.orm.util import identity_key

from server.models import BindRow
from server.organic import queries as q

#: ``{bind id: (space id, status)}``
StatusLog = dict[int, tuple[int | None, str]]


@dataclass
class StatusWrites:
    """What one transaction wrote: the status log and the rows held back."""

    log: StatusLog = field(default_factory=dict)
    deferred: list[dict[str, Any]] = field(default_factory=list)

    def by_space(self) -> dict[int, dict[int, str]]:
        """The log as ``{space: {bind: status}}`` (an overlay over committed state)."""
        ov: dict[int, dict[int, str]] = {}
        for bid, (sid, status) in self.log.items():
            if sid is not None:
                ov.setdefault(sid, {})[bid] = status
        return ov


@dataclass(frozen=True, slots=True)
class StatusChange:
    id: int
    status: str
    cluster: int | None
    details: dict[str, Any]


def store_statuses(
    session: Session,
    writes: StatusWrites,
    changes: list[StatusChange],
    space_id: int,
    *,
    defer: bool = False,
) -> None:
    """Write status/cluster/details with one executemany UPDATE by primary key (visible
    to this transaction's reads at once); ORM objects in the session (the new bind) get
    the values as committed state (no second UPDATE at flush). ``defer``: held back until
    :func:`write_deferred` (only for rows no other transaction can see)."""
    rows = []
    for ch in changes:
        writes.log[ch.id] = (space_id, ch.status)
        obj = session.identity_map.get(identity_key(BindRow, ch.id))
        if obj is not None:
            set_committed_value(obj, "status", ch.status)
            set_committed_value(obj, "cluster", ch.cluster)
            set_committed_value(obj, "filter_details", ch.details)
        rows.append(
            {"b_id": ch.id, "b_status": ch.status, "b_cluster": ch.cluster, "b_details": ch.details}
        )
    if rows and defer:
        writes.deferred.extend(rows)
    elif rows:
        session.connection().execute(q.SET_STATUS, rows)


def write_deferred(session: Session, writes: StatusWrites, version: int | None = None) -> set[int]:
    """Write the held-back status rows, stamped with ``version`` if given; their ids."""
    rows, writes.deferred = writes.deferred, []
    if not rows:
        return set()
    if version is None:
        session.connection().execute(q.SET_STATUS, rows)
    else:
        session.connection().execute(
            q.SET_STATUS_STAMPED, [{**r, "b_version": version} for r in rows]
        )
    return {r["b_id"] for r in rows}


def stamp(
    session: Session, writes: StatusWrites, version: int, stamped: set[int] | None = None
) -> StatusLog:
    """Stamp this transaction's status writes with the building version and clear the
    log; ``stamped``: rows already written with it. The stamped log."""
    log, writes.log = writes.log, {}
    for bid in log:
        obj = session.identity_map.get(identity_key(BindRow, bid))
        if obj is not None:
            set_committed_value(obj, "status_version", version)
    ids = [bid for bid in log if not stamped or bid not in stamped]
    for k in range(0, len(ids), 500):
        session.connection().execute(q.STAMP, {"ids": ids[k : k + 500], "v": version})
    return log
