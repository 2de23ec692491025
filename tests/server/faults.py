"""Fault injection for the server tests: a TCP proxy in front of PostgreSQL that can stop
forwarding, freeze and drop its connections, and a real uvicorn server on an ephemeral
port.

:class:`FaultProxy` listens on 127.0.0.1 (an ephemeral port) and forwards to the target;
``down()`` closes the listener and resets every connection (connection refused: the
database unreachable), ``freeze()`` keeps connections open and accepts new ones but
forwards nothing (a database that accepts but never answers), ``resume()`` forwards
again (held bytes are delivered), ``restart()`` resets every connection and keeps
listening (a database restart). The machine's PostgreSQL is never touched.
"""

from __future__ import annotations

import asyncio
import socket
import threading
import time
from collections.abc import Iterator
from contextlib import contextmanager
from typing import Any


class FaultProxy:
    def __init__(self, host: str, port: int) -> None:
        self.target = (host, port)
        self.loop = asyncio.new_event_loop()
        self._thread = threading.Thread(target=self.loop.run_forever, daemon=True)
        self._thread.start()
        self._writers: set[asyncio.StreamWriter] = set()
        self._server: asyncio.Server | None = None
        self.flowing = self._call(self._event())
        self.port = self._call(self._listen(0))

    # ------------------------------------------------------------------ control
    def freeze(self) -> None:
        self.loop.call_soon_threadsafe(self.flowing.clear)

    def resume(self) -> None:
        self.loop.call_soon_threadsafe(self.flowing.set)

    def down(self) -> None:
        self._call(self._down())

    def up(self) -> None:
        self._call(self._listen(self.port))

    def restart(self) -> None:
        self._call(self._reset_all())

    def close(self) -> None:
        self._call(self._down())
        self._call(self._cancel_tasks())
        self.loop.call_soon_threadsafe(self.loop.stop)
        self._thread.join(5)

    async def _cancel_tasks(self) -> None:
        me = asyncio.current_task()
        tasks = [t for t in asyncio.all_tasks() if t is not me]
        for t in tasks:
            t.cancel()
        await asyncio.gather(*tasks, return_exceptions=True)

    # ------------------------------------------------------------------ the loop
    def _call(self, coro: Any) -> Any:
        return asyncio.run_coroutine_threadsafe(coro, self.loop).result(10)

    async def _event(self) -> asyncio.Event:
        ev = asyncio.Event()
        ev.set()
        return ev

    async def _listen(self, port: int) -> int:
        self._server = await asyncio.start_server(
            self._handle, "127.0.0.1", port, reuse_address=True
        )
        return int(self._server.sockets[0].getsockname()[1])

    async def _down(self) -> None:
        if self._server is not None:
            self._server.close()
            self._server = None
        await self._reset_all()

    async def _reset_all(self) -> None:
        for w in list(self._writers):
            w.transport.abort()  # RST: the peer sees its connection reset
        self._writers.clear()

    async def _handle(self, creader: asyncio.StreamReader, cwriter: asyncio.StreamWriter) -> None:
        self._writers.add(cwriter)
        await self.flowing.wait()  # frozen: accepted, and nothing happens
        try:
            ureader, uwriter = await asyncio.open_connection(*self.target)
        except OSError:
            cwriter.transport.abort()
            return
        self._writers.add(uwriter)
        await asyncio.gather(
            self._pump(creader, uwriter), self._pump(ureader, cwriter), return_exceptions=True
        )
        for w in (cwriter, uwriter):
            self._writers.discard(w)
            w.transport.abort()

    async def _pump(self, reader: asyncio.StreamReader, writer: asyncio.StreamWriter) -> None:
        try:
            while True:
                await self.flowing.wait()
                data = await reader.read(65536)
                if not data:
                    break
                await self.flowing.wait()  # frozen while reading: hold the bytes
                writer.write(data)
                await writer.drain()
        except ConnectionError:
            pass  # reset by a fault (or by the peer): the other side is reset too
        finally:
            writer.transport.abort()


def proxied_url(url: str, port: int) -> str:
    """``url`` (a PostgreSQL URL) through 127.0.0.1:``port``."""
    from sqlalchemy.engine import make_url

    return make_url(url).set(host="127.0.0.1", port=port).render_as_string(hide_password=False)


@contextmanager
def live_server(app: Any, **config: Any) -> Iterator[str]:
    """``app`` served by uvicorn in a thread on an ephemeral 127.0.0.1 port; its base URL."""
    import uvicorn

    sock = socket.socket()
    sock.setsockopt(socket.SOL_SOCKET, socket.SO_REUSEADDR, 1)
    sock.bind(("127.0.0.1", 0))
    port = sock.getsockname()[1]
    server = uvicorn.Server(uvicorn.Config(app, log_level="warning", **config))
    thread = threading.Thread(target=server.run, kwargs={"sockets": [sock]}, daemon=True)
    thread.start()
    deadline = time.monotonic() + 20
    while not server.started:
        assert thread.is_alive() and time.monotonic() < deadline, "uvicorn did not start"
        time.sleep(0.02)
    try:
        yield f"http://127.0.0.1:{port}"
    finally:
        server.should_exit = True
        thread.join(10)
        sock.close()
