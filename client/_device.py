"""``OilDevice``: the on-device half of OIL — cache, prefetch, localization, prompting,
tracking, and the offline queue of binds and scans.

An :class:`OilDevice` is built on an :class:`~client.OilClient` (its only way to the
server) and owns, built in its constructor, a :class:`~client.DeviceCache` (on disk), a
:class:`~client.DeviceLocalizer` and a :class:`~client.DevicePrompter`. Dependencies run
one way: device → client → models; the client knows nothing of the device.

Downloads are conditional: the cached ETag goes out as ``If-None-Match`` (304: the cache
is current) and fingerprints ask only for the changes ``since`` the cached version. When
the network is down each read answers from the cache (and raises
:class:`~client.NoResponseError` only if nothing is cached).

:meth:`OilDevice.localize` never touches the network and writes nothing to disk: the
fitted model, the parsed coverage and the calibrations are held in memory and re-read
from the cache only when the cache's generation of that kind moved (the model is refitted
only when fingerprints changed). "Last used" and "relevant" are marked by
:meth:`OilDevice.prefetch` (thesis §2.3.1), which also evicts.

Calibration (thesis §4.4.1, Eq. 4.4): :meth:`OilDevice.prefetch` refreshes the
per-device-model RSSI transforms of the buildings it prefetches; :meth:`OilDevice.localize`
applies this device's to the scan first unless told otherwise (``calibration=``; the
default is the constructor's, kept in ``device.localizer.calibration``).

Position reports (personal data) are off until :meth:`OilDevice.enable_position_reports`
opts this device in on the server; then :meth:`OilDevice.report_position` (one localize
result) and :meth:`OilDevice.report_positions` go through the outbox like binds (below),
each report with its own id; opting out drops the reports still queued.

The cache lives in ``OIL_CACHE_DIR`` (default ``~/.cache/oil``), one directory per server,
unless ``cache=`` names another directory or cache.

Writes made through the device (:meth:`OilDevice.submit_bind`,
:meth:`OilDevice.submit_survey`, :meth:`OilDevice.upload_scans`, the position reports) go
to its outbox first
(:mod:`client._outbox`, a file in the cache directory, on disk before the call goes on),
ids and all, then are sent in the order they were made. What the server has not
acknowledged stays queued — offline, after a lost response, across restarts — and is sent
again by :meth:`OilDevice.flush` and after the next successful network call of the
device; the server stores each id once, so every bind, survey, scan and position report
is stored exactly once. Order matters and is kept: a bind over uploaded scans is sent only after
those scans.
"""

from __future__ import annotations

import hashlib
import json
import logging
import os
import sqlite3
import threading
import time
import uuid
from collections.abc import Callable, Iterable, Mapping, Sequence
from dataclasses import dataclass, field, replace
from datetime import UTC, datetime
from pathlib import Path
from typing import TYPE_CHECKING, Any, Literal, Protocol, TypeVar, cast

from client._cache import CacheEntry, DeviceCache, Kind
from client._cells import CellFingerprintSet, Survey, Waypoint
from client._client import OilClient, ScanLike
from client._clock import shifted
from client._exceptions import (
    APIError,
    AuthenticationError,
    LocalStorageError,
    NoResponseError,
    PermissionDeniedError,
    ServerError,
    TooManyRequestsError,
    UnprocessableEntityError,
)
from client._localizer import (
    CalibrationChoice,
    DeviceLocalizer,
    Localizer,
    LocalizeResult,
    ScanInput,
    scan_mapping,
)
from client._models import (
    EMPTY_FINGERPRINTS,
    Bind,
    Calibration,
    Coverage,
    Fetched,
    FingerprintSet,
    ReferenceScanSet,
)
from client._outbox import EntryKind, Outbox, OutboxEntry
from client._positions import DeviceInfo, Position, PositionSource
from client._prompting import DevicePrompter

if TYPE_CHECKING:
    from client._tracking import DeviceTracker
    from oil.localize.radius_scale import DeviceRadiusScale
    from oil.matching.model import MatchConfig
    from oil.matching.states import StateParams
    from oil.matching.wifi import CellWiFiModel
    from oil.organic.prompting import Prompt, Prompter
    from oil.routes.network import RouteNetwork


class _Document(Protocol):
    """A served document the device caches as its JSON (its version stamped on the row)."""

    @property
    def version(self) -> int: ...

    def to_json(self) -> Any: ...


T = TypeVar("T", bound=_Document)
P = TypeVar("P")

log = logging.getLogger("client")

#: What a parser of a cached document raises when the text is not what the SDK wrote
#: (truncated, damaged, or of another SDK version): the entry is dropped and fetched again.
_UNREADABLE = (ValueError, KeyError, TypeError, IndexError, AttributeError)

#: The device's radius scale (:class:`~oil.localize.radius_scale.DeviceRadiusScale`), a JSON
#: file in the cache directory.
RADIUS_SCALE_FILE = "radius_scale.json"
#: A bind teaches the radius scale only if the device localized within this many seconds
#: before it (the estimate it is compared with).
RADIUS_BIND_WINDOW = 120.0


@dataclass
class PrefetchReport:
    """What one :meth:`OilDevice.prefetch` did.

    Parameters
    ----------
    offline : bool, default=False
        The server could not be reached (the cache was left as it was).
    floors : list of (str, str), default=[]
        The relevant ``(building, floor)`` scopes: the floors sharing most access points.
    fetched : list of (str, str), default=[]
        The floors whose fingerprints were transferred.
    up_to_date : list of (str, str), default=[]
        The floors whose cached fingerprints were current.
    evicted : list of (str, str, str or None), default=[]
        The cache keys evicted afterwards.
    spaces : int, default=0
        Nearby spaces the server reported.

    Examples
    --------
    >>> r = PrefetchReport(floors=[("32", "9"), ("32", "8")], fetched=[("32", "9")])
    >>> r.offline, r.up_to_date, r.spaces
    (False, [], 0)
    """

    offline: bool = False
    floors: list[tuple[str, str]] = field(default_factory=list)  #: the relevant floors
    fetched: list[tuple[str, str]] = field(default_factory=list)  #: fingerprints transferred
    up_to_date: list[tuple[str, str]] = field(default_factory=list)
    evicted: list[tuple[str, str, str | None]] = field(default_factory=list)
    spaces: int = 0  #: nearby spaces the server reported


@dataclass(frozen=True, slots=True)
class Delivery:
    """What became of a bind or a scan batch handed to the device (or found in its outbox).

    ``state``: ``"delivered"`` (the server stored it, now or by an earlier attempt),
    ``"queued"`` (not acknowledged yet: it will be sent again) or ``"failed"`` (the server
    refused it for good; ``error`` says why; it stays in the outbox until discarded).

    Parameters
    ----------
    kind : {"bind", "survey", "scans", "positions"}
        What was handed over.
    id : uuid.UUID
        The bind's or survey's UUID, or the batch's (the device's own).
    state : {"delivered", "queued", "failed"}
        What became of it.
    bind : Bind or None, default=None
        A delivered bind as the server answered it.
    scan_ids : tuple of uuid.UUID, default=()
        The device's ids of the scans it carries.
    server_ids : tuple of int, default=()
        A delivered batch: the server's scan or position ids.
    error : str or None, default=None
        The last error, when not delivered.
    survey : Survey or None, default=None
        A delivered survey walk as the server answered it.

    Examples
    --------
    >>> d = Delivery("scans", uuid.UUID(int=7), "delivered", server_ids=(101, 102))
    >>> d.state, d.server_ids, d.error
    ('delivered', (101, 102), None)
    """

    kind: EntryKind
    id: uuid.UUID  #: the bind's UUID, or a batch's (the device's own)
    state: Literal["delivered", "queued", "failed"]
    bind: Bind | None = None  #: a delivered bind as the server answered it
    scan_ids: tuple[uuid.UUID, ...] = ()  #: the device's ids of the scans it carries
    server_ids: tuple[int, ...] = ()  #: a delivered batch: the server's scan / position ids
    error: str | None = None
    survey: Survey | None = None  #: a delivered survey walk as the server answered it


#: Errors after which an outbox entry stays queued (the next flush sends it again);
#: any other error response fails the entry for good.
#: The server's codes for a device time off its clock (server/services/device_clock.py).
_CLOCK_CODES = ("time-in-future", "time-too-early")

_TRANSIENT = (
    NoResponseError,
    ServerError,
    TooManyRequestsError,
    AuthenticationError,
    PermissionDeniedError,
)


#: Errors after which a cached read answers from the cache (and a prefetch reports
#: offline): no response, or a server that cannot serve now (5xx, 429: e.g. its database
#: is down). 401/403 and other 4xx are raised: the cache cannot make them right.
_UNAVAILABLE = (NoResponseError, ServerError, TooManyRequestsError)


def default_cache_dir(base_url: str) -> Path:
    """``$OIL_CACHE_DIR`` (default ``~/.cache/oil``) / a short hash of the server URL."""
    root = os.environ.get("OIL_CACHE_DIR") or str(Path.home() / ".cache" / "oil")
    return Path(root) / hashlib.sha1(base_url.encode()).hexdigest()[:12]


class OilDevice:
    """One device's OIL: cached downloads, prefetch, localization and prompting.

    Parameters
    ----------
    client : OilClient
        The way to the server (this device's user and token).
    cache : DeviceCache, str or Path, optional
        The cache, or its directory (default: :func:`default_cache_dir` of the server).
    device_model : str, optional
        Selects this device's calibration transform (default: ``client.device_model``).
    calibration : RSSITransform, "auto" or None, default="auto"
        Default calibration of :meth:`localize` (see :class:`~client.DeviceLocalizer`).
    method : {"oil", "thesis"}, default="oil"
        The localizer (see :class:`~client.DeviceLocalizer`).
    localizer : Localizer, optional
        An unfitted localizer to use instead of ``method``'s.
    prompter : oil.organic.prompting.Prompter, optional
        Algorithm 1's state (default: the thesis's defaults).
    max_floors : int, default=3
        Prefetch: the floors sharing most access points with the scan, at most this many.
    min_shared : int, default=1
        Prefetch: a floor must share at least this many access points with the scan.
    prefetch_coverage : bool, default=True
        Prefetch also the coverage of those floors (the uncertainty regions).
    reference_scans : bool, default=True
        Prefetch also those floors' reference scans (``GET /v1/fingerprints/scans``) and fit
        the localizer with them (``method="oil"``: the k-NN half of the default localizer,
        as ``oil eval uji`` runs it). False: fingerprints only (a smaller download).
    clock : callable, default=time.time
        For prompting's timers.
    outbox : Outbox, str or Path, optional
        The queue of binds and scans for the server, or its directory (default: the
        cache's directory).
    delivery_horizon : float, default=0.0
        Retry horizon of each outbox delivery (seconds; 0: one attempt per entry and
        flush — the outbox itself is the retry: what fails stays queued).
    clock_correction : bool, default=True
        Move the device times of binds, scans, surveys and position reports onto the
        server's clock before their first attempt (by :attr:`clock_offset`); False: sent
        as the device's clock read them.
    clock_offset : float, optional
        Seconds to add to the device's times, instead of the offset learned from the
        server's ``Date`` headers (``client.server_clock``); settable later.

    Each bind also teaches the device its own radius scale: the localization made just
    before it (within :data:`RADIUS_BIND_WINDOW` s) is compared with the bound space's
    position (:meth:`DeviceLocalizer.observe_bind`,
    :class:`~oil.localize.radius_scale.DeviceRadiusScale`), the scale is saved in the
    cache directory (:data:`RADIUS_SCALE_FILE`) and :meth:`LocalizeResult.radius` applies
    it; ``result.localization.radius()`` stays the population radius.

    Examples
    --------
    Offline, a bind waits in the outbox and localization runs from the (empty) cache:

    >>> import httpx, tempfile
    >>> def down(request):
    ...     raise httpx.ConnectError("no route to host")
    >>> c = OilClient(base_url="http://oil.test", token="tok",
    ...               transport=httpx.MockTransport(down), retry_horizon=0)
    >>> d = tempfile.TemporaryDirectory()
    >>> dev = OilDevice(c, cache=d.name)
    >>> t = datetime(2026, 1, 2, 9, 30)
    >>> dev.submit_bind("32-G918", t, t.replace(minute=31), building="32").state
    'queued'
    >>> dev.prefetch({"aa:bb:cc:dd:ee:01": -50}).offline
    True
    >>> dev.localize({"aa:bb:cc:dd:ee:01": -50}).reason, [p.kind for p in dev.pending()]
    ('no_fingerprints', ['bind'])
    >>> dev.close(); d.cleanup()
    """

    def __init__(
        self,
        client: OilClient,
        *,
        cache: DeviceCache | str | Path | None = None,
        device_model: str | None = None,
        calibration: CalibrationChoice = "auto",
        method: Literal["oil", "thesis"] = "oil",
        localizer: Localizer | None = None,
        prompter: Prompter | None = None,
        max_floors: int = 3,
        min_shared: int = 1,
        prefetch_coverage: bool = True,
        reference_scans: bool = True,
        clock: Callable[[], float] = time.time,
        outbox: Outbox | str | Path | None = None,
        delivery_horizon: float = 0.0,
        clock_correction: bool = True,
        clock_offset: float | None = None,
    ) -> None:
        self.client = client
        #: Whether device times are moved onto the server's clock (see :attr:`clock_offset`).
        self.clock_correction = bool(clock_correction)
        self._clock_offset = clock_offset
        if not isinstance(cache, DeviceCache):
            cache = DeviceCache(cache if cache is not None else default_cache_dir(client.base_url))
        self.cache = cache
        self.device_model = device_model if device_model is not None else client.device_model
        self.localizer = DeviceLocalizer(
            method=method,
            localizer=localizer,
            device_model=self.device_model,
            calibration=calibration,
        )
        self.prompter = DevicePrompter(prompter=prompter, clock=clock)
        self.max_floors = max_floors
        self.min_shared = min_shared
        self.prefetch_coverage = prefetch_coverage
        self.use_reference_scans = reference_scans
        # What the hot path holds in memory, with the cache generation it was read at.
        self._seen: dict[Kind, int] = {
            "fingerprints": -1,
            "scans": -1,
            "coverage": -1,
            "calibration": -1,
        }
        self._coverage: dict[tuple[str, str], Coverage] = {}
        self._routes: dict[str, tuple[int, RouteNetwork]] = {}
        self._cell_models: dict[tuple[str, str], tuple[tuple[Any, ...], Any]] = {}
        #: Whether this device reports its estimates (:meth:`enable_position_reports`).
        self.reports_positions = False
        if not isinstance(outbox, Outbox):
            outbox = Outbox(outbox if outbox is not None else self.cache.directory)
        self.outbox = outbox
        self.delivery_horizon = float(delivery_horizon)
        self._flushing = threading.Lock()
        # The radius scale learned from this device's binds persists in its cache directory.
        self._clock = clock
        self._last: tuple[float, LocalizeResult] | None = None
        self._scale_path = self.cache.directory / RADIUS_SCALE_FILE
        self.localizer.radius_scale_ = _load_scale(self._scale_path)

    def close(self) -> None:
        self.cache.close()
        self.outbox.close()

    # -- the device's clock against the server's -------------------------------------------
    @property
    def clock_offset(self) -> float | None:
        """Seconds added to this device's times before they are sent (server − device):
        the one set (constructor or assignment), else the one learned from the server's
        ``Date`` headers (``client.server_clock``; None: no response yet); None when
        :attr:`clock_correction` is off. Assign a float to override, None to learn again."""
        if not self.clock_correction:
            return None
        if self._clock_offset is not None:
            return self._clock_offset
        return self.client.server_clock.offset

    @clock_offset.setter
    def clock_offset(self, value: float | None) -> None:
        self._clock_offset = None if value is None else float(value)

    def _corrected(self, entry: OutboxEntry) -> OutboxEntry | str:
        """The entry as it is to be sent: before its first attempt its device times are
        moved by :attr:`clock_offset` and stored so (every retry sends the same body, a
        replay on the server). A device that never heard from the server asks
        ``GET /healthz`` first (its ``Date`` teaches the offset: an upload is never sent
        unmoved next to moved ones); no answer: the error, and the entry waits as it is.
        A server without ``Date``: the times as the device's clock read them."""
        if entry.clock_offset is not None:
            return entry  # attempted before: sent again as it was
        if (
            self.clock_correction
            and self.clock_offset is None
            and self.client.server_clock.responses == 0
        ):
            try:
                self.client._call("GET", "/healthz", idempotent=False)
            except NoResponseError as exc:
                return str(exc)
            except APIError:
                pass  # an answer all the same
        offset = self.clock_offset or 0.0
        body = shifted(entry.kind, entry.body, offset) if offset else entry.body
        try:
            return self.outbox.corrected(entry.key, body, offset) or entry
        except sqlite3.Error as exc:  # not stored: sent later, once the body sent is kept
            return f"cannot store the body to send: {exc}"

    def _recorrected(self, entry: OutboxEntry, exc: APIError) -> OutboxEntry | None:
        """After a 422 for a device time off the server's clock (nothing was stored): the
        entry moved by the offset learned since (that answer's ``Date`` included), to be
        sent once more; None if there is no better offset."""
        offset = self.clock_offset
        if exc.code not in _CLOCK_CODES or offset is None or entry.clock_offset is None:
            return None
        if abs(offset - entry.clock_offset) < 1.0:
            return None  # the same clock: the time itself is wrong
        body = shifted(entry.kind, entry.body, offset - entry.clock_offset)
        return self.outbox.corrected(entry.key, body, offset, again=True)

    # -- writes: the outbox (offline-safe, exactly once) ----------------------------------
    def submit_bind(
        self,
        space: str,
        start: datetime,
        end: datetime,
        *,
        scans: Sequence[ScanLike] | None = None,
        bind_id: uuid.UUID | str | None = None,
        building: str | None = None,
    ) -> Delivery:
        """Bind "I am in ``space`` since ``start`` until ``end``" (as
        :meth:`OilClient.submit_bind`), through the outbox: stored on the device first,
        then sent after everything made before it. Offline it answers ``"queued"``."""
        body, bid, ids = self.client._bind_body(
            space, start, end, scans=scans, bind_id=bind_id, building=building
        )
        self._enqueue("bind", bid, body, bind_id=bid, scan_ids=ids)
        self._learn_radius(space, building)
        return self._sent("bind", bid)

    def _enqueue(
        self,
        kind: EntryKind,
        key: uuid.UUID,
        body: dict[str, object],
        *,
        bind_id: uuid.UUID | None = None,
        scan_ids: tuple[uuid.UUID, ...] = (),
    ) -> None:
        """Store a write in the outbox; one it cannot store (a full disk) raises
        :class:`LocalStorageError` carrying the ids to make the same write again with."""
        try:
            self.outbox.put(kind, key, body)
        except LocalStorageError as exc:
            exc.bind_id, exc.scan_ids = bind_id, scan_ids
            raise

    def _learn_radius(self, space: str, building: str | None) -> None:
        """The bind's truth against the localization just before it (within
        :data:`RADIUS_BIND_WINDOW` s): one more residual for this device's radius scale,
        saved in the cache directory."""
        if self._last is None or self._clock() - self._last[0] > RADIUS_BIND_WINDOW:
            return
        res = self._last[1]
        b = building if building is not None else res.building
        if b is None or self.localizer.observe_bind(res, b, space) is None:
            return
        self._last = None  # one bind per localization
        scale = self.localizer.radius_scale_
        assert scale is not None  # observe_bind made it
        # a temporary name of this writer's own (two processes on one directory), replaced whole
        tmp = self._scale_path.with_name(f"radius_scale.{os.getpid()}-{uuid.uuid4().hex[:8]}.tmp")
        try:
            tmp.write_text(json.dumps(scale.to_dict()))
            tmp.replace(self._scale_path)
        except OSError as exc:  # the bind is queued already: a full disk must not say otherwise
            tmp.unlink(missing_ok=True)
            log.warning("cannot save the radius scale to %s (%s): kept in memory", tmp, exc)

    def upload_scans(
        self, scans: Iterable[ScanLike], *, scan_ids: Sequence[uuid.UUID | str] | None = None
    ) -> Delivery:
        """Upload a batch of scans (as :meth:`OilClient.upload_scans`), through the
        outbox: ids assigned and stored on the device first, then sent in order."""
        body, ids = self.client._scans_body(scans, scan_ids)
        key = uuid.uuid4()
        self._enqueue("scans", key, body, scan_ids=ids)
        return self._sent("scans", key)

    def submit_survey(
        self,
        building: str,
        floor: str,
        waypoints: Sequence[Waypoint],
        scans: Sequence[ScanLike],
        *,
        ages: Sequence[Mapping[str, float] | None] | None = None,
        survey_id: uuid.UUID | str | None = None,
        scan_ids: Sequence[uuid.UUID | str] | None = None,
    ) -> Delivery:
        """Store a survey walk (as :meth:`OilClient.submit_survey`) through the outbox:
        the survey's and its scans' ids are made and the request stored on the device
        first, then sent after everything made before it; a repeat is a replay on the
        server. Offline it answers ``"queued"``; a delivered one carries ``survey``.

        Parameters
        ----------
        building, floor : str
            Where the walk was made.
        waypoints : sequence of (datetime, float, float)
            The timed path ``(time, x, y)``, times increasing (the floor's local metres).
        scans : sequence of Scan or mapping
            The scans taken along it.
        ages : sequence of (mapping of str to float) or None, optional
            Per scan, its readings' ages ``{bssid: seconds before the scan}``.
        survey_id : uuid.UUID or str, optional
            The survey's id (default: a new UUID).
        scan_ids : sequence of uuid.UUID or str, optional
            The scans' ids (default: their own, else new UUIDs).

        Returns
        -------
        Delivery
            ``kind`` ``"survey"``, its ``id`` the survey's.

        Examples
        --------
        >>> import httpx, tempfile
        >>> def down(request):
        ...     raise httpx.ConnectError("no route to host")
        >>> c = OilClient(base_url="http://oil.test", token="tok",
        ...               transport=httpx.MockTransport(down), retry_horizon=0)
        >>> d = tempfile.TemporaryDirectory()
        >>> dev = OilDevice(c, cache=d.name)
        >>> t = datetime(2026, 1, 2, 9, 30)
        >>> way = [(t, 1.0, 5.0), (t.replace(second=10), 11.0, 5.0)]
        >>> scan = {"timestamp": "2026-01-02T09:30:05Z",
        ...         "readings": [{"bssid": "aa:bb:cc:dd:ee:01", "rssi": -60.0}]}
        >>> s = dev.submit_survey("tiny", "1", way, [scan])
        >>> s.kind, s.state, len(s.scan_ids)
        ('survey', 'queued', 1)
        >>> dev.close(); d.cleanup()
        """
        body, sid, ids = self.client._survey_body(
            building, floor, waypoints, scans, ages=ages, survey_id=survey_id, scan_ids=scan_ids
        )
        self._enqueue("survey", sid, body, bind_id=sid, scan_ids=ids)
        return self._sent("survey", sid)

    def flush(self, *, horizon: float | None = None) -> list[Delivery]:
        """Send the queued entries, oldest first, until one gets no answer (it and the
        rest stay queued, in order); entries the server refuses for good are marked
        failed and skipped. What happened to each entry tried. ``horizon``: the retry
        horizon of each delivery (default: ``delivery_horizon``)."""
        done: list[Delivery] = []
        with self._flushing:
            for entry in self.outbox.entries("queued"):
                d = self._deliver(entry, self.delivery_horizon if horizon is None else horizon)
                done.append(d)
                if d.state == "queued":
                    break
        return done

    def pending(self) -> list[Delivery]:
        """The outbox: entries queued or failed, oldest first."""
        return [_delivery(e, e.state, error=e.error) for e in self.outbox.entries()]

    def _deliver(self, entry: OutboxEntry, horizon: float) -> Delivery:
        sent = self._corrected(entry)
        if isinstance(sent, str):  # no answer to the clock's question: try later
            self._mark("attempted", entry.key, sent)
            return _delivery(entry, "queued", error=sent)
        entry = sent
        for first in (True, False):
            try:
                return self._post(entry, horizon)
            except UnprocessableEntityError as exc:
                again = self._recorrected(entry, exc) if first else None
                if again is None:
                    self._mark("failed", entry.key, str(exc))
                    return _delivery(entry, "failed", error=str(exc))
                entry = again  # its times were off the server's clock: once more, moved
        raise AssertionError("unreachable")

    def _post(self, entry: OutboxEntry, horizon: float) -> Delivery:
        """One delivery attempt of ``entry`` (a 422 raises: see :meth:`_deliver`)."""
        try:
            if entry.kind == "bind":
                bind = self.client._post_bind(entry.body, horizon=horizon)
                self._mark("done", entry.key)
                return _delivery(entry, "delivered", bind=bind)
            if entry.kind == "survey":
                survey = self.client._post_survey(entry.body, horizon=horizon)
                self._mark("done", entry.key)
                return _delivery(entry, "delivered", survey=survey)
            post = self.client._post_scans if entry.kind == "scans" else self.client._post_positions
            ids = post(entry.body, horizon=horizon)
            self._mark("done", entry.key)
            return _delivery(entry, "delivered", server_ids=tuple(ids))
        except PermissionDeniedError as exc:
            if entry.kind != "positions":
                self._mark("attempted", entry.key, str(exc))
                return _delivery(entry, "queued", error=str(exc))
            # positions: the device is no longer opted in; never sent without consent
            self._mark("failed", entry.key, str(exc))
            return _delivery(entry, "failed", error=str(exc))
        except _TRANSIENT as exc:
            self._mark("attempted", entry.key, str(exc))
            return _delivery(entry, "queued", error=str(exc))
        except UnprocessableEntityError:
            raise
        except APIError as exc:
            self._mark("failed", entry.key, str(exc))
            return _delivery(entry, "failed", error=str(exc))

    def _mark(
        self, outcome: Literal["done", "attempted", "failed"], key: uuid.UUID, error: str = ""
    ) -> None:
        """Book an attempt's outcome in the outbox. A file that cannot be written (a full
        disk) leaves the entry as it was, queued: it is sent again, a replay on the server,
        and the caller hears what the server did, not an ``sqlite3`` error after the fact."""
        try:
            if outcome == "done":
                self.outbox.done(key)
            elif outcome == "failed":
                self.outbox.failed(key, error)
            else:
                self.outbox.attempted(key, error)
        except sqlite3.Error as exc:
            log.warning(
                "outbox entry %s %s, but the outbox cannot be written: %s", key, outcome, exc
            )

    def _sent(self, kind: EntryKind, key: uuid.UUID) -> Delivery:
        for d in self.flush():
            if d.id == key:
                return d
        entry = self.outbox.get(key)
        if entry is None:  # delivered by a flush of another thread
            return Delivery(kind, key, "delivered")
        return _delivery(entry, entry.state, error=entry.error)

    def _online(self) -> None:
        """A network call succeeded: deliver what waits in the outbox."""
        if self.outbox.queued():
            self.flush()

    # -- cached reads (offline: from the cache) -------------------------------------------
    def _cached(
        self, kind: Kind, building: str, floor: str | None, parse: Callable[[str], P]
    ) -> tuple[CacheEntry | None, P | None]:
        """A scope's cache entry and its document parsed; an entry whose text cannot be
        read (truncated, damaged, of another SDK version) is deleted with a warning and
        counts as not cached (fetched again in full; offline: nothing cached)."""
        entry = self.cache.get(kind, building, floor)
        held = None if entry is None else self._readable_entry(entry, parse)
        return (entry, held) if held is not None else (None, None)

    def _readable_entry(self, entry: CacheEntry, parse: Callable[[str], P]) -> P | None:
        """``parse(entry.text)``, or None after dropping an unreadable entry."""
        try:
            return parse(entry.text)
        except _UNREADABLE as exc:
            self._drop(entry, exc)
            return None

    def _store(
        self,
        kind: Kind,
        building: str,
        floor: str | None,
        text: str,
        *,
        version: int,
        etag: str | None,
    ) -> None:
        """Cache a downloaded document; a cache that cannot be written (a full disk, a
        read-only directory) costs the copy, not the read: the caller still gets the value."""
        try:
            self.cache.put(kind, building, floor, text, version=version, etag=etag)
        except (sqlite3.Error, OSError) as exc:
            log.warning("cannot cache %s of %s/%s (%s): not kept", kind, building, floor or "", exc)

    def _drop(self, entry: CacheEntry, exc: Exception) -> None:
        log.warning(
            "cached %s of %s/%s cannot be read (%r): dropped, fetched again",
            entry.kind,
            entry.building,
            entry.floor or "",
            exc,
        )
        self.cache.delete(cast(Kind, entry.kind), entry.building, entry.floor)

    def _readable(self, kind: Kind, parse: Callable[[str], P]) -> list[tuple[CacheEntry, P]]:
        """Every entry of ``kind`` with its parsed document; unreadable ones dropped."""
        out = []
        for e in self.cache.entries(kind):
            value = self._readable_entry(e, parse)
            if value is not None:
                out.append((e, value))
        return out

    def _revalidated(
        self,
        kind: Kind,
        building: str,
        floor: str | None,
        fetch: Callable[[str | None], Fetched[T] | None],
        parse: Callable[[str], T],
    ) -> T:
        """The cached value, revalidated against the server; a changed download replaces
        the cached copy."""
        cur = self.cache.get(kind, building, floor)
        try:
            got = fetch(cur.etag if cur is not None else None)
        except _UNAVAILABLE:
            if cur is None:
                raise
            got = None
        else:
            self._online()
        if got is None:
            assert cur is not None  # a 304 answers only a revalidation
            held = self._readable_entry(cur, parse)
            if held is None:  # dropped: fetched again in full (offline: raises)
                return self._revalidated(kind, building, floor, fetch, parse)
            return held
        text = json.dumps(got.value.to_json(), separators=(",", ":"))
        self._store(kind, building, floor, text, version=got.value.version, etag=got.etag)
        return got.value

    def fingerprints(self, building: str, *, floor: str | None = None) -> FingerprintSet:
        """A building's (or one floor's) fingerprints as a full snapshot, brought up to
        date with a ``since`` delta; from the cache alone when offline."""
        cur, held = self._cached("fingerprints", building, floor, _fingerprints)
        base = held if held is not None else EMPTY_FINGERPRINTS
        try:
            got = self.client.fingerprints(
                building, floor=floor, since=base.version, etag=cur.etag if cur else None
            )
        except _UNAVAILABLE:
            if cur is None:
                raise
            return base
        self._online()
        if got is None:
            return base
        try:
            merged = base.merged(got.value)
        except ValueError:  # a gap: the server's history no longer reaches our version
            got = self.client.fingerprints(building, floor=floor)
            merged = got.value
        text = json.dumps(merged.to_json(), separators=(",", ":"))
        self._store("fingerprints", building, floor, text, version=merged.version, etag=got.etag)
        return merged

    def reference_scans(self, building: str, *, floor: str | None = None) -> ReferenceScanSet:
        """A building's (or one floor's) reference scans, cached by version (revalidated
        with the ETag; from the cache alone when offline)."""
        return self._revalidated(
            "scans",
            building,
            floor,
            lambda etag: self.client.reference_scans(building, floor=floor, etag=etag),
            lambda text: ReferenceScanSet.from_json(json.loads(text)),
        )

    def coverage(self, building: str, floor: str) -> Coverage:
        """The floor's Voronoi coverage (cells, n(b), r(b)), cached by version."""
        return self._revalidated(
            "coverage",
            building,
            floor,
            lambda etag: self.client.coverage(building, floor, etag=etag),
            lambda text: Coverage.from_json(json.loads(text)),
        )

    def device_calibration(self, building: str) -> Calibration:
        """The building's per-device-model RSSI transforms (Eq. 4.4), cached by version."""
        return self._revalidated(
            "calibration",
            building,
            None,
            lambda etag: self.client.calibration(building, etag=etag),
            lambda text: Calibration.from_json(json.loads(text)),
        )

    def routes(self, building: str) -> RouteNetwork:
        """The building's route network, cached by plan version (and held in memory)."""
        cur = self.cache.get("routes", building)
        try:
            got = self.client.routes(building, etag=cur.etag if cur is not None else None)
        except _UNAVAILABLE:
            if cur is None:
                raise
            got = None
        else:
            self._online()
        if got is not None:
            text = json.dumps(got.value.to_geojson(), separators=(",", ":"))
            self._store("routes", building, None, text, version=got.version, etag=got.etag)
            self._routes[building] = (got.version, got.value)
            return got.value
        assert cur is not None
        held = self._routes.get(building)
        if held is None or held[0] != cur.version:
            net = self._readable_entry(cur, _network)
            if net is None:  # dropped: fetched again in full (offline: raises)
                return self.routes(building)
            held = (cur.version, net)
            self._routes[building] = held
        return held[1]

    def cell_fingerprints(self, building: str, floor: str) -> CellFingerprintSet:
        """A floor's per-cell fingerprints (learned from survey walks), cached by version
        (revalidated with the ETag; from the cache alone when offline)."""
        return self._revalidated(
            "cells",
            building,
            floor,
            lambda etag: self.client.cell_fingerprints(building, floor, etag=etag),
            lambda text: CellFingerprintSet.from_json(json.loads(text)),
        )

    def cell_wifi_model(
        self,
        building: str,
        floor: str,
        *,
        beta: float | None = None,
        eps: float | None = None,
        kappa: float | None = None,
        alpha: float | None = None,
    ) -> CellWiFiModel:
        """The WiFi emission over the floor's cells (:class:`oil.matching.wifi.CellWiFiModel`)
        from the cached cell fingerprints, with the parameters served with them
        (:attr:`CellFingerprintSet.emission`) unless given; kept in memory while their
        version holds."""
        cs = self.cell_fingerprints(building, floor)
        key = (cs.version, beta, eps, kappa, alpha)
        held = self._cell_models.get((building, floor))
        if held is not None and held[0] == key:
            model: CellWiFiModel = held[1]
            return model
        model = cs.wifi_model(beta, eps, kappa=kappa, alpha=alpha)
        self._cell_models[(building, floor)] = (key, model)
        return model

    # -- prefetch (§2.3.1) ----------------------------------------------------------------
    def prefetch(self, scan: ScanInput) -> PrefetchReport:
        """Bring the cache up to date for the floors hearing ``scan``'s access points.

        "The OIL client maintains a set of fingerprints adaptively, by receiving new
        fingerprints from the server based on similarity to the fingerprint at the current
        location, and by removing stale cached entries" (§2.3.1): the scan's BSSIDs go to
        ``GET /v1/fingerprints/nearby``; for the ``max_floors`` floors sharing most access
        points it fetches only what changed (nothing when the cached version is current, a
        ``since`` delta otherwise), their reference scans, their coverage and their
        buildings' calibration, marks them relevant and evicts stale and distant entries.
        Offline it does nothing and says so: localization keeps working from the cache.
        """
        report = PrefetchReport()
        bssids = scan_mapping(scan)
        if not bssids:
            return report
        try:
            near = self.client.nearby(bssids)
        except _UNAVAILABLE:
            report.offline = True
            return report
        self._online()
        report.spaces = len(near.spaces)
        for f in near.floors:
            if f.floor is not None and f.max_shared >= self.min_shared:
                report.floors.append((f.building, f.floor))
        report.floors = report.floors[: self.max_floors]
        versions = {(f.building, f.floor): f.version for f in near.floors}
        try:
            for b, fl in report.floors:
                self._prefetch_floor(b, fl, versions[(b, fl)], report)
            for b in dict.fromkeys(b for b, _ in report.floors):
                self.device_calibration(b)
                self.cache.touch("calibration", b, relevant=True)
        except _UNAVAILABLE:
            report.offline = True
        report.evicted = self.cache.evict(keep=set(report.floors))
        return report

    def _prefetch_floor(self, b: str, fl: str, version: int, report: PrefetchReport) -> None:
        if self.cache.version("fingerprints", b, fl) == version:
            self.cache.touch("fingerprints", b, fl, relevant=True)
            report.up_to_date.append((b, fl))
        else:
            self.fingerprints(b, floor=fl)
            report.fetched.append((b, fl))
        if self.use_reference_scans:
            if self.cache.version("scans", b, fl) == version:
                self.cache.touch("scans", b, fl, relevant=True)
            else:
                self.reference_scans(b, floor=fl)
        if self.prefetch_coverage:
            self.coverage(b, fl)
            self.cache.touch("coverage", b, fl, relevant=True)

    # -- the hot path: no network, no disk write, refit only on new fingerprints ---------
    def _refresh(self) -> None:
        gen = self.cache.generations()  # one read: another process's writes count too
        if (self._seen["fingerprints"], self._seen["scans"]) != (gen["fingerprints"], gen["scans"]):
            scopes = [(e.building, fs) for e, fs in self._readable("fingerprints", _fingerprints)]
            refs = [(e.building, rs) for e, rs in self._readable("scans", _reference_scans)]
            after = self.cache.generations()  # after dropping unreadable ones
            self._seen["fingerprints"], self._seen["scans"] = after["fingerprints"], after["scans"]
            self.localizer.fit(
                scopes,
                calibrations=self.localizer.calibrations_,
                scans=refs if self.use_reference_scans else (),
            )
        if self._seen["calibration"] != gen["calibration"]:
            cals = {e.building: c for e, c in self._readable("calibration", _calibration)}
            self._seen["calibration"] = self.cache.generation("calibration")
            self.localizer.set_calibrations(cals)
        if self._seen["coverage"] != gen["coverage"]:
            covs = self._readable("coverage", _coverage)
            self._seen["coverage"] = self.cache.generation("coverage")
            self._coverage = {(e.building, e.floor or ""): cov for e, cov in covs}

    def localize(
        self,
        scan: ScanInput,
        *,
        prior: Mapping[str, float] | None = None,
        calibration: CalibrationChoice | Literal["default"] = "default",
    ) -> LocalizeResult:
        """Localize ``scan`` on the device (no network), with the uncertainty region of
        the best space from its floor's cached coverage (§3.1.1). ``calibration``:
        ``"auto"``, an :class:`~client.RSSITransform` or None for this call."""
        self._refresh()
        res = self.localizer.localize(scan, prior=prior, calibration=calibration)
        if res.position is not None:
            self._last = (self._clock(), res)
        if res.building is None or res.floor is None or res.space is None:
            return res
        cov = self._coverage.get((res.building, res.floor))
        return replace(res, region=cov.region(res.space) if cov is not None else None)

    def prompt(self, result: LocalizeResult) -> Prompt | None:
        """Run Algorithm 1 (§3.1.2) on a localize result: a ``Prompt`` to show, or None."""
        return self.prompter.observe(result)

    # -- position reports (opt-in) --------------------------------------------------------
    def enable_position_reports(self, enabled: bool = True) -> DeviceInfo:
        """Opt this device in to reporting its estimates to the server (``False``: out,
        which also deletes the positions stored there and drops those still queued)."""
        info = self.client.set_positions_consent(enabled)
        self.reports_positions = info.positions_consent
        if not self.reports_positions:
            self.outbox.discard("positions")
        return info

    def report_position(
        self,
        result: LocalizeResult,
        *,
        time: datetime | None = None,
        source: PositionSource = "wifi",
    ) -> Delivery | None:
        """Report a localize result's estimate (floor, space, x/y, probability, and the
        uncertainty region's radius r(b), Eq. 3.1) through the outbox if this device opted
        in (see :meth:`report_positions`); None: not opted in, or no position in the
        result."""
        if not self.reports_positions or result.unknown or result.position is None:
            return None
        if result.building is None or result.floor is None:
            return None
        pos = Position(
            building=result.building,
            floor=result.floor,
            x=float(result.position[0]),
            y=float(result.position[1]),
            time=time or datetime.now(UTC),
            space=result.space,
            probability=float(result.probability),
            uncertainty_m=float(result.region.r) if result.region is not None else None,
            source=source,
        )
        return self.report_positions([pos])

    def report_positions(self, positions: Sequence[Position]) -> Delivery | None:
        """Report estimates (1..1000) through the outbox if this device opted in (None if
        not): stored on the device with an id each, then sent in order with the binds and
        scans; offline the :class:`Delivery` is ``"queued"`` and the reports go out with
        the next flush, exactly once. ``"failed"``: refused for good (e.g. older than the
        server's retention, or the device no longer opted in)."""
        if not self.reports_positions:
            return None
        body = self.client._positions_body(positions)
        key = uuid.uuid4()
        self._enqueue("positions", key, body)
        return self._sent("positions", key)

    # -- tracking (the matcher, online) ---------------------------------------------------
    def track(
        self,
        building: str,
        *,
        config: MatchConfig | None = None,
        floor: str | None = None,
        state_params: StateParams | None = None,
        wifi_weight: float = 1.0,
        wifi_floor: float = 0.01,
        cells: Mapping[str, CellWiFiModel] | None = None,
    ) -> DeviceTracker:
        """Start tracking a walk in ``building`` (thesis ch. 8): the HMM over the cached
        route network, fed motions and WiFi scans as they come (see
        :class:`~client.DeviceTracker`). Works offline once the network is cached.
        ``cells``: per floor a :meth:`cell_wifi_model`, for WiFi factors per cell;
        ``config`` and ``state_params`` default to the library's model (the thesis's with
        the bends; ``MatchConfig.thesis()`` and ``StateParams.thesis()``: the thesis's)."""
        from client._tracking import DeviceTracker

        return DeviceTracker(
            building,
            self.routes(building),
            localize=self.localize,
            cache_dir=self.cache.directory / "states",
            config=config,
            floor=floor,
            state_params=state_params,
            wifi_weight=wifi_weight,
            wifi_floor=wifi_floor,
            cells=cells,
        )


def _delivery(
    entry: OutboxEntry,
    state: Literal["delivered", "queued", "failed"],
    *,
    bind: Bind | None = None,
    server_ids: tuple[int, ...] = (),
    error: str | None = None,
    survey: Survey | None = None,
) -> Delivery:
    scans = entry.body.get("scans")
    ids = tuple(uuid.UUID(str(s["id"])) for s in scans) if isinstance(scans, list) else ()
    return Delivery(entry.kind, entry.key, state, bind, ids, server_ids, error, survey)


def _load_scale(path: Path) -> DeviceRadiusScale | None:
    """The radius scale saved at ``path`` (None if there is none or it is unreadable; the
    module loads only then, so a device starts without numpy)."""
    try:
        doc = json.loads(path.read_text())
    except (OSError, ValueError):
        return None
    from oil.localize.radius_scale import DeviceRadiusScale

    try:
        return DeviceRadiusScale.from_dict(doc)
    except (ValueError, TypeError, AssertionError, AttributeError):
        return None


def _fingerprints(text: str) -> FingerprintSet:
    return FingerprintSet.from_json(json.loads(text))


def _reference_scans(text: str) -> ReferenceScanSet:
    return ReferenceScanSet.from_json(json.loads(text))


def _calibration(text: str) -> Calibration:
    return Calibration.from_json(json.loads(text))


def _coverage(text: str) -> Coverage:
    return Coverage.from_json(json.loads(text))


def _network(text: str) -> RouteNetwork:
    from oil.routes.network import RouteNetwork

    return RouteNetwork.from_geojson(json.loads(text))
