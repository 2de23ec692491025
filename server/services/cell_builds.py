"""Background builds of the floors' cell fingerprints (issue 13 §3): after commit, not on
a read.

*Dirty mark.* A survey's transaction bumps its floor's ``cell_fingerprints.survey_version``
and a plan import bumps the building's ``plan_version``; the floor's stored document is
stale while either differs from what it was built from (``built_survey_version``,
``built_plan_version``). That mark is in the database, committed with the data, so a
crash between a commit and its build loses nothing: the next builder to look finds the
floor (:func:`pending_floors`).

*Claim.* One build per floor at a time, across threads and processes (``oil serve
--workers N``), on SQLite and PostgreSQL alike: a builder claims a floor by a conditional
``UPDATE ... SET build_owner = me, build_until = now + lease WHERE build_owner IS NULL OR
build_until < now`` (one row changed: claimed; PostgreSQL re-checks the condition on the
row a concurrent claimer committed, SQLite has one writer), builds from a read session
(no write transaction is open while it computes: seconds on a mall floor), and stores the
document with the next ``version`` by an ``UPDATE ... WHERE build_owner = me`` that also
releases the claim. A builder that lost its claim (its lease expired and another took
the floor over) stores nothing: no build clobbers a newer one. A crashed builder's claim
expires after ``OIL_CELLS_LEASE_SECONDS``; a failed build keeps its claim for
``poll_seconds`` as a back-off, then the floor is tried again.

*Coalescing.* :class:`CellBuilder` runs one daemon thread per app. It wakes when this
process commits a survey or imports a plan (:meth:`CellBuilder.wake`) and every
``OIL_CELLS_POLL_SECONDS`` (others' commits, a restart), waits until no commit came for
``OIL_CELLS_BUILD_DELAY`` s (at most ``OIL_CELLS_BUILD_MAX_DELAY`` s: a steady stream is
still built), then builds each stale floor it can claim; whatever committed
meanwhile makes the floor stale again and is built by the next pass: a burst of uploads
costs one or two builds, not one per upload. A build reads the floor's counter before its
surveys, so a survey committed during a build is never counted as built.
"""

from __future__ import annotations

import logging
import os
import socket
import threading
import time
import uuid
from collections.abc import Callable
from datetime import timedelta
from typing import Any

from sqlalchemy import and_, or_, select, update
from sqlalchemy.orm import Session

from server.errors import Conflict
from server.models import BuildingRow, FloorRow, utcnow
from server.services import cell_fingerprints as cf
from server.settings import CellSettings
from server.survey_models import CellFingerprintRow

log = logging.getLogger("oil.cells")

SessionFactory = Callable[[], Session]


def _stale() -> Any:
    """The floor's stored document is stale: its surveys or its building's plan changed
    since it was built (a correlated subquery, so a claim can test it in its UPDATE)."""
    c, b = CellFingerprintRow, BuildingRow
    plan = select(b.plan_version).where(b.id == c.building_id).scalar_subquery()
    return and_(
        c.survey_version > 0,
        or_(
            c.built_survey_version.is_(None),
            c.built_survey_version != c.survey_version,
            c.built_plan_version.is_(None),
            c.built_plan_version != plan,
        ),
    )


def pending_floors(session: Session) -> list[int]:
    """The floors whose stored document is stale (surveys or plan changed since it was
    built), claimed or not, by floor id."""
    c = CellFingerprintRow
    rows = session.scalars(select(c.floor_id).where(_stale()).order_by(c.floor_id)).all()
    return [int(f) for f in rows]


def claim(session: Session, *, floor_id: int, owner: str, lease: float) -> bool:
    """Claim a floor's build for ``lease`` seconds (commits); False if another holds it
    or it is no longer stale (another builder stored it since this one listed it: without
    that test a second build of the same data would store a needless next version)."""
    c, now = CellFingerprintRow, utcnow()
    res = session.execute(
        update(c)
        .where(
            c.floor_id == floor_id,
            or_(c.build_owner.is_(None), c.build_until.is_(None), c.build_until < now),
            _stale(),
        )
        .values(build_owner=owner, build_until=now + timedelta(seconds=lease))
    )
    session.commit()
    return bool(res.rowcount)  # type: ignore[attr-defined]


def _mine(floor_id: int, owner: str) -> Any:
    c = CellFingerprintRow
    return and_(c.floor_id == floor_id, c.build_owner == owner)


def release(session: Session, *, floor_id: int, owner: str, hold: float = 0.0) -> None:
    """Give up a claim (``hold`` > 0: keep it that many seconds more, as a back-off)."""
    c = CellFingerprintRow
    values: dict[str, Any] = (
        {"build_until": utcnow() + timedelta(seconds=hold)}
        if hold > 0
        else {"build_owner": None, "build_until": None}
    )
    session.execute(update(c).where(_mine(floor_id, owner)).values(**values))
    session.commit()


#: Runs a floor's build elsewhere: (building id, floor id, version) -> the stored values.
Runner = Callable[[int, int, int], dict[str, Any]]


def build_values(
    rs: Session, *, building: BuildingRow, floor: FloorRow, cells: CellSettings, version: int
) -> dict[str, Any]:
    """A floor's build, as the columns to store: both documents, gzip-compressed, and the
    summary (with ``cpu_s``, the CPU seconds of the thread that built); or, when the build
    is refused (e.g. no route network, which stays so until a new plan), only ``summary``
    naming the refusal."""
    cpu = time.thread_time()
    try:
        dense, compact, summary = cf.build_document(
            rs, building=building, floor=floor, cells=cells, version=version
        )
    except Conflict as exc:
        return {"summary": {"error": exc.detail, "code": exc.code}}
    gz, cgz = cf.gzip_json(dense), cf.gzip_json(compact)
    summary.update(
        gzip_bytes=len(gz),
        compact_gzip_bytes=len(cgz),
        cpu_s=round(time.thread_time() - cpu, 4),
    )
    return {"doc_gz": gz, "doc_compact_gz": cgz, "summary": summary}


def build_floor(
    read: SessionFactory,
    write: SessionFactory,
    *,
    floor_id: int,
    owner: str,
    cells: CellSettings,
    runner: Runner | None = None,
) -> int | None:
    """Build a claimed floor's documents and store them with the next version, releasing
    the claim; the new version (None: nothing new stored — the claim was lost, the floor
    is gone, or the build was refused, e.g. no route network, which is stored in
    ``summary.error`` until the plan changes). ``runner``: where the build runs
    (:mod:`server.services.cell_process`; default: here, in the caller's thread)."""
    t0 = time.perf_counter()
    c = CellFingerprintRow
    with read() as rs:
        # the counter first, then the surveys: what is counted as built was read
        row = rs.execute(select(c.survey_version, c.version).where(c.floor_id == floor_id)).first()
        floor = rs.get(FloorRow, floor_id)
        building = rs.get(BuildingRow, floor.building_id) if floor is not None else None
        if row is None or floor is None or building is None:
            return None
        sv, v, pv, building_id = int(row[0]), int(row[1]), building.plan_version, building.id
        if runner is None:
            values = build_values(rs, building=building, floor=floor, cells=cells, version=v + 1)
    if runner is not None:  # reads the surveys after the counter above, in its own session
        values = runner(building_id, floor_id, v + 1)
    if "doc_gz" in values:
        values["summary"]["build_s"] = round(time.perf_counter() - t0, 4)
        values["version"] = c.version + 1
    with write() as ws:
        res = ws.execute(
            update(c)
            .where(_mine(floor_id, owner))
            .values(
                **values,
                built_survey_version=sv,
                built_plan_version=pv,
                build_owner=None,
                build_until=None,
                updated_at=utcnow(),
            )
        )
        ws.commit()
    if not res.rowcount:  # type: ignore[attr-defined]
        log.warning("cell build of floor %s lost its claim; result dropped", floor_id)
        return None
    return v + 1 if "doc_gz" in values else None


def new_owner() -> str:
    """A builder's name: host, process and a random part (unique per builder)."""
    return f"{socket.gethostname()}:{os.getpid()}:{uuid.uuid4().hex[:8]}"


class CellBuilder:
    """The per-app background builder of stale floors (see the module doc).

    Parameters
    ----------
    read, write : callable
        Session factories: reads (the build) and writes (claims, the stored document).
    cells : CellSettings
        The fingerprints' parameters and the builder's timing (``build_delay``,
        ``poll_seconds``, ``lease_seconds``).
    owner : str, optional
        This builder's name in claims (default: :func:`new_owner`).
    runner : callable, optional
        Where builds run (:class:`server.services.cell_process.ProcessRunner`: a child
        process; default None: in the builder's thread).
    """

    def __init__(
        self,
        read: SessionFactory,
        write: SessionFactory,
        cells: CellSettings,
        *,
        owner: str | None = None,
        runner: Runner | None = None,
    ) -> None:
        self.read, self.write, self.cells = read, write, cells
        self.owner = owner or new_owner()
        self.runner = runner
        self.builds = 0  #: documents this builder stored
        self._wake = threading.Event()
        self._stop = threading.Event()
        self._thread: threading.Thread | None = None

    def wake(self) -> None:
        """Something committed (a survey, a plan): build soon."""
        self._wake.set()

    def start(self) -> None:
        """Start the thread; its first pass (no delay) picks up what a crash left."""
        if self._thread is None:
            self._wake.set()
            self._thread = threading.Thread(target=self._run, daemon=True, name="oil-cells")
            self._thread.start()

    def stop(self, timeout: float = 10.0) -> None:
        """Stop the thread. A build in a child process is abandoned at once (the child is
        ended; the claim released, so the floor, still stale, is built by the next
        builder, e.g. after a restart, without waiting for its lease); one in the
        thread itself finishes first, within ``timeout``. Shutdown must not wait for a
        build: a process manager (Docker: 10 s) kills a server that takes too long,
        leaving the claim for ``lease_seconds``."""
        self._stop.set()
        self._wake.set()
        close = getattr(self.runner, "close", None)
        if close is not None:
            close()  # ends the child (server/services/cell_process.py): the wait returns
        if self._thread is not None:
            self._thread.join(timeout)
            self._thread = None
        if close is not None:
            close()  # a child the thread's last pass may have started meanwhile

    def _run(self) -> None:
        first = True
        while not self._stop.is_set():
            woken = self._wake.wait(self.cells.poll_seconds)
            self._wake.clear()
            if self._stop.is_set() or (woken and not first and not self._settle()):
                return
            first = False
            try:
                self.run_once()
            except Exception:  # noqa: BLE001 - a database outage: log, next poll retries
                log.exception("cell fingerprint builder pass failed")

    def _settle(self) -> bool:
        """Wait for a burst of commits to end: until none came for ``build_delay`` s, at
        most ``build_max_delay`` s in all (a steady stream still gets built); False if
        stopped meanwhile."""
        t_end = time.monotonic() + self.cells.build_max_delay
        while (left := t_end - time.monotonic()) > 0:
            if not self._wake.wait(min(self.cells.build_delay, left)):
                break  # quiet for build_delay s
            self._wake.clear()
            if self._stop.is_set():
                return False
        return not self._stop.is_set()

    def run_once(self, *, raise_errors: bool = False, stoppable: bool = True) -> tuple[int, int]:
        """One pass: build every stale floor this builder can claim; (built, busy) counts,
        ``busy``: stale floors another builder holds. ``stoppable``: the pass ends early
        once :meth:`stop` was called (the thread's passes; :meth:`drain` builds anyway)."""
        with self.read() as rs:
            floors = pending_floors(rs)
        built = busy = 0
        for floor_id in floors:
            if stoppable and self._stop.is_set():
                break
            with self.write() as ws:
                if not claim(
                    ws, floor_id=floor_id, owner=self.owner, lease=self.cells.lease_seconds
                ):
                    busy += 1
                    continue
            try:
                v = build_floor(
                    self.read,
                    self.write,
                    floor_id=floor_id,
                    owner=self.owner,
                    cells=self.cells,
                    runner=self.runner,
                )
            except Exception:
                stopped = self._stop.is_set()  # abandoned by stop(): no back-off
                with self.write() as ws:  # back off: the claim holds for a poll interval
                    hold = 0.0 if stopped else self.cells.poll_seconds
                    release(ws, floor_id=floor_id, owner=self.owner, hold=hold)
                if raise_errors:
                    raise
                if stopped:
                    log.info("cell build of floor %s abandoned at shutdown; still stale", floor_id)
                    break
                log.exception("cell fingerprints of floor %s failed to build", floor_id)
                continue
            if v is not None:
                built += 1
                self.builds += 1
        return built, busy

    def drain(self, timeout: float = 60.0) -> int:
        """Build until no floor is stale (waiting for other builders' claims), in the
        caller's thread; how many documents this call stored. For tests and tools."""
        t_end, built = time.monotonic() + timeout, 0
        while True:
            n, busy = self.run_once(raise_errors=True, stoppable=False)
            built += n
            if not n and not busy:
                return built
            if time.monotonic() > t_end:
                raise TimeoutError(f"floors still stale after {timeout} s")
            if not n:
                time.sleep(0.02)
