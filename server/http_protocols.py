"""uvicorn's HTTP protocols, with their own refusals answered as problem documents.

A request uvicorn cannot parse never reaches the app: a malformed request line, or one
over the parser's size limit (``GET /v1/fingerprints/nearby`` with 5,000 ``bssid``
parameters is a 120 kB request line; httptools refuses it). uvicorn then sends a bare
``400 text/plain``; these subclasses send the same status as ``application/problem+json``,
so a client sees one error format whatever refused it. ``oil serve`` uses
:func:`http_protocol`; with uvicorn directly:
``uvicorn --http server.http_protocols:ProblemH11Protocol server.main:app``.
"""

from __future__ import annotations

import asyncio
import json

from uvicorn.protocols.http.h11_impl import H11Protocol

from server.problems import PROBLEM_JSON

DETAIL = (
    "the HTTP request could not be read: malformed, or its request line or headers are "
    "longer than the server accepts (a nearby query names at most 500 BSSIDs)"
)


def problem_400() -> bytes:
    """The problem document of a request the HTTP parser refused."""
    return json.dumps(
        {
            "type": "urn:oil:problem:bad-request",
            "title": "Bad request",
            "status": 400,
            "detail": DETAIL,
            "field": "request",
        }
    ).encode()


def _response(body: bytes) -> bytes:
    return b"".join(
        [
            b"HTTP/1.1 400 Bad Request\r\n",
            b"content-type: " + PROBLEM_JSON.encode() + b"\r\n",
            b"content-length: " + str(len(body)).encode() + b"\r\n",
            b"connection: close\r\n\r\n",
            body,
        ]
    )


class ProblemH11Protocol(H11Protocol):
    """uvicorn's h11 protocol; an unparseable request gets a 400 problem document."""

    def send_400_response(self, msg: str) -> None:
        self.transport.write(_response(problem_400()))
        self.transport.close()


try:  # httptools is optional (uvicorn[standard]); it is uvicorn's default when present
    from uvicorn.protocols.http.httptools_impl import HttpToolsProtocol
except ImportError:  # pragma: no cover - depends on the installation
    HttpToolsProtocol = None  # type: ignore[assignment,misc]

if HttpToolsProtocol is not None:

    class ProblemHttpToolsProtocol(HttpToolsProtocol):
        """uvicorn's httptools protocol; an unparseable request gets a 400 problem."""

        def send_400_response(self, msg: str) -> None:
            self.transport.write(_response(problem_400()))
            self.transport.close()


def http_protocol() -> type[asyncio.Protocol]:
    """The protocol ``oil serve`` runs: httptools when installed (uvicorn's own choice),
    else h11, each answering its refusals as problem documents."""
    if HttpToolsProtocol is not None:
        return ProblemHttpToolsProtocol
    return ProblemH11Protocol
