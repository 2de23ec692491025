"""The outermost middleware: a request id, one log line and the metrics per request, and a
500 problem for any unexpected error — on the same keep-alive connection.

The request id is the client's ``X-Request-ID`` when it is a short token, else a new
one; it is echoed in the response's ``X-Request-ID``, in every log line of the request
and in the body of a 500. An exception that no handler took is logged with its traceback
and answered ``500 application/problem+json`` here, and not re-raised: re-raised, it
reaches the server, which then closes the connection (the next request on it would fail
for a request the server never saw).
"""

from __future__ import annotations

import asyncio
import json
import logging
import re
import time
import uuid
from typing import Any

from starlette.types import ASGIApp, Message, Receive, Scope, Send

from server import metrics
from server.problems import PROBLEM_JSON

log = logging.getLogger("oil.server")
access = logging.getLogger("oil.request")
_CLIENT_ID = re.compile(r"^[A-Za-z0-9._:-]{1,64}$")


def request_id_of(scope: Scope) -> str:
    """The request id of ``scope`` (set by :class:`RequestLogMiddleware`), or ``"-"``."""
    return str(scope.get("state", {}).get("request_id", "-"))


def _incoming_id(scope: Scope) -> str:
    for key, value in scope.get("headers", ()):
        if key == b"x-request-id":
            text = value.decode("latin-1")
            if _CLIENT_ID.match(text):
                return text
    return uuid.uuid4().hex


def _route_of(scope: Scope) -> str:
    """The matched route's template (``/v1/binds/{bind_id}``): bounded label values."""
    route = scope.get("route")
    path = getattr(route, "path", None)
    return str(path) if path else "unmatched"


class InFlight:
    """The requests this app is answering (the event loop's thread alone counts them)."""

    def __init__(self) -> None:
        self.count = 0

    async def drained(self, timeout: float) -> None:
        """Wait until none is left, at most ``timeout`` s: at shutdown, the requests uvicorn
        cancelled are still sending their 503 when the lifespan ends, and the loop's end
        would cancel them again before it went out."""
        end = time.monotonic() + timeout
        while self.count and time.monotonic() < end:
            await asyncio.sleep(0.01)


class RequestLogMiddleware:
    """Request id, access log line (``request_id``, method, path, status, duration) and
    metrics; unexpected errors become a 500 problem without dropping the connection."""

    def __init__(
        self,
        app: ASGIApp,
        *,
        registry: metrics.Metrics | None = None,
        in_flight: InFlight | None = None,
    ) -> None:
        self.app = app
        self.registry = registry
        self.in_flight = in_flight or InFlight()

    async def __call__(self, scope: Scope, receive: Receive, send: Send) -> None:
        if scope["type"] != "http":
            await self.app(scope, receive, send)
            return
        self.in_flight.count += 1
        try:
            await self._answer(scope, receive, send)
        finally:
            self.in_flight.count -= 1

    async def _answer(self, scope: Scope, receive: Receive, send: Send) -> None:
        rid = _incoming_id(scope)
        scope.setdefault("state", {})["request_id"] = rid
        token = metrics.CURRENT.set(self.registry)
        t0 = time.perf_counter()
        status = 500
        started = False

        async def send_with_id(message: Message) -> None:
            nonlocal status, started
            if message["type"] == "http.response.start":
                started = True
                status = int(message["status"])
                message = {
                    **message,
                    "headers": [*message.get("headers", ()), (b"x-request-id", rid.encode())],
                }
            await send(message)

        try:
            await self.app(scope, receive, send_with_id)
        except asyncio.CancelledError:
            # uvicorn cancels what still runs OIL_SHUTDOWN_TIMEOUT s after SIGTERM; it would
            # log a traceback and answer a text/plain 500. A 503 problem says "retry"
            # (binds are idempotent); the task ends answered.
            if started:
                raise
            log.warning(
                "%s %s abandoned: the server is shutting down [request %s]",
                scope.get("method"),
                scope.get("path"),
                rid,
                extra={"request_id": rid},
            )
            await _send_problem(scope, send_with_id, rid, 503, SHUTTING_DOWN)
        except Exception as exc:  # noqa: BLE001 - the last resort: logged, answered 500
            log.error(
                "unhandled error on %s %s [request %s]",
                scope.get("method"),
                scope.get("path"),
                rid,
                exc_info=exc,
                extra={"request_id": rid},
            )
            if not started:
                await _send_problem(scope, send_with_id, rid, 500, SERVER_ERROR)
        finally:
            metrics.CURRENT.reset(token)
            seconds = time.perf_counter() - t0
            route = _route_of(scope)
            if self.registry is not None:
                self.registry.observe_request(scope.get("method", ""), route, status, seconds)
            access.info(
                "%s %s %d %.1f ms",
                scope.get("method"),
                scope.get("path"),
                status,
                seconds * 1000,
                extra={
                    "request_id": rid,
                    "method": scope.get("method"),
                    "path": scope.get("path"),
                    "route": route,
                    "status": status,
                    "duration_ms": round(seconds * 1000, 3),
                },
            )


#: (code, title, detail, headers) of the two answers made here.
Answer = tuple[str, str, str, dict[str, str]]
SERVER_ERROR: Answer = (
    "server-error",
    "Internal server error",
    "An unexpected error occurred (request id {rid}).",
    {},
)
SHUTTING_DOWN: Answer = (
    "shutting-down",
    "Service unavailable",
    "the server is shutting down; retry shortly (request id {rid})",
    {"Retry-After": "1"},
)


async def _send_problem(scope: Scope, send: Send, rid: str, status: int, what: Answer) -> None:
    code, title, detail, headers = what
    body: dict[str, Any] = {
        "type": f"urn:oil:problem:{code}",
        "title": title,
        "status": status,
        "detail": detail.format(rid=rid),
        "instance": scope.get("path", ""),
        "request_id": rid,
    }
    raw = json.dumps(body).encode()
    await send(
        {
            "type": "http.response.start",
            "status": status,
            "headers": [
                (b"content-type", PROBLEM_JSON.encode()),
                (b"content-length", str(len(raw)).encode()),
                *((k.lower().encode(), v.encode()) for k, v in headers.items()),
            ],
        }
    )
    await send({"type": "http.response.body", "body": raw})
