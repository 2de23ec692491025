"""ASGI middleware: the request-body size limit (413 before parsing)."""

from __future__ import annotations

import json

from starlette.types import ASGIApp, Message, Receive, Scope, Send

from server.problems import PROBLEM_JSON, Problem


class BodyTooLarge(Problem):
    def __init__(self, limit: int) -> None:
        super().__init__(
            413,
            f"request body exceeds the limit of {limit} bytes",
            field="body",
            code="body-too-large",
        )


class BodySizeLimitMiddleware:
    """Rejects bodies over ``max_bytes`` with a 413 problem.

    A declared ``Content-Length`` over the limit is refused before any byte is read;
    otherwise the streamed bytes are counted and reading stops at the limit (chunked
    uploads cannot get around it). Nothing has been parsed or written by then.
    """

    def __init__(self, app: ASGIApp, *, max_bytes: int) -> None:
        self.app = app
        self.max_bytes = max_bytes

    async def __call__(self, scope: Scope, receive: Receive, send: Send) -> None:
        if scope["type"] != "http":
            await self.app(scope, receive, send)
            return
        length = _content_length(scope)
        if length is not None and length > self.max_bytes:
            await _send_413(scope, send, self.max_bytes)
            return
        seen = 0
        limit = self.max_bytes

        async def limited_receive() -> Message:
            nonlocal seen
            message = await receive()
            if message["type"] == "http.request":
                seen += len(message.get("body", b""))
                if seen > limit:
                    raise BodyTooLarge(limit)
            return message

        await self.app(scope, limited_receive, send)


def _content_length(scope: Scope) -> int | None:
    for key, value in scope.get("headers", ()):
        if key == b"content-length":
            try:
                return int(value)
            except ValueError:
                return None
    return None


async def _send_413(scope: Scope, send: Send, limit: int) -> None:
    body = json.dumps(
        {
            "type": "urn:oil:problem:body-too-large",
            "title": "Request body too large",
            "status": 413,
            "detail": f"request body exceeds the limit of {limit} bytes",
            "instance": scope.get("path", ""),
            "field": "body",
        }
    ).encode()
    await send(
        {
            "type": "http.response.start",
            "status": 413,
            "headers": [
                (b"content-type", PROBLEM_JSON.encode()),
                (b"content-length", str(len(body)).encode()),
                (b"connection", b"close"),
            ],
        }
    )
    await send({"type": "http.response.body", "body": body})


class RejectNulMiddleware:
    """422 for a NUL byte in the path or query string (no back end stores one in text;
    PostgreSQL refuses it outright), before any handler sees the request."""

    def __init__(self, app: ASGIApp) -> None:
        self.app = app

    async def __call__(self, scope: Scope, receive: Receive, send: Send) -> None:
        if scope["type"] == "http":
            query = scope.get("query_string", b"")
            where = None
            if "\x00" in scope.get("path", ""):
                where = "path"
            elif b"%00" in query or b"\x00" in query:
                where = "query"
            if where is not None:
                body = json.dumps(
                    {
                        "type": "urn:oil:problem:validation",
                        "title": "Invalid input",
                        "status": 422,
                        "detail": f"the {where} contains a NUL character",
                        "instance": scope.get("path", "").replace("\x00", "\\0"),
                        "field": where,
                    }
                ).encode()
                await send(
                    {
                        "type": "http.response.start",
                        "status": 422,
                        "headers": [
                            (b"content-type", PROBLEM_JSON.encode()),
                            (b"content-length", str(len(body)).encode()),
                        ],
                    }
                )
                await send({"type": "http.response.body", "body": body})
                return
        await self.app(scope, receive, send)
