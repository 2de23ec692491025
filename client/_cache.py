"""The on-device cache: versioned fingerprints, route networks, coverage and calibration.

One SQLite file (standard library ``sqlite3``) in a cache directory holds one entry per
``(kind, building, floor)`` scope — ``kind`` is ``fingerprints``, ``routes``,
``coverage`` or ``calibration`` (a building's per-device-model RSSI transforms); ``floor``
is ``""`` for a building-wide scope — with the document (JSON), its version and ETag, its
size, when it was last used and when it was last *relevant* (among the floors the device
heard, §2.3.1). It survives restarts and needs no network.

Deltas: :meth:`FingerprintCache.apply_fingerprints` merges a ``since`` delta of the
:mod:`oil.fingerprint.wire` format into the stored snapshot (spaces replaced wholesale,
removed spaces dropped), so the cache always holds a full snapshot per scope.

Bounded: :meth:`FingerprintCache.evict` drops entries not used for ``max_age`` seconds
(stale), then — while the total exceeds ``max_bytes`` — those least recently relevant
(distant: floors the device has not heard for longest), least recently used first.
"""

from __future__ import annotations

import json
import sqlite3
import threading
import time
from collections.abc import Iterator
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Self

KINDS = ("fingerprints", "routes", "coverage", "calibration")


@dataclass(frozen=True, slots=True)
class CacheEntry:
    kind: str
    building: str
    floor: str | None
    version: int
    etag: str | None
    size: int
    last_used: float
    last_relevant: float
    doc: dict[str, Any]


def merge_fingerprint_docs(base: dict[str, Any], delta: dict[str, Any]) -> dict[str, Any]:
    """Apply a wire-form delta (or snapshot) to a stored snapshot; returns a new snapshot.

    A snapshot (``since`` 0) replaces the base. A delta from a version newer than the
    base raises ``ValueError`` (a gap: fetch a snapshot instead).
    """
    since = int(delta.get("since", 0))
    if since == 0:
        return dict(delta)
    if since > int(base.get("version", 0)):
        raise ValueError(f"delta since {since} cannot apply to a snapshot at {base['version']}")
    spaces = {s["id"]: s for s in base.get("spaces", [])}
    for s in delta.get("spaces", []):
        spaces[s["id"]] = s
    for sid in delta.get("removed", []):
        spaces.pop(sid, None)
    out = dict(base)
    out["spaces"] = [spaces[k] for k in sorted(spaces)]
    out["removed"] = []
    out["since"] = 0
    out["version"] = max(int(base.get("version", 0)), int(delta["version"]))
    return out


class FingerprintCache:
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
    """

    def __init__(
        self,
        directory: str | Path,
        *,
        max_bytes: int = 64 * 1024 * 1024,
        max_age: float = 30 * 86400.0,
        clock: Any = time.time,
    ) -> None:
        self.directory = Path(directory)
        self.max_bytes = int(max_bytes)
        self.max_age = float(max_age)
        self.clock = clock
        self.directory.mkdir(parents=True, exist_ok=True)
        self.path = self.directory / "oil-cache.sqlite3"
        self._lock = threading.Lock()
        self._db = sqlite3.connect(self.path, check_same_thread=False, isolation_level=None)
        self._db.execute("PRAGMA journal_mode=WAL")
        self._db.execute(
            "CREATE TABLE IF NOT EXISTS entries ("
            " kind TEXT NOT NULL, building TEXT NOT NULL, floor TEXT NOT NULL,"
            " version INTEGER NOT NULL, etag TEXT, size INTEGER NOT NULL,"
            " last_used REAL NOT NULL, last_relevant REAL NOT NULL, doc TEXT NOT NULL,"
            " PRIMARY KEY (kind, building, floor))"
        )
        self.generation = 0  #: increases on every write (the localizer recompiles on change)

    # -- plumbing -------------------------------------------------------------------------
    def close(self) -> None:
        with self._lock:
            self._db.close()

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
    def _entry(row: tuple[Any, ...]) -> CacheEntry:
        kind, b, f, v, etag, size, used, rel, doc = row
        return CacheEntry(kind, b, f or None, int(v), etag, int(size), used, rel, json.loads(doc))

    # -- reading --------------------------------------------------------------------------
    def get(self, kind: str, building: str, floor: str | None = None) -> CacheEntry | None:
        """The cached entry of a scope (marks it used), or None."""
        k = self._key(kind, building, floor)
        with self._lock:
            row = self._db.execute(
                "SELECT kind, building, floor, version, etag, size, last_used, last_relevant, doc"
                " FROM entries WHERE kind=? AND building=? AND floor=?",
                k,
            ).fetchone()
            if row is None:
                return None
            self._db.execute(
                "UPDATE entries SET last_used=? WHERE kind=? AND building=? AND floor=?",
                (self.clock(), *k),
            )
        return self._entry(row)

    def version(self, kind: str, building: str, floor: str | None = None) -> int | None:
        k = self._key(kind, building, floor)
        with self._lock:
            row = self._db.execute(
                "SELECT version FROM entries WHERE kind=? AND building=? AND floor=?", k
            ).fetchone()
        return None if row is None else int(row[0])

    def entries(self, kind: str | None = None) -> list[CacheEntry]:
        """Every entry (of one kind), without marking them used."""
        q = (
            "SELECT kind, building, floor, version, etag, size, last_used, last_relevant, doc"
            " FROM entries"
        )
        args: tuple[Any, ...] = ()
        if kind is not None:
            q, args = q + " WHERE kind=?", (kind,)
        with self._lock:
            rows = self._db.execute(q + " ORDER BY kind, building, floor", args).fetchall()
        return [self._entry(r) for r in rows]

    def __iter__(self) -> Iterator[CacheEntry]:
        return iter(self.entries())

    def total_bytes(self) -> int:
        with self._lock:
            return int(self._db.execute("SELECT COALESCE(SUM(size), 0) FROM entries").fetchone()[0])

    # -- writing --------------------------------------------------------------------------
    def put(
        self,
        kind: str,
        building: str,
        floor: str | None,
        doc: dict[str, Any],
        *,
        version: int,
        etag: str | None = None,
        relevant: bool = True,
    ) -> CacheEntry:
        """Store (replace) a scope's document."""
        k = self._key(kind, building, floor)
        text = json.dumps(doc, separators=(",", ":"))
        now = self.clock()
        with self._lock:
            old = self._db.execute(
                "SELECT last_relevant FROM entries WHERE kind=? AND building=? AND floor=?", k
            ).fetchone()
            rel = now if relevant or old is None else old[0]
            self._db.execute(
                "INSERT OR REPLACE INTO entries VALUES (?, ?, ?, ?, ?, ?, ?, ?, ?)",
                (*k, int(version), etag, len(text), now, rel, text),
            )
            self.generation += 1
        return CacheEntry(
            k[0], building, floor or None, int(version), etag, len(text), now, rel, doc
        )

    def apply_fingerprints(
        self, building: str, floor: str | None, doc: dict[str, Any], *, etag: str | None = None
    ) -> CacheEntry:
        """Merge a fingerprint snapshot or ``since`` delta into the cached scope."""
        cur = self.get("fingerprints", building, floor)
        merged = merge_fingerprint_docs(cur.doc if cur else {"version": 0, "spaces": []}, doc)
        return self.put(
            "fingerprints", building, floor, merged, version=int(merged["version"]), etag=etag
        )

    def touch(
        self, kind: str, building: str, floor: str | None = None, *, relevant: bool = False
    ) -> None:
        """Mark a scope used (and, with ``relevant``, heard nearby now)."""
        k = self._key(kind, building, floor)
        now = self.clock()
        col = "last_used=?, last_relevant=?" if relevant else "last_used=?"
        args = (now, now) if relevant else (now,)
        with self._lock:
            self._db.execute(
                f"UPDATE entries SET {col} WHERE kind=? AND building=? AND floor=?", (*args, *k)
            )

    def delete(self, kind: str, building: str, floor: str | None = None) -> None:
        with self._lock:
            self._db.execute(
                "DELETE FROM entries WHERE kind=? AND building=? AND floor=?",
                self._key(kind, building, floor),
            )
            self.generation += 1

    def evict(
        self, *, keep: set[tuple[str, str | None]] | None = None
    ) -> list[tuple[str, str, str | None]]:
        """Drop stale entries, then distant ones until under ``max_bytes``.

        ``keep``: ``(building, floor)`` scopes never evicted in this call (the floors the
        device hears now). Returns the evicted keys.
        """
        keep = {(b, f or "") for b, f in (keep or set())}
        now = self.clock()
        gone: list[tuple[str, str, str | None]] = []
        with self._lock:
            rows = self._db.execute(
                "SELECT kind, building, floor, size, last_used, last_relevant FROM entries"
                " ORDER BY last_relevant, last_used, size DESC"
            ).fetchall()
            total = sum(r[3] for r in rows)
            for kind, b, f, size, used, _rel in rows:
                protected = (b, f) in keep or (b, "") in keep
                if not protected and now - used > self.max_age:
                    gone.append((kind, b, f or None))
                    total -= size
            for kind, b, f, size, _used, _rel in rows:
                if total <= self.max_bytes:
                    break
                if (kind, b, f or None) in gone or (b, f) in keep or (b, "") in keep:
                    continue
                gone.append((kind, b, f or None))
                total -= size
            for kind, b, f in gone:
                self._db.execute(
                    "DELETE FROM entries WHERE kind=? AND building=? AND floor=?",
                    (kind, b, f or ""),
                )
            if gone:
                self.generation += 1
        return gone
