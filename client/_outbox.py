"""The device's outbox: binds, survey walks, scan batches and position reports waiting for
the server, on disk.

One SQLite file (standard library ``sqlite3``, ``synchronous=FULL``: a write is on disk
when :meth:`Outbox.put` returns) in the device's cache directory holds, in the order they
were made, the requests not yet acknowledged by the server: each the exact JSON body to
send, ids included (the bind's or survey's UUID, every scan's and position report's UUID),
so sending
it again is a replay
on the server, never a second copy. An entry leaves the outbox only after a 2xx for it
(a replay's too); an entry the server refuses for good (a 4xx other than 401/403/429)
stays, marked ``failed`` with the server's reason, until discarded.

Delivery is at least once (an entry is sent again until acknowledged; the process may die
between the server's commit and the local delete) and the server stores each id once: the
two together store every bind, survey, scan and position report exactly once.

An entry is stored with the device's times as its clock read them; just before its first
attempt the device moves them onto the server's clock (:meth:`Outbox.corrected`, the
offset then known: :attr:`client.OilDevice.clock_offset`) and stores the body so sent,
with the offset applied (``clock_offset``). Every later attempt sends that same body: a
retry stays a replay however the offset estimate moves.
"""

from __future__ import annotations

import json
import sqlite3
import time
import uuid
from dataclasses import dataclass
from pathlib import Path
from typing import Literal

from client._exceptions import LocalStorageError
from client._sqlite import SQLiteFile

#: What an entry holds: a bind, a survey walk, a batch of scans or of position reports.
EntryKind = Literal["bind", "survey", "scans", "positions"]
_KINDS: dict[str, EntryKind] = {
    "bind": "bind",
    "survey": "survey",
    "scans": "scans",
    "positions": "positions",
}


_COLUMNS = "seq, kind, key, body, created, attempts, state, error, clock_offset"


def _setup(db: sqlite3.Connection) -> None:
    db.execute("PRAGMA journal_mode=WAL")
    db.execute("PRAGMA synchronous=FULL")
    db.execute(
        "CREATE TABLE IF NOT EXISTS outbox ("
        " seq INTEGER PRIMARY KEY AUTOINCREMENT, kind TEXT NOT NULL,"
        " key TEXT NOT NULL UNIQUE, body TEXT NOT NULL, created REAL NOT NULL,"
        " attempts INTEGER NOT NULL DEFAULT 0, state TEXT NOT NULL DEFAULT 'queued',"
        " error TEXT, clock_offset REAL)"
    )
    columns = {row[1] for row in db.execute("PRAGMA table_info(outbox)")}
    if "clock_offset" not in columns:  # a file of an SDK before the clock correction:
        db.execute("ALTER TABLE outbox ADD COLUMN clock_offset REAL")
        # what it attempted already may be stored: sent again as it was (a replay)
        db.execute("UPDATE outbox SET clock_offset=0 WHERE attempts>0")


@dataclass(frozen=True, slots=True)
class OutboxEntry:
    """One request waiting in the outbox.

    Parameters
    ----------
    seq : int
        Its place in the order things were made.
    kind : {"bind", "survey", "scans", "positions"}
        What it holds.
    key : uuid.UUID
        The bind's or survey's UUID, or a batch's (the outbox's own).
    body : dict
        The JSON to send, ids included.
    created : float
        When it was queued (Unix seconds).
    attempts : int
        Attempts made so far.
    state : {"queued", "failed"}
        Waiting, or refused for good by the server.
    error : str or None
        The last attempt's error.
    clock_offset : float or None
        The seconds added to its device times before its first attempt (None: not yet
        attempted, the times as the device's clock read them).

    Examples
    --------
    >>> import tempfile
    >>> with tempfile.TemporaryDirectory() as d:
    ...     box = Outbox(d)
    ...     e = box.put("bind", uuid.UUID(int=1), {"space": "32-G918"})
    ...     box.close()
    >>> e.seq, e.kind, e.body, e.attempts, e.state
    (1, 'bind', {'space': '32-G918'}, 0, 'queued')
    """

    seq: int  #: its place in the order things were made
    kind: EntryKind
    key: uuid.UUID  #: the bind's or survey's UUID, or a batch's (the outbox's own)
    body: dict[str, object]  #: the JSON to send, ids included
    created: float
    attempts: int
    state: Literal["queued", "failed"]
    error: str | None
    clock_offset: float | None = None


class Outbox:
    """Durable FIFO of requests for the server (see the module doc).

    Parameters
    ----------
    directory : str or Path
        Where ``oil-outbox.sqlite3`` lives (created if missing).

    Examples
    --------
    >>> import tempfile
    >>> d = tempfile.TemporaryDirectory()
    >>> box = Outbox(d.name)
    >>> a, b = uuid.UUID(int=1), uuid.UUID(int=2)
    >>> _ = box.put("bind", a, {"space": "32-G918"})
    >>> _ = box.put("scans", b, {"scans": []})
    >>> box.attempted(a, "no response"); box.failed(b, "422")
    >>> box.queued(), [(e.kind, e.attempts, e.state) for e in box.entries()]
    (1, [('bind', 1, 'queued'), ('scans', 1, 'failed')])
    >>> box.done(a); box.discard_failed(), box.queued()
    (1, 0)
    >>> box.close(); d.cleanup()
    """

    def __init__(self, directory: str | Path) -> None:
        self.directory = Path(directory).expanduser()
        self.directory.mkdir(parents=True, exist_ok=True)
        self.path = self.directory / "oil-outbox.sqlite3"
        # a damaged file is kept aside (it may hold writes not yet sent), never deleted
        self._file = SQLiteFile(self.path, _setup, keep_corrupt=True)

    @property
    def resets(self) -> int:
        """How often the file was found damaged and set aside (see :mod:`client._sqlite`)."""
        return self._file.resets

    @property
    def _db(self) -> sqlite3.Connection:
        return self._file._db

    def close(self) -> None:
        self._file.close()

    def put(self, kind: EntryKind, key: uuid.UUID, body: dict[str, object]) -> OutboxEntry:
        """Append a request (durable on return). The same ``key`` again is a no-op.

        Raises :class:`~client.LocalStorageError` (chained to the ``sqlite3`` or ``OSError``)
        when the row cannot be written, e.g. on a full disk: the insert is one SQLite
        transaction, so then nothing was queued."""
        row = (kind, str(key), json.dumps(body, separators=(",", ":")), time.time())
        q = "INSERT OR IGNORE INTO outbox (kind, key, body, created) VALUES (?, ?, ?, ?)"
        try:
            self._file.run(lambda db: db.execute(q, row))
        except (sqlite3.Error, OSError) as exc:
            raise LocalStorageError(
                f"cannot store the {kind} in the outbox {self.path} ({exc}): nothing was "
                "queued, nothing sent",
                path=self.path,
            ) from exc
        entry = self.get(key)
        assert entry is not None
        return entry

    def get(self, key: uuid.UUID) -> OutboxEntry | None:
        q = f"SELECT {_COLUMNS} FROM outbox WHERE key=?"
        row = self._file.run(lambda db: db.execute(q, (str(key),)).fetchone())
        return None if row is None else _entry(row)

    def entries(self, state: Literal["queued", "failed"] | None = None) -> list[OutboxEntry]:
        """The entries (of one state), oldest first."""
        q = f"SELECT {_COLUMNS} FROM outbox"
        args: tuple[str, ...] = ()
        if state is not None:
            q, args = q + " WHERE state=?", (state,)
        q += " ORDER BY seq"
        rows = self._file.run(lambda db: db.execute(q, args).fetchall())
        return [_entry(r) for r in rows]

    def queued(self) -> int:
        """How many entries wait for delivery (one indexed count, no write)."""
        q = "SELECT count(*) FROM outbox WHERE state='queued'"
        return int(self._file.run(lambda db: db.execute(q).fetchone()[0]))

    def corrected(
        self, key: uuid.UUID, body: dict[str, object], clock_offset: float, *, again: bool = False
    ) -> OutboxEntry | None:
        """Store the body to send (its times moved by ``clock_offset`` seconds onto the
        server's clock) before the first attempt; once only (an entry corrected already
        keeps its body), unless ``again`` (the server refused the times, storing nothing).
        The entry as stored (None: gone)."""
        q = "UPDATE outbox SET body=?, clock_offset=? WHERE key=?"
        q += "" if again else " AND clock_offset IS NULL"
        row = (json.dumps(body, separators=(",", ":")), float(clock_offset), str(key))
        self._file.run(lambda db: db.execute(q, row))
        return self.get(key)

    def attempted(self, key: uuid.UUID, error: str) -> None:
        """One more attempt without an answer (stays queued)."""
        q = "UPDATE outbox SET attempts=attempts+1, error=? WHERE key=?"
        self._file.run(lambda db: db.execute(q, (error, str(key))))

    def failed(self, key: uuid.UUID, error: str) -> None:
        """The server refused it for good: kept, marked failed, no longer sent."""
        q = "UPDATE outbox SET attempts=attempts+1, state='failed', error=? WHERE key=?"
        self._file.run(lambda db: db.execute(q, (error, str(key))))

    def done(self, key: uuid.UUID) -> None:
        """The server acknowledged it: gone."""
        self._file.run(lambda db: db.execute("DELETE FROM outbox WHERE key=?", (str(key),)))

    def discard(self, kind: EntryKind) -> int:
        """Drop every entry of ``kind``, queued or failed (e.g. position reports once the
        device opted out: they must not be sent); how many."""
        return int(
            self._file.run(
                lambda db: db.execute("DELETE FROM outbox WHERE kind=?", (kind,)).rowcount
            )
        )

    def discard_failed(self) -> int:
        """Drop the failed entries; how many."""
        q = "DELETE FROM outbox WHERE state='failed'"
        return int(self._file.run(lambda db: db.execute(q).rowcount))


def _entry(
    row: tuple[int, str, str, str, float, int, str, str | None, float | None],
) -> OutboxEntry:
    seq, kind, key, body, created, attempts, state, error, clock_offset = row
    assert kind in _KINDS and state in ("queued", "failed")
    return OutboxEntry(
        int(seq),
        _KINDS[kind],
        uuid.UUID(key),
        json.loads(body),
        float(created),
        int(attempts),
        "queued" if state == "queued" else "failed",
        error,
        None if clock_offset is None else float(clock_offset),
    )
