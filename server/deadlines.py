"""Bounded requests: a deadline for the answer and a read timeout for the body.

:class:`RequestDeadlineMiddleware` answers ``503 application/problem+json`` with
``Retry-After`` when a request has not started its response within ``seconds`` (a frozen
database, a lock never granted, work beyond its budget). The request's work is abandoned,
not killed: its thread finishes (or fails) when the database answers, and whatever it
then sends is dropped. A bind abandoned so may still commit; its client retries with the
same id and gets the stored bind back (binds are idempotent), so it is stored once.

:class:`BodyReadTimeoutMiddleware` answers ``408`` (and closes the connection) when a
request body stops arriving for ``seconds`` before it is complete (a client that declares
more bytes than it sends).
"""

from __future__ import annotations

import asyncio
import json
import logging
from typing import Any

from starlette.types import ASGIApp, Message, Receive, Scope, Send

from server.problems import PROBLEM_JSON

log = logging.getLogger("oil.server")

#: Abandoned requests still running (kept referenced so they are not garbage-collected).
_ABANDONED: set[asyncio.Task[Any]] = set()


def problem_message(
    scope: Scope, status: int, code: str, title: str, detail: str, headers: dict[str, str]
) -> tuple[Message, Message]:
    """The two ASGI messages of a problem+json response."""
    body: dict[str, Any] = {
        "type": f"urn:oil:problem:{code}",
        "title": title,
        "status": status,
        "detail": detail,
        "instance": scope.get("path", ""),
    }
    rid = scope.get("state", {}).get("request_id")
    if rid:
        body["request_id"] = rid
    raw = json.dumps(body).encode()
    head = [
        (b"content-type", PROBLEM_JSON.encode()),
        (b"content-length", str(len(raw)).encode()),
        *((k.lower().encode(), v.encode()) for k, v in headers.items()),
    ]
    return (
        {"type": "http.response.start", "status": status, "headers": head},
        {"type": "http.response.body", "body": raw},
    )


class RequestDeadlineMiddleware:
    """503 + ``Retry-After`` for a request with no response after ``seconds`` (0: off)."""

    def __init__(self, app: ASGIApp, *, seconds: float, exempt: tuple[str, ...] = ()) -> None:
        self.app = app
        self.seconds = seconds
        self.exempt = exempt  # path prefixes with bounds of their own

    def _exempt(self, scope: Scope) -> bool:
        return bool(self.exempt) and str(scope.get("path", "")).startswith(self.exempt)

    async def __call__(self, scope: Scope, receive: Receive, send: Send) -> None:
        if scope["type"] != "http" or not self.seconds or self._exempt(scope):
            await self.app(scope, receive, send)
            return
        started = abandoned = False

        async def guarded_send(message: Message) -> None:
            nonlocal started
            if abandoned:
                return
            if message["type"] == "http.response.start":
                started = True
            await send(message)

        task = asyncio.ensure_future(self.app(scope, receive, guarded_send))
        try:
            done, _ = await asyncio.wait({task}, timeout=self.seconds)
        except asyncio.CancelledError:  # shutdown: the answer is the outer layer's 503
            abandoned = True
            _ABANDONED.add(task)
            task.add_done_callback(_forget)
            raise
        if task in done or started:
            await task  # finished (its exception propagates), or already answering
            return
        abandoned = True
        _ABANDONED.add(task)
        task.add_done_callback(_forget)
        log.warning(
            "request %s %s not answered within %.1f s: 503, work abandoned",
            scope.get("method"),
            scope.get("path"),
            self.seconds,
        )
        for message in problem_message(
            scope,
            503,
            "timeout",
            "Service unavailable",
            f"the request was not answered within {self.seconds:g} s; retry shortly",
            {"Retry-After": "1"},
        ):
            await send(message)


def _forget(task: asyncio.Task[Any]) -> None:
    _ABANDONED.discard(task)
    if not task.cancelled() and task.exception() is not None:
        log.warning("abandoned request ended with %r", task.exception())


class BodyReadTimeoutMiddleware:
    """408 when the body stalls for ``seconds`` before its last byte."""

    def __init__(self, app: ASGIApp, *, seconds: float) -> None:
        self.app = app
        self.seconds = seconds

    async def __call__(self, scope: Scope, receive: Receive, send: Send) -> None:
        if scope["type"] != "http":
            await self.app(scope, receive, send)
            return
        body_done = timed_out = started = False

        async def timed_receive() -> Message:
            nonlocal body_done, timed_out
            if body_done:
                return await receive()
            if timed_out:
                return {"type": "http.disconnect"}
            try:
                message = await asyncio.wait_for(receive(), self.seconds)
            except TimeoutError:
                timed_out = True
                if not started:
                    await _send_408(scope, send, self.seconds)
                return {"type": "http.disconnect"}
            if message["type"] != "http.request" or not message.get("more_body", False):
                body_done = True
            return message

        async def guarded_send(message: Message) -> None:
            nonlocal started
            if timed_out:
                return
            if message["type"] == "http.response.start":
                started = True
            await send(message)

        await self.app(scope, timed_receive, guarded_send)


async def _send_408(scope: Scope, send: Send, seconds: float) -> None:
    log.warning("request body of %s stalled for %.1f s: 408", scope.get("path"), seconds)
    for message in problem_message(
        scope,
        408,
        "body-timeout",
        "Request timeout",
        f"the request body stopped arriving for {seconds:g} s before it was complete",
        {"Connection": "close"},
    ):
        await send(message)


def exit_after_shutdown(grace: float = 1.0) -> None:
    """After the server's graceful shutdown: kill running route builds, and end the
    process ``grace`` seconds later if threads still hold it (a request thread waiting on
    a frozen database would otherwise keep it alive for as long as the database is)."""
    import os
    import threading
    import time

    from server.services.plan_limits import abandon_builds

    killed = abandon_builds()
    if killed:
        log.warning("shutdown: abandoned %d route build(s)", killed)

    def _exit() -> None:
        time.sleep(grace)
        busy = [t.name for t in threading.enumerate() if not t.daemon and t.is_alive()]
        log.warning("shutdown: abandoning %d busy thread(s) after %.1f s", len(busy) - 1, grace)
        logging.shutdown()
        os._exit(0)

    threading.Thread(target=_exit, daemon=True, name="oil-exit").start()
