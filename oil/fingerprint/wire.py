"""Compact, versioned, JSON-serialisable wire form of a :class:`FingerprintDB`.

Layout (``format_version`` 1)::

    {
      "format": "oil.fingerprints", "format_version": 1,
      "version": 42,            # the database version this document brings you to
      "since": 17,              # 0 for a full snapshot; else the version it is a delta from
      "grid": {"lo": -110, "hi": 0},
      "encoding": "counts",     # or "logprob"
      "spaces": [
        {"id": "32-G825", "version": 40, "n_scans": 12,       # n_scans = the sample weight
         "position": [x, y] | null, "pos_sum": [sx, sy, n], "building": "32" | null,
         "floor": "8" | null,
         "aps": {"aa:bb:cc:dd:ee:ff": [first_bin, c0, c1, ...], ...}},
        ...
      ],
      "removed": ["old-space", ...]
    }

Each AP's counts are run-length trimmed: ``first_bin`` is the index of the first non-zero
bin, followed by the counts up to the last non-zero one. With ``encoding="logprob"`` each AP
instead carries ``[n_readings, q0, q1, ..., q_last]`` with ``q = round(1000 * log p)`` over
the whole grid (for consumers that do not want to re-estimate); a ``logprob`` document also
records the estimator it was made with. Only ``counts`` documents can be merged into a
:class:`FingerprintDB` (they are the source of truth; log-probs are a derived cache).
"""

from __future__ import annotations

from collections.abc import Iterable
from typing import Any

import numpy as np

from oil.fingerprint.counts import trim, untrim
from oil.fingerprint.database import FingerprintDB, SpaceFingerprint
from oil.fingerprint.estimators import EstimatorConfig, RSSIGrid, log_pmf

FORMAT = "oil.fingerprints"
FORMAT_VERSION = 1


def to_wire(
    db: FingerprintDB,
    *,
    since: int = 0,
    encoding: str = "counts",
    estimator: EstimatorConfig | None = None,
    spaces: Iterable[str] | None = None,
) -> dict[str, Any]:
    """The spaces changed after ``since`` (all of them for ``since=0``) as a JSON-able dict.

    Parameters
    ----------
    db : FingerprintDB
    since : int, default 0
        The version the client holds: only spaces stamped after it, and the spaces removed
        after it, are written.
    encoding : {"counts", "logprob"}, default "counts"
    estimator : EstimatorConfig, optional
        For ``logprob``: the estimator the log-probabilities come from.
    spaces : iterable of str, optional
        Restricts the document to those space ids (e.g. one building or floor).

    Returns
    -------
    dict
        The document of the module's layout.

    Examples
    --------
    >>> db = FingerprintDB()
    >>> db.add_scans("kitchen", [{"aa": -50}, {"aa": -52}, {}])
    >>> doc = to_wire(db)
    >>> doc["version"], doc["since"], doc["spaces"][0]["n_scans"], doc["spaces"][0]["aps"]
    (1, 0, 3, {'aa': [58, 1, 0, 1]})
    >>> to_wire(db, encoding="logprob")["spaces"][0]["aps"]["aa"][0]  # readings behind it
    2
    """
    if encoding not in ("counts", "logprob"):
        raise ValueError(f"unknown encoding {encoding!r}; valid: counts, logprob")
    changed, removed = db.changed_since(since)
    if spaces is not None:
        keep = set(spaces)
        changed = [s for s in changed if s in keep]
        removed = [s for s in removed if s in keep]
    est = estimator or EstimatorConfig(grid=db.grid)
    entries: list[dict[str, Any]] = []
    for sid in changed:
        entries.append(_space_entry(db.space(sid), encoding, est, db.grid.n_bins))
    doc: dict[str, Any] = {
        "format": FORMAT,
        "format_version": FORMAT_VERSION,
        "version": db.version,
        "since": int(since),
        "grid": {"lo": db.grid.lo, "hi": db.grid.hi},
        "encoding": encoding,
        "spaces": entries,
        "removed": sorted(removed),
    }
    if encoding == "logprob":
        doc["estimator"] = {
            "kind": est.kind,
            "kernel_width": est.kernel_width,
            "m_weight": est.phi,
            "m_relative": est.m_relative,
        }
    return doc


def _space_entry(
    fp: SpaceFingerprint, encoding: str, est: EstimatorConfig, n_bins: int
) -> dict[str, Any]:
    """One space of the document: its metadata and its APs' trimmed counts (or
    ``[n_readings, q...]`` log-probabilities)."""
    if encoding == "counts":
        aps = {a: trim(r) for a, r in sorted(fp.counts.items())}
    else:
        names = sorted(fp.counts)
        rows = np.array([fp.counts[a] for a in names]).reshape(len(names), n_bins)
        lp = np.rint(1000 * log_pmf(rows, est)).astype(np.int64) if names else rows
        aps = {}
        for a, r, q in zip(names, rows, lp, strict=True):
            aps[a] = [int(r.sum()), *(int(v) for v in q)]
    return {
        "id": fp.space_id,
        "version": fp.version,
        "n_scans": fp.n_scans,
        "position": list(fp.position) if fp.position is not None else None,
        "pos_sum": [fp.pos_sum[0], fp.pos_sum[1], fp.pos_sum[2]],
        "building": fp.building,
        "floor": fp.floor,
        "aps": aps,
    }


def _check(doc: dict[str, Any]) -> RSSIGrid:
    if doc.get("format") != FORMAT:
        raise ValueError(f"not an {FORMAT} document (format={doc.get('format')!r})")
    if int(doc.get("format_version", -1)) != FORMAT_VERSION:
        raise ValueError(f"unsupported format_version {doc.get('format_version')!r}")
    if doc.get("encoding", "counts") != "counts":
        raise ValueError("only 'counts' documents can be loaded into a FingerprintDB")
    g = doc["grid"]
    return RSSIGrid(int(g["lo"]), int(g["hi"]))


def merge_wire(db: FingerprintDB, doc: dict[str, Any]) -> FingerprintDB:
    """Apply a snapshot or delta document to ``db`` in place (and return it).

    A delta made ``since`` version ``v`` can be applied to a database at any version >= ``v``
    (applying it twice is harmless: each space is replaced wholesale). A gap — a delta from
    a version newer than ``db.version`` — raises ``ValueError``.

    Parameters
    ----------
    db : FingerprintDB
    doc : dict
        A ``counts`` document of :func:`to_wire`.

    Returns
    -------
    FingerprintDB
        ``db`` itself.

    Examples
    --------
    >>> db = FingerprintDB()
    >>> db.add_scans("kitchen", [{"aa": -50}] * 3)
    >>> client, seen = from_wire(to_wire(db)), db.version
    >>> db.add_scans("office", [{"bb": -45}] * 3)
    >>> delta = to_wire(db, since=seen)
    >>> [s["id"] for s in delta["spaces"]], sorted(merge_wire(client, delta).space_ids)
    (['office'], ['kitchen', 'office'])
    """
    grid = _check(doc)
    if grid != db.grid:
        raise ValueError(f"grid mismatch: document {grid}, database {db.grid}")
    since = int(doc.get("since", 0))
    if since > db.version:
        raise ValueError(f"delta since version {since} cannot apply to a database at {db.version}")
    for s in doc["spaces"]:
        fp = SpaceFingerprint(
            space_id=str(s["id"]),
            n_scans=int(s["n_scans"]),
            counts={a: untrim(enc, grid.n_bins) for a, enc in s["aps"].items()},
            version=int(s["version"]),
            position=tuple(s["position"]) if s.get("position") is not None else None,
            building=s.get("building"),
            floor=s.get("floor"),
            pos_sum=tuple(s.get("pos_sum", (0.0, 0.0, 0))),
        )
        db.put_space(fp)
    for sid in doc.get("removed", []):
        db.remove_space(str(sid), version=int(doc["version"]))
    db.version = max(db.version, int(doc["version"]))
    return db


def from_wire(doc: dict[str, Any]) -> FingerprintDB:
    """A new :class:`FingerprintDB` from a full snapshot (``since == 0``) document.

    Parameters
    ----------
    doc : dict
        A ``counts`` snapshot of :func:`to_wire`.

    Returns
    -------
    FingerprintDB

    Examples
    --------
    >>> db = FingerprintDB()
    >>> db.add_scans("kitchen", [{"aa": -50, "bb": -80}] * 5)
    >>> doc = to_wire(db)
    >>> doc["format"], [s["id"] for s in doc["spaces"]]
    ('oil.fingerprints', ['kitchen'])
    >>> from_wire(doc).space("kitchen").n_scans
    5
    """
    grid = _check(doc)
    if int(doc.get("since", 0)) != 0:
        raise ValueError("from_wire needs a full snapshot (since=0); use merge_wire for deltas")
    return merge_wire(FingerprintDB(grid), doc)
