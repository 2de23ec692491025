"""The body-size middleware at the ASGI level: declared and streamed sizes, NUL guard."""

from __future__ import annotations

import asyncio
import json

from server.middleware import BodySizeLimitMiddleware, BodyTooLarge, RejectNulMiddleware


def _run(app, scope, chunks):
    sent = []
    queue = [
        {"type": "http.request", "body": c, "more_body": i < len(chunks) - 1}
        for i, c in enumerate(chunks)
    ]

    async def receive():
        return queue.pop(0) if queue else {"type": "http.disconnect"}

    async def send(message):
        sent.append(message)

    asyncio.run(app(scope, receive, send))
    return sent


def _scope(headers=(), path="/x", query=b""):
    return {
        "type": "http",
        "method": "POST",
        "path": path,
        "query_string": query,
        "headers": list(headers),
    }


def test_declared_length_over_limit_is_refused_before_reading():
    called = []

    async def inner(scope, receive, send):  # pragma: no cover - must not run
        called.append(True)

    app = BodySizeLimitMiddleware(inner, max_bytes=10)
    sent = _run(app, _scope([(b"content-length", b"11")]), [b"x" * 11])
    assert not called and sent[0]["status"] == 413
    assert json.loads(sent[1]["body"])["field"] == "body"


def test_streamed_bytes_are_counted_without_content_length():
    seen = []

    async def inner(scope, receive, send):
        while True:
            msg = await receive()
            seen.append(len(msg.get("body", b"")))
            if not msg.get("more_body"):
                break

    app = BodySizeLimitMiddleware(inner, max_bytes=10)
    try:
        _run(app, _scope(), [b"x" * 6, b"x" * 6, b"x" * 6])
    except BodyTooLarge as exc:
        assert exc.status_code == 413
    else:  # pragma: no cover
        raise AssertionError("the limit was not enforced")
    assert seen == [6]  # the second chunk crossed the limit: reading stopped there


def test_small_bodies_pass_through():
    got = []

    async def inner(scope, receive, send):
        got.append((await receive())["body"])

    _run(
        BodySizeLimitMiddleware(inner, max_bytes=10), _scope([(b"content-length", b"3")]), [b"abc"]
    )
    assert got == [b"abc"]


def test_nul_in_query_or_path_is_422():
    async def inner(scope, receive, send):  # pragma: no cover - must not run
        raise AssertionError

    app = RejectNulMiddleware(inner)
    for scope in (_scope(query=b"bssid=%00"), _scope(path="/v1/buildings/a\x00b")):
        sent = _run(app, scope, [b""])
        assert sent[0]["status"] == 422
