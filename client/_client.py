"""``OilClient``: the HTTP client of the OIL service (httpx, sync); remote calls only.

Every request goes through one funnel (:meth:`OilClient._send`): it adds the auth and
``If-None-Match`` headers, retries idempotent requests after a lost connection, a 5xx or
a 429 with exponential backoff and jitter until a time horizon (``retry_horizon``, 30 s
by default: longer than a server restart), answers a 304 with None, and maps every other
error status to the SDK's exception tree (:mod:`client._exceptions`).

Idempotent are the reads, and the writes that carry ids the SDK generates before the
first attempt: ``submit_bind`` (the bind's UUID, and its inline scans' ids) and
``upload_scans`` (one UUID per scan). The server stores each id once and answers a repeat
with the stored result, so a retry after a lost response never stores a second copy. When
a write still fails, the exception carries those ids (``exc.bind_id``, ``exc.scan_ids``)
for the caller to send the same write again later. The on-device work — cache, prefetch,
localization, prompting, the offline queue — is :class:`client.OilDevice`'s, built on top
of this.

Naming: reads are nouns (``building``, ``bind``, ``coverage``), writes are verbs
(``upload_scans``, ``submit_bind``, ``import_floorplan``); options are keyword-only.
"""

from __future__ import annotations

import functools
import json
import random
import time
import uuid
from collections.abc import Callable, Iterable, Iterator, Mapping, Sequence
from dataclasses import replace
from datetime import datetime
from pathlib import Path
from typing import TYPE_CHECKING, Any, Self, TypeVar, overload
from urllib.parse import quote

from client._cells import (
    CELLS_ACCEPT,
    CellFingerprintSet,
    Survey,
    Waypoint,
    waypoints_json,
    with_ages,
)
from client._clock import ServerClock
from client._exceptions import (
    APIError,
    NoResponseError,
    OilError,
    ServerError,
    TooManyRequestsError,
    UnreadableResponseError,
    error_for,
)
from client._models import (
    Bind,
    Building,
    Calibration,
    Coverage,
    Fetched,
    FingerprintSet,
    Floor,
    ImportReport,
    Nearby,
    ReferenceScanSet,
    Scan,
    Space,
    iso,
)
from client._positions import DeviceInfo, Me, Position

if TYPE_CHECKING:  # httpx loads with the first client (``import client`` stays fast)
    import httpx

    from oil.floorplan.model import Building as FloorPlan
    from oil.routes.network import RouteNetwork

#: A scan to upload: a :class:`Scan`, or its JSON form (``{"timestamp", "readings"}``).
ScanLike = Scan | Mapping[str, object]

#: Query parameters as httpx takes them.
Params = list[tuple[str, str | int | float | bool | None]]


def _seg(name: str) -> str:
    return quote(name, safe="")


def _scan_json(s: ScanLike) -> dict[str, object]:
    return s.to_json() if isinstance(s, Scan) else dict(s)


def _with_ids(
    scans: Iterable[ScanLike], scan_ids: Sequence[uuid.UUID | str] | None
) -> tuple[list[dict[str, object]], tuple[uuid.UUID, ...]]:
    """The scans' JSON, each with an ``id``: from ``scan_ids``, else the scan's own, else
    a new UUID (made here, before any attempt, so every retry sends the same ids)."""
    out = [_scan_json(s) for s in scans]
    if scan_ids is not None and len(scan_ids) != len(out):
        raise ValueError(f"{len(scan_ids)} scan_ids for {len(out)} scans")
    ids: list[uuid.UUID] = []
    for i, body in enumerate(out):
        given = scan_ids[i] if scan_ids is not None else body.get("id")
        sid = uuid.UUID(str(given)) if given is not None else uuid.uuid4()
        body["id"] = str(sid)
        ids.append(sid)
    return out, tuple(ids)


def _retry_after(r: httpx.Response) -> float | None:
    """``Retry-After`` in seconds (the delta-seconds form; an HTTP date is ignored)."""
    value = r.headers.get("Retry-After")
    try:
        return max(0.0, float(value)) if value is not None else None
    except ValueError:
        return None


_Doc = TypeVar("_Doc")


def _parsed(r: httpx.Response, parse: Callable[[Any], _Doc], *, body: Any = None) -> _Doc:
    """``parse`` of a success response's JSON (or of ``body``), or
    :class:`UnreadableResponseError` when it is not what the server sends (a captive
    portal's login page, a proxy's, a server of another version): never a raw decode,
    key or type error."""
    try:
        return parse(r.json() if body is None else body)
    except (ValueError, KeyError, TypeError, IndexError, AttributeError) as exc:
        raise UnreadableResponseError(
            f"{r.request.method} {r.request.url.path}: {r.status_code} with a body the SDK "
            f"cannot read ({r.headers.get('content-type', 'no content type')}): {exc!r}",
            response=r,
        ) from exc


#: The request extension holding an attempt's deadline (``time.monotonic()`` seconds).
_DEADLINE = "oil_deadline"


@functools.cache
def _deadline_stream() -> Any:
    """The class of a response body stream that raises ``httpx.ReadTimeout`` once the
    attempt's deadline has passed between two chunks: the bound on the whole body (made on
    first use: httpx loads with the first client)."""
    import httpx

    class DeadlineStream(httpx.SyncByteStream):
        def __init__(self, inner: Any, request: httpx.Request, deadline: float) -> None:
            self._inner, self._request, self._deadline = inner, request, deadline

        def __iter__(self) -> Iterator[bytes]:
            for chunk in self._inner:
                if time.monotonic() > self._deadline:
                    raise httpx.ReadTimeout(
                        "the body took longer than timeout", request=self._request
                    )
                yield chunk

        def close(self) -> None:
            self._inner.close()

    return DeadlineStream


def _bound_body(response: httpx.Response) -> None:
    """httpx's response hook (before the body is read): bound the body by the deadline."""
    deadline = response.request.extensions.get(_DEADLINE)
    if deadline is not None:
        response.stream = _deadline_stream()(response.stream, response.request, deadline)


def _redirected(r: httpx.Response) -> UnreadableResponseError:
    """A 3xx (other than a revalidation's 304): a captive portal sending the device to its
    login page, or a server moved. Not followed (the bearer token and a write's body would
    go to wherever it points) and not an error of the request: the device is offline as
    behind a portal's 200 page, so an outbox entry stays queued and a cached read answers
    from the cache; the message names the target."""
    where = r.headers.get("Location") or "no Location"
    return UnreadableResponseError(
        f"{r.request.method} {r.request.url.path}: {r.status_code} redirect to {where}, not "
        "followed (a captive portal, or a server moved: check base_url)",
        response=r,
    )


def _etag(r: httpx.Response) -> str | None:
    etag: str | None = r.headers.get("ETag")
    return etag


def _plan_media_type(data: bytes) -> str:
    """The media type of a floor-plan file from its first bytes: thesis XML, ASCII DXF
    (group code 0 and SECTION, after optional 999 comments), a zipped mall folder, else
    GeoJSON (the server checks the body against it).

    Parameters
    ----------
    data : bytes
        The file's content.

    Returns
    -------
    str

    Examples
    --------
    >>> _plan_media_type(b"<corpus/>"), _plan_media_type(b"999\\nmade by CAD\\n0\\nSECTION\\n")
    ('application/xml', 'application/dxf')
    >>> _plan_media_type(b'{"type": "FeatureCollection"}'), _plan_media_type(b"PK\\x03\\x04...")
    ('application/geo+json', 'application/zip')
    """
    if data.startswith(b"PK\x03\x04"):
        return "application/zip"
    head = data[:4096].decode("utf-8-sig", errors="replace").lstrip("\ufeff \t\r\n")
    if head.startswith("<"):
        return "application/xml"
    lines = [line.strip() for line in head.splitlines()]
    while len(lines) >= 2 and lines[0] == "999":
        lines = lines[2:]
    return "application/dxf" if lines[:2] == ["0", "SECTION"] else "application/geo+json"


def _check_token(token: str) -> None:
    if not (token.isascii() and token.isprintable()) or any(c.isspace() for c in token):
        # an HTTP header takes neither (httpx raised UnicodeEncodeError, or sent "\n")
        raise ValueError("token must be printable ASCII without spaces, as OIL tokens are")


class OilClient:
    """A client of one OIL server, acting as one user (bearer ``token``) on one device.

    Parameters
    ----------
    base_url : str
        e.g. ``"http://127.0.0.1:8000"``.
    token : str
        An API token (``oil admin create-token``).
    transport : httpx.BaseTransport, optional
        e.g. ``httpx.MockTransport`` or the app's ASGI transport in tests.
    device_id : str, optional
        This device's stable id (default: a random UUID for this client object).
    device_model : str, default="unknown"
        Sent with scans and binds (the server calibrates per device model).
    timeout : float, default=10.0
        Seconds per attempt: to connect, for each read of the status line and headers,
        and for the whole body (a server trickling it a byte at a time gets no longer;
        httpx alone bounds each read, so a slow body took as long as the server liked).
    retry_horizon : float, default=30.0
        Idempotent requests (reads, ``submit_bind``, ``upload_scans``) are retried after
        no response, a 5xx or a 429 until this many seconds have passed since the first
        attempt (a retry whose wait would end later is not made). 0: no retries.
    max_retries : int, optional
        A cap on the number of retries as well (default: the horizon alone bounds them).
    backoff : float, default=0.2
        Seconds before the first retry; doubled before each further one ...
    max_backoff : float, default=5.0
        ... up to this; a ``Retry-After`` of the server lengthens a wait, never shortens it.
    jitter : float, default=0.5
        Each wait is shortened by a random fraction in [0, ``jitter``) of it, so devices
        that lost the server together do not come back together.
    seed : int, optional
        Seeds the jitter (reproducible tests).
    clock : callable, default=time.time
        The device's clock (Unix seconds): read around every request, so that
        ``server_clock`` learns the server's clock from each response's ``Date``
        (:class:`~client._clock.ServerClock`; :class:`~client.OilDevice` corrects the
        times it sends with it).

    Examples
    --------
    >>> import httpx
    >>> def server(request):  # a stand-in for the OIL server
    ...     if request.url.path == "/v1/buildings":
    ...         return httpx.Response(200, json=[{"name": "32", "plan_version": 2,
    ...                                           "floor_count": 1, "space_count": 40}])
    ...     return httpx.Response(200, json={"status": "ok"})
    >>> mock = httpx.MockTransport(server)
    >>> with OilClient(base_url="http://oil.test", token="tok", transport=mock) as c:
    ...     c.health(), [(b.name, b.plan_version) for b in c.buildings()]
    (True, [('32', 2)])
    """

    def __init__(
        self,
        *,
        base_url: str,
        token: str,
        transport: httpx.BaseTransport | None = None,
        device_id: str | None = None,
        device_model: str = "unknown",
        timeout: float = 10.0,
        retry_horizon: float = 30.0,
        max_retries: int | None = None,
        backoff: float = 0.2,
        max_backoff: float = 5.0,
        jitter: float = 0.5,
        seed: int | None = None,
        clock: Callable[[], float] = time.time,
    ) -> None:
        if not 0.0 <= jitter <= 1.0:
            raise ValueError(f"jitter must be in [0, 1], got {jitter}")
        self.base_url = base_url.rstrip("/")
        self.device_id = device_id or str(uuid.uuid4())
        self.device_model = device_model
        self.retry_horizon = float(retry_horizon)
        self.max_retries = max_retries
        self._server_device: DeviceInfo | None = None  #: this device, once registered
        self.backoff = float(backoff)
        self.max_backoff = float(max_backoff)
        self.jitter = float(jitter)
        self._rng = random.Random(seed)
        #: The server's clock as this device sees it (from every response's ``Date``).
        self.server_clock = ServerClock(clock=clock)
        if not timeout > 0:
            raise ValueError(f"timeout must be > 0 seconds, got {timeout}")
        self.timeout = float(timeout)
        _check_token(token)
        import httpx

        try:
            self._http = httpx.Client(
                base_url=self.base_url,
                headers={"Authorization": f"Bearer {token}", "Accept": "application/json"},
                transport=transport,
                timeout=timeout,
                event_hooks={"response": [_bound_body]},
            )
        except httpx.InvalidURL as exc:  # not a ValueError: callers expect one
            raise ValueError(f"base_url {base_url!r} is not a URL: {exc}") from None

    # -- plumbing -------------------------------------------------------------------------

    def set_token(self, token: str) -> None:
        """Act with a new bearer token from the next request on (e.g. after a
        :class:`~client.TokenExpiredError`); an :class:`~client.OilDevice` using this client
        sends what waits in its outbox with it at its next flush.

        Examples
        --------
        >>> import httpx
        >>> seen = []
        >>> mock = httpx.MockTransport(
        ...     lambda r: seen.append(r.headers["Authorization"]) or httpx.Response(200, json={}))
        >>> with OilClient(base_url="http://oil.test", token="old", transport=mock) as c:
        ...     _ = c.health(); c.set_token("new"); _ = c.health()
        >>> seen
        ['Bearer old', 'Bearer new']
        """
        _check_token(token)
        self._http.headers["Authorization"] = f"Bearer {token}"

    def close(self) -> None:
        self._http.close()

    def __enter__(self) -> Self:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()

    def _wait(self, retry: int, retry_after: float | None) -> float:
        """Seconds before retry number ``retry`` (0-based): exponential, capped, jittered;
        at least the server's ``Retry-After``."""
        d = min(self.max_backoff, self.backoff * 2.0 ** min(retry, 64))
        d *= 1.0 - self.jitter * self._rng.random()
        return max(d, retry_after) if retry_after is not None else d

    def _send(
        self,
        method: str,
        url: str,
        *,
        idempotent: bool,
        params: Params | None = None,
        json_body: object = None,
        content: bytes | None = None,
        headers: Mapping[str, str] | None = None,
        etag: str | None = None,
        horizon: float | None = None,
    ) -> httpx.Response | None:
        """The one request funnel; None only for a 304 to an ``etag`` revalidation.
        ``horizon``: this request's retry horizon instead of the client's."""
        import httpx

        hdrs = dict(headers or {})
        if etag is not None:
            hdrs["If-None-Match"] = etag
        horizon = self.retry_horizon if horizon is None else horizon
        t0, slept, retry = time.monotonic(), 0.0, 0
        while True:
            retry_after: float | None = None
            sent = self.server_clock.clock()
            try:
                r = self._http.request(
                    method,
                    url,
                    params=params,
                    json=json_body,
                    content=content,
                    headers=hdrs,
                    extensions={_DEADLINE: time.monotonic() + self.timeout},
                )
            except httpx.RequestError as exc:  # no response, or a body that cannot be decoded
                failure: OilError = NoResponseError(f"{method} {url}: {exc}", request=exc.request)
                failure.__cause__ = exc
            else:
                self.server_clock.observe(sent, self.server_clock.clock(), r.headers.get("Date"))
                if r.status_code == 304 and etag is not None:
                    return None
                if r.is_success:
                    return r
                if 300 <= r.status_code < 400:  # not followed: see _redirected
                    redirect = _redirected(r)
                    redirect.attempts = retry + 1
                    raise redirect
                failure = error_for(r)
                if not isinstance(failure, ServerError | TooManyRequestsError):
                    raise failure
                retry_after = _retry_after(r)
            wait = self._wait(retry, retry_after)
            # Elapsed: the clock, or the waits alone if the clock stands still (a test's sleep).
            elapsed = max(time.monotonic() - t0, slept)
            capped = self.max_retries is not None and retry >= self.max_retries
            if not idempotent or capped or elapsed + wait > horizon:
                failure.attempts = retry + 1
                raise failure
            time.sleep(wait)
            slept += wait
            retry += 1

    def _call(
        self,
        method: str,
        url: str,
        *,
        idempotent: bool,
        params: Params | None = None,
        json_body: object = None,
        content: bytes | None = None,
        headers: Mapping[str, str] | None = None,
        horizon: float | None = None,
    ) -> httpx.Response:
        """:meth:`_send` without ``etag``: it never answers None."""
        r = self._send(
            method,
            url,
            idempotent=idempotent,
            params=params,
            json_body=json_body,
            content=content,
            headers=headers,
            horizon=horizon,
        )
        if r is None:
            raise AssertionError("a 304 to a request without If-None-Match")
        return r

    def _get(self, url: str, params: Params | None = None) -> httpx.Response:
        return self._call("GET", url, idempotent=True, params=params)

    @property
    def _device(self) -> dict[str, str]:
        return {"client_id": self.device_id, "model": self.device_model}

    # -- uploads --------------------------------------------------------------------------

    def upload_scans(
        self, scans: Iterable[ScanLike], *, scan_ids: Sequence[uuid.UUID | str] | None = None
    ) -> list[int]:
        """Upload a batch of this device's scans; the server's scan ids, in order.

        Each scan gets an id before the first attempt (``scan_ids``, else the scan's own
        ``id``, else a new UUID), so retries and repeats are replays: a scan is stored
        once however often it is sent. On failure the exception's ``scan_ids`` are the
        ids to send again (``upload_scans(scans, scan_ids=exc.scan_ids)``).
        """
        body, ids = self._scans_body(scans, scan_ids)
        try:
            return self._post_scans(body)
        except OilError as exc:
            exc.scan_ids = ids
            raise

    def _scans_body(
        self, scans: Iterable[ScanLike], scan_ids: Sequence[uuid.UUID | str] | None = None
    ) -> tuple[dict[str, object], tuple[uuid.UUID, ...]]:
        items, ids = _with_ids(scans, scan_ids)
        return {"device": self._device, "scans": items}, ids

    def _post_scans(self, body: Mapping[str, object], *, horizon: float | None = None) -> list[int]:
        r = self._call("POST", "/v1/scans", idempotent=True, json_body=body, horizon=horizon)
        return _parsed(r, lambda d: [int(i) for i in d["scan_ids"]])

    def submit_bind(
        self,
        space: str,
        start: datetime,
        end: datetime,
        *,
        scans: Sequence[ScanLike] | None = None,
        bind_id: uuid.UUID | str | None = None,
        building: str | None = None,
        scan_ids: Sequence[uuid.UUID | str] | None = None,
    ) -> Bind:
        """Bind "I am in ``space`` since ``start`` until ``end``".

        With ``scans`` the scans travel inline (with ids, as in :meth:`upload_scans`);
        without, the server links this device's uploaded scans in [start, end] that no
        other bind holds. The bind id is generated here (or given) before the first
        attempt, so retries are safe: the server answers a repeat with the first result.
        On failure ``exc.bind_id`` (and ``exc.scan_ids``) are the ids to send again.
        """
        body, bid, ids = self._bind_body(
            space, start, end, scans=scans, bind_id=bind_id, building=building, scan_ids=scan_ids
        )
        try:
            return self._post_bind(body)
        except OilError as exc:
            exc.bind_id, exc.scan_ids = bid, ids
            raise

    def _bind_body(
        self,
        space: str,
        start: datetime,
        end: datetime,
        *,
        scans: Sequence[ScanLike] | None = None,
        bind_id: uuid.UUID | str | None = None,
        building: str | None = None,
        scan_ids: Sequence[uuid.UUID | str] | None = None,
    ) -> tuple[dict[str, object], uuid.UUID, tuple[uuid.UUID, ...]]:
        bid = uuid.UUID(str(bind_id)) if bind_id is not None else uuid.uuid4()
        body: dict[str, object] = {
            "id": str(bid),
            "space": space,
            "start": iso(start),
            "end": iso(end),
            "device": self._device,
        }
        if building is not None:
            body["building"] = building
        ids: tuple[uuid.UUID, ...] = ()
        if scans is not None:
            body["scans"], ids = _with_ids(scans, scan_ids)
        return body, bid, ids

    def _post_bind(self, body: Mapping[str, object], *, horizon: float | None = None) -> Bind:
        r = self._call("POST", "/v1/binds", idempotent=True, json_body=body, horizon=horizon)
        replayed = r.headers.get("Idempotent-Replayed") == "true"
        return _parsed(r, lambda d: Bind.from_json(d, replayed=replayed))

    # -- reads ----------------------------------------------------------------------------

    def bind(self, bind_id: uuid.UUID | str) -> Bind:
        """A stored bind, with its current filter status."""
        return _parsed(self._get(f"/v1/binds/{uuid.UUID(str(bind_id))}"), Bind.from_json)

    def buildings(self) -> list[Building]:
        return _parsed(self._get("/v1/buildings"), lambda d: [Building.from_json(b) for b in d])

    def building(self, name: str) -> Building:
        return _parsed(self._get(f"/v1/buildings/{_seg(name)}"), Building.from_json)

    def floors(self, building: str) -> list[Floor]:
        r = self._get(f"/v1/buildings/{_seg(building)}/floors")
        return _parsed(r, lambda d: [Floor.from_json(f) for f in d])

    def spaces(self, building: str, floor: str) -> list[Space]:
        """The floor's spaces (polygons in local metres)."""
        r = self._get(f"/v1/buildings/{_seg(building)}/floors/{_seg(floor)}/spaces")
        return _parsed(r, lambda d: [Space.from_feature(f) for f in d["features"]])

    def floorplan(self, building: str) -> FloorPlan:
        """The building's whole plan as an :class:`oil.floorplan.model.Building`
        (needs shapely, as the floor-plan model does: ``pip install 'oil[floorplan]'``)."""
        try:
            from oil.floorplan.geojson import building_from_geojson
        except ModuleNotFoundError as exc:
            raise ModuleNotFoundError(
                f"OilClient.floorplan needs {exc.name}: pip install 'oil[floorplan]'"
            ) from exc

        r = self._get(f"/v1/buildings/{_seg(building)}/floorplan")
        return _parsed(r, building_from_geojson, body=r.content)

    def nearby(self, bssids: Iterable[str], *, limit: int = 100) -> Nearby:
        """Fingerprinted spaces sharing any of ``bssids`` (at most 500 are sent), and their
        floors with versions: what a device near them should prefetch (§2.3.1)."""
        params: Params = [("bssid", b) for b in sorted(set(bssids))[:500]]
        params.append(("limit", limit))
        return _parsed(self._get("/v1/fingerprints/nearby", params), Nearby.from_json)

    # -- versioned reads (ETag revalidation: None when ``etag`` is still current) --------

    def _fetch(
        self,
        url: str,
        etag: str | None,
        parse: Callable[[Any], _Doc],
        version: Callable[[_Doc], int],
        params: Params | None = None,
        headers: Mapping[str, str] | None = None,
    ) -> Fetched[_Doc] | None:
        """A versioned document, parsed, with its version and ETag; None for a 304 to
        ``etag``."""
        r = self._send("GET", url, idempotent=True, params=params, etag=etag, headers=headers)
        if r is None:
            return None
        doc = _parsed(r, parse)
        return Fetched(doc, version(doc), _etag(r))

    @overload
    def fingerprints(
        self, building: str, *, floor: str | None = ..., since: int = ..., etag: None = ...
    ) -> Fetched[FingerprintSet]: ...
    @overload
    def fingerprints(
        self, building: str, *, floor: str | None = ..., since: int = ..., etag: str
    ) -> Fetched[FingerprintSet] | None: ...
    def fingerprints(
        self, building: str, *, floor: str | None = None, since: int = 0, etag: str | None = None
    ) -> Fetched[FingerprintSet] | None:
        """A scope's fingerprints: a snapshot, or with ``since`` the changes after it."""
        params: Params = [("building", building)]
        if floor is not None:
            params.append(("floor", floor))
        if since:
            params.append(("since", since))
        return self._fetch(
            "/v1/fingerprints", etag, FingerprintSet.from_json, lambda fs: fs.version, params
        )

    @overload
    def reference_scans(
        self,
        building: str,
        *,
        floor: str | None = ...,
        per_space: int | None = ...,
        etag: None = ...,
    ) -> Fetched[ReferenceScanSet]: ...
    @overload
    def reference_scans(
        self, building: str, *, floor: str | None = ..., per_space: int | None = ..., etag: str
    ) -> Fetched[ReferenceScanSet] | None: ...
    def reference_scans(
        self,
        building: str,
        *,
        floor: str | None = None,
        per_space: int | None = None,
        etag: str | None = None,
    ) -> Fetched[ReferenceScanSet] | None:
        """A scope's reference scans (its accepted binds' scans, at most ``per_space`` a
        space; the server's default when None): what the default localizer's k-NN uses."""
        params: Params = [("building", building)]
        if floor is not None:
            params.append(("floor", floor))
        if per_space is not None:
            params.append(("per_space", per_space))
        return self._fetch(
            "/v1/fingerprints/scans",
            etag,
            ReferenceScanSet.from_json,
            lambda rs: rs.version,
            params,
        )

    @overload
    def coverage(self, building: str, floor: str, *, etag: None = ...) -> Fetched[Coverage]: ...
    @overload
    def coverage(self, building: str, floor: str, *, etag: str) -> Fetched[Coverage] | None: ...
    def coverage(
        self, building: str, floor: str, *, etag: str | None = None
    ) -> Fetched[Coverage] | None:
        """The floor's Voronoi coverage (cells, n(b), r(b))."""
        url = f"/v1/buildings/{_seg(building)}/floors/{_seg(floor)}/coverage"
        return self._fetch(url, etag, Coverage.from_json, lambda cov: cov.version)

    @overload
    def calibration(self, building: str, *, etag: None = ...) -> Fetched[Calibration]: ...
    @overload
    def calibration(self, building: str, *, etag: str) -> Fetched[Calibration] | None: ...
    def calibration(self, building: str, *, etag: str | None = None) -> Fetched[Calibration] | None:
        """The building's per-device-model RSSI transforms (Eq. 4.4)."""
        url = f"/v1/buildings/{_seg(building)}/calibration"
        return self._fetch(url, etag, Calibration.from_json, lambda cal: cal.version)

    @overload
    def routes(self, building: str, *, etag: None = ...) -> Fetched[RouteNetwork]: ...
    @overload
    def routes(self, building: str, *, etag: str) -> Fetched[RouteNetwork] | None: ...
    def routes(self, building: str, *, etag: str | None = None) -> Fetched[RouteNetwork] | None:
        """The building's route network (versioned by the floor plan's version)."""
        from oil.routes.network import RouteNetwork

        url = f"/v1/buildings/{_seg(building)}/routes"
        return self._fetch(
            url,
            etag,
            RouteNetwork.from_geojson,
            lambda net: int(net.metadata.get("plan_version", 0)),
        )

    @overload
    def cell_fingerprints(
        self, building: str, floor: str, *, etag: None = ...
    ) -> Fetched[CellFingerprintSet]: ...
    @overload
    def cell_fingerprints(
        self, building: str, floor: str, *, etag: str
    ) -> Fetched[CellFingerprintSet] | None: ...
    def cell_fingerprints(
        self, building: str, floor: str, *, etag: str | None = None
    ) -> Fetched[CellFingerprintSet] | None:
        """A floor's per-cell fingerprints, learned from its survey walks (asked for in
        the compact wire form 2; a server without it sends form 1, read the same way).
        While the floor's first document is being built the server answers 503 with a
        ``Retry-After``, which the client's retries wait for."""
        params: Params = [("building", building), ("floor", floor)]
        return self._fetch(
            "/v1/fingerprints/cells",
            etag,
            CellFingerprintSet.from_json,
            lambda cs: cs.version,
            params=params,
            headers={"Accept": CELLS_ACCEPT},
        )

    # -- survey walks (positioned binds: they teach the cell fingerprints) ----------------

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
    ) -> Survey:
        """Store a survey walk over ``floor``: its path ``(time, x, y)`` and the scans
        taken along it; ``ages[i]``: scan i's readings' ages ``{bssid: seconds before the
        scan}`` (e.g. from Android's ``ScanResult.timestamp``).

        The survey and scan ids are made here before the first attempt, so retries are
        replays; on failure ``exc.bind_id`` (the survey's id) and ``exc.scan_ids`` are the
        ids to send again.
        """
        body, sid, ids = self._survey_body(
            building, floor, waypoints, scans, ages=ages, survey_id=survey_id, scan_ids=scan_ids
        )
        try:
            return self._post_survey(body)
        except OilError as exc:
            exc.bind_id, exc.scan_ids = sid, ids
            raise

    def _survey_body(
        self,
        building: str,
        floor: str,
        waypoints: Sequence[Waypoint],
        scans: Sequence[ScanLike],
        *,
        ages: Sequence[Mapping[str, float] | None] | None = None,
        survey_id: uuid.UUID | str | None = None,
        scan_ids: Sequence[uuid.UUID | str] | None = None,
    ) -> tuple[dict[str, object], uuid.UUID, tuple[uuid.UUID, ...]]:
        sid = uuid.UUID(str(survey_id)) if survey_id is not None else uuid.uuid4()
        items, ids = _with_ids(scans, scan_ids)
        body: dict[str, object] = {
            "id": str(sid),
            "building": building,
            "floor": floor,
            "device": self._device,
            "waypoints": waypoints_json(waypoints),
            "scans": with_ages(items, ages),
        }
        return body, sid, ids

    def _post_survey(self, body: Mapping[str, object], *, horizon: float | None = None) -> Survey:
        r = self._call("POST", "/v1/surveys", idempotent=True, json_body=body, horizon=horizon)
        replayed = r.headers.get("Idempotent-Replayed") == "true"
        return _parsed(r, lambda d: Survey.from_json(d, replayed=replayed))

    def survey(self, survey_id: uuid.UUID | str) -> Survey:
        """A stored survey walk."""
        return _parsed(self._get(f"/v1/surveys/{uuid.UUID(str(survey_id))}"), Survey.from_json)

    # -- who am I; this device's positions (opt-in, personal data) ------------------------

    def me(self) -> Me:
        """The token's user: id, name, role (``admin``/``user``) and devices."""
        return _parsed(self._get("/v1/me"), Me.from_json)

    def register_device(self) -> DeviceInfo:
        """This device (``device_id``, ``device_model``) as the server knows it, registered
        if new (idempotent)."""
        r = self._call("POST", "/v1/me/devices", idempotent=True, json_body=self._device)
        self._server_device = _parsed(r, DeviceInfo.from_json)
        return self._server_device

    def _server_device_id(self, device: int | None) -> int:
        if device is not None:
            return device
        if self._server_device is None:
            self.register_device()
        assert self._server_device is not None
        return self._server_device.id

    def set_positions_consent(self, consent: bool, *, device: int | None = None) -> DeviceInfo:
        """Opt a device of yours (default: this one) in to position reports, or out:
        ``False`` also deletes the positions stored."""
        did = self._server_device_id(device)
        r = self._call(
            "PUT",
            f"/v1/devices/{did}/positions-consent",
            idempotent=True,
            json_body={"consent": bool(consent)},
        )
        info = _parsed(r, DeviceInfo.from_json)
        if self._server_device is not None and info.id == self._server_device.id:
            self._server_device = info
        return info

    def report_positions(self, positions: Sequence[Position]) -> list[int]:
        """Report this device's location estimates (1..1000; the device must have opted
        in: else :class:`~client.PermissionDeniedError`); the server's ids, in order.
        Each report gets an id here (unless it has one) before the first attempt, so a
        retry is a replay on the server, never a second copy."""
        return self._post_positions(self._positions_body(positions))

    def _positions_body(self, positions: Sequence[Position]) -> dict[str, object]:
        return {
            "device_id": self._server_device_id(None),
            "positions": [
                (p if p.id is not None else replace(p, id=uuid.uuid4())).to_json()
                for p in positions
            ],
        }

    def _post_positions(
        self, body: Mapping[str, object], *, horizon: float | None = None
    ) -> list[int]:
        r = self._call("POST", "/v1/positions", idempotent=True, json_body=body, horizon=horizon)
        return _parsed(r, lambda d: [int(i) for i in d["ids"]])

    def delete_positions(self, *, device: int | None = None, all_devices: bool = False) -> int:
        """Delete the stored positions of a device (default: this one), or of every
        device of yours (``all_devices``); how many were deleted."""
        if all_devices:
            url = "/v1/me/positions"
        else:
            url = f"/v1/devices/{self._server_device_id(device)}/positions"
        r = self._call("DELETE", url, idempotent=True)
        return _parsed(r, lambda d: int(d["deleted"]))

    # -- admin ----------------------------------------------------------------------------

    def import_floorplan(
        self,
        building: str,
        data: bytes | str | Path | Mapping[str, object],
        *,
        format: str = "auto",
        units: str | float = "auto",
        overrides: Mapping[str, str] | None = None,
        content_type: str | None = None,
    ) -> ImportReport:
        """(Re-)import a building's floor plan (admin token); the repair report.

        ``units`` ``"auto"``: metres, a DXF file by its ``$INSUNITS`` header (the server's
        default); ``content_type`` defaults to what the bytes are (:func:`_plan_media_type`).
        """
        if isinstance(data, Path):
            data = data.read_bytes()
        elif isinstance(data, Mapping):
            data = json.dumps(data).encode()
        elif isinstance(data, str):
            data = data.encode()
        if content_type is None:
            content_type = _plan_media_type(data)
        params: Params = [("format", format), ("units", str(units))]
        params += [("override", f"{k}={v}") for k, v in (overrides or {}).items()]
        r = self._call(
            "POST",
            f"/v1/admin/buildings/{_seg(building)}/floorplan",
            idempotent=False,
            content=data,
            params=params,
            headers={"Content-Type": content_type},
        )
        return _parsed(r, ImportReport.from_json)

    def health(self) -> bool:
        """True if the server answers and reaches its database."""
        try:
            r = self._call("GET", "/healthz", idempotent=False)
            return _parsed(r, lambda d: d.get("status") == "ok") is True
        except (NoResponseError, APIError):
            return False
