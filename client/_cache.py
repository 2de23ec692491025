"""The on-device cache: versioned fingerprints, route networks, coverage and calibration.

One SQLite file (standard library ``sqlite3``) in a cache directory holds one entry per
``(kind, building, floor)`` scope — ``kind`` is ``fingerprints``, ``routes``,
``coverage``, ``calibration``, ``scans`` or ``cells`` (per-cell fingerprints); ``floor``
is ``""`` for a building-wide scope — with the document (JSON text, as the server sent it
or merged), its version and ETag, its size, when it was last used and when it was last
*relevant* (among the floors the device heard, §2.3.1). It survives restarts and needs no network.

Reading never writes: "used" and "relevant" are marked by :meth:`DeviceCache.touch`
(prefetch does it), so localizing from the cache costs no disk write. Each kind has a
generation, increased by every write of that kind: a reader holding a parsed copy re-reads
only when the generation of its kind moved.

Bounded: :meth:`DeviceCache.evict` drops entries not used for ``max_age`` seconds
(stale), then — while the total exceeds ``max_bytes`` — those least recently relevant
(distant: floors the device has not heard for longest), least recently used first.
"""

from __future__ import annotations

import sqlite3
import time
from collections.abc import Callable, Iterator
from dataclasses import dataclass
from pathlib import Path
from typing import Literal, Self, get_args

from client._sqlite import SQLiteFile, log

#: What the cache holds.
Kind = Literal["fingerprints", "routes", "coverage", "calibration", "scans", "cells"]
KINDS: tuple[Kind, ...] = get_args(Kind)

#: A cache key: (kind, building, floor or None).
Key = tuple[str, str, str | None]

_COLUMNS = "kind, building, floor, version, etag, size, last_used, last_relevant, doc"


_CREATE = (
    "CREATE TABLE IF NOT EXISTS entries ("
    " kind TEXT NOT NULL, building TEXT NOT NULL, floor TEXT NOT NULL,"
    " version INTEGER NOT NULL, etag TEXT, size INTEGER NOT NULL,"
    " last_used REAL NOT NULL, last_relevant REAL NOT NULL, doc TEXT NOT NULL,"
    " PRIMARY KEY (kind, building, floor))"
)


def _setup(db: sqlite3.Connection) -> None:
    db.execute("PRAGMA journal_mode=WAL")
    db.execute(_CREATE)
    columns = {row[1] for row in db.execute("PRAGMA table_info(entries)")}
    if not set(_COLUMNS.split(", ")) <= columns:
        # a file of another SDK version without these columns: every read raised
        # "no such column"; all of it can be fetched again, so it starts anew
        log.warning("oil-cache.sqlite3 of another version (columns %s): starting anew", columns)
        db.execute("DROP TABLE entries")
        db.execute(_CREATE)


@dataclass(frozen=True, slots=True)
class CacheEntry:
    """One cached document: its scope, version, ETag, size, use times and JSON text.

    Parameters
    ----------
    kind : str
        One of :data:`KINDS`.
    building : str
        The building of the scope.
    floor : str or None
        The floor of the scope (None: building-wide).
    version : int
        The document's version on the server.
    etag : str or None
        The entity tag to revalidate it with.
    size : int
        Length of ``text`` (bytes of UTF-8).
    last_used, last_relevant : float
        Clock times it was last used, and last among the floors the device heard.
    text : str
        The document (JSON text).

    Examples
    --------
    >>> import tempfile
    >>> with tempfile.TemporaryDirectory() as d, DeviceCache(d, clock=lambda: 100.0) as c:
    ...     e = c.put("coverage", "32", "9", '{"version": 7}', version=7, etag='"c7"')
    >>> e.floor, e.version, e.etag, e.size, e.last_used
    ('9', 7, '"c7"', 14, 100.0)
    """

    kind: str
    building: str
    floor: str | None
    version: int
    etag: str | None
    size: int
    last_used: float
    last_relevant: float
    text: str


class DeviceCache:
    """On-disk cache of server documents, keyed by (kind, building, floor).

    Parameters
    ----------
    directory : str or Path
        Where ``oil-cache.sqlite3`` lives (created if missing).
    max_bytes : int, default=64 MiB
        Bound on the stored documents' total size; :meth:`evict` enforces it.
    max_age : float, default=30 days
        Entries not used for this many seconds are stale and evicted first.
    clock : callable, default=time.time
        The time source (seconds), replaceable in tests.

    Examples
    --------
    >>> import tempfile
    >>> d = tempfile.TemporaryDirectory()
    >>> cache = DeviceCache(d.name, max_bytes=20)
    >>> _ = cache.put("fingerprints", "32", "9", '{"spaces": []}', version=3)
    >>> _ = cache.put("routes", "32", None, '{"nodes": [], "edges": []}', version=1)
    >>> cache.version("fingerprints", "32", "9"), cache.total_bytes()
    (3, 40)
    >>> cache.evict(keep={("32", "9")})  # over max_bytes: the distant entry goes
    [('routes', '32', None)]
    >>> cache.close(); d.cleanup()
    """

    def __init__(
        self,
        directory: str | Path,
        *,
        max_bytes: int = 64 * 1024 * 1024,
        max_age: float = 30 * 86400.0,
        clock: Callable[[], float] = time.time,
    ) -> None:
        self.directory = Path(directory).expanduser()  # "~/.cache/oil" as the README writes it
        self.max_bytes = int(max_bytes)
        self.max_age = float(max_age)
        self.clock = clock
        self.directory.mkdir(parents=True, exist_ok=True)
        self.path = self.directory / "oil-cache.sqlite3"
        self._generation = dict.fromkeys(KINDS, 0)
        # a damaged file is deleted and the cache starts empty: all of it can be fetched again
        self._file = SQLiteFile(self.path, _setup, on_reset=self._all_changed)
        self._data_version = self._read_data_version()

    @property
    def resets(self) -> int:
        """How often the file was found damaged and started anew (see :mod:`client._sqlite`)."""
        return self._file.resets

    # -- plumbing -------------------------------------------------------------------------
    def close(self) -> None:
        self._file.close()

    def __enter__(self) -> Self:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()

    @staticmethod
    def _key(kind: str, building: str, floor: str | None) -> tuple[str, str, str]:
        if kind not in KINDS:
            raise ValueError(f"unknown cache kind {kind!r}; valid: {', '.join(KINDS)}")
        return kind, building, floor or ""

    @staticmethod
    def _entry(row: tuple[str, str, str, int, str | None, int, float, float, str]) -> CacheEntry:
        kind, b, f, v, etag, size, used, rel, doc = row
        return CacheEntry(kind, b, f or None, int(v), etag, int(size), used, rel, doc)

    def _bump(self, kind: str) -> None:
        for k in KINDS:
            if k == kind:
                self._generation[k] += 1

    def _all_changed(self) -> None:
        for k in KINDS:
            self._generation[k] += 1

    def _read_data_version(self) -> int:
        return int(self._file.run(lambda db: db.execute("PRAGMA data_version").fetchone()[0]))

    # -- reading (never writes) -----------------------------------------------------------
    def generation(self, kind: Kind) -> int:
        """A counter that moves with every write of ``kind`` by this cache object, and of
        every kind when another connection (another process or ``DeviceCache`` on the same
        directory) wrote the file: SQLite's ``PRAGMA data_version``, one read, no write."""
        return self.generations()[kind]

    def generations(self) -> dict[Kind, int]:
        """Every kind's :meth:`generation`, for one read of ``data_version``."""
        version = self._read_data_version()
        if version != self._data_version:
            self._data_version = version
            self._all_changed()
        return dict(self._generation)

    def get(self, kind: Kind, building: str, floor: str | None = None) -> CacheEntry | None:
        """The cached entry of a scope, or None."""
        k = self._key(kind, building, floor)
        q = f"SELECT {_COLUMNS} FROM entries WHERE kind=? AND building=? AND floor=?"
        row = self._file.run(lambda db: db.execute(q, k).fetchone())
        return None if row is None else self._entry(row)

    def version(self, kind: Kind, building: str, floor: str | None = None) -> int | None:
        k = self._key(kind, building, floor)
        q = "SELECT version FROM entries WHERE kind=? AND building=? AND floor=?"
        row = self._file.run(lambda db: db.execute(q, k).fetchone())
        return None if row is None else int(row[0])

    def entries(self, kind: Kind | None = None) -> list[CacheEntry]:
        """Every entry (of one kind), in (kind, building, floor) order."""
        q = f"SELECT {_COLUMNS} FROM entries"
        args: tuple[str, ...] = ()
        if kind is not None:
            q, args = q + " WHERE kind=?", (kind,)
        q += " ORDER BY kind, building, floor"
        rows = self._file.run(lambda db: db.execute(q, args).fetchall())
        return [self._entry(r) for r in rows]

    def __iter__(self) -> Iterator[CacheEntry]:
        return iter(self.entries())

    def total_bytes(self) -> int:
        q = "SELECT COALESCE(SUM(size), 0) FROM entries"
        return int(self._file.run(lambda db: db.execute(q).fetchone()[0]))

    # -- writing --------------------------------------------------------------------------
    def put(
        self,
        kind: Kind,
        building: str,
        floor: str | None,
        text: str,
        *,
        version: int,
        etag: str | None = None,
        relevant: bool = True,
    ) -> CacheEntry:
        """Store (replace) a scope's document (JSON text)."""
        k = self._key(kind, building, floor)
        now = self.clock()

        def write(db: sqlite3.Connection) -> float:
            old = db.execute(
                "SELECT last_relevant FROM entries WHERE kind=? AND building=? AND floor=?", k
            ).fetchone()
            rel = now if relevant or old is None else float(old[0])
            db.execute(
                "INSERT OR REPLACE INTO entries VALUES (?, ?, ?, ?, ?, ?, ?, ?, ?)",
                (*k, int(version), etag, len(text), now, rel, text),
            )
            self._bump(kind)
            return rel

        rel = self._file.run(write)
        return CacheEntry(
            kind, building, floor or None, int(version), etag, len(text), now, rel, text
        )

    def touch(
        self, kind: Kind, building: str, floor: str | None = None, *, relevant: bool = False
    ) -> None:
        """Mark a scope used (and, with ``relevant``, heard nearby now)."""
        k = self._key(kind, building, floor)
        now = self.clock()
        col = "last_used=?, last_relevant=?" if relevant else "last_used=?"
        args = (now, now) if relevant else (now,)
        q = f"UPDATE entries SET {col} WHERE kind=? AND building=? AND floor=?"
        self._file.run(lambda db: db.execute(q, (*args, *k)))

    def delete(self, kind: Kind, building: str, floor: str | None = None) -> None:
        k = self._key(kind, building, floor)

        def drop(db: sqlite3.Connection) -> None:
            db.execute("DELETE FROM entries WHERE kind=? AND building=? AND floor=?", k)
            self._bump(kind)

        self._file.run(drop)

    def evict(self, *, keep: set[tuple[str, str | None]] | None = None) -> list[Key]:
        """Drop stale entries, then distant ones until under ``max_bytes``.

        ``keep``: ``(building, floor)`` scopes never evicted in this call (the floors the
        device hears now). Returns the evicted keys.
        """
        kept = {(b, f or "") for b, f in (keep or set())}
        now = self.clock()
        return self._file.run(lambda db: self._evict(db, kept, now))

    def _evict(self, db: sqlite3.Connection, kept: set[tuple[str, str]], now: float) -> list[Key]:
        gone: list[Key] = []
        rows = db.execute(
            "SELECT kind, building, floor, size, last_used FROM entries"
            " ORDER BY last_relevant, last_used, size DESC"
        ).fetchall()
        total = sum(r[3] for r in rows)
        for kind, b, f, size, used in rows:
            protected = (b, f) in kept or (b, "") in kept
            if not protected and now - used > self.max_age:
                gone.append((kind, b, f or None))
                total -= size
        for kind, b, f, size, _used in rows:
            if total <= self.max_bytes:
                break
            if (kind, b, f or None) in gone or (b, f) in kept or (b, "") in kept:
                continue
            gone.append((kind, b, f or None))
            total -= size
        for kind, b, f in gone:
            db.execute(
                "DELETE FROM entries WHERE kind=? AND building=? AND floor=?",
                (kind, b, f or ""),
            )
            self._bump(kind)
        return gone
