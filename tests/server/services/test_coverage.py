"""Voronoi cells as rows: a change writes only the spaces whose cell changed, and what is
read back is what was written."""

from __future__ import annotations

from sqlalchemy import select

from oil.organic.voronoi import VoronoiFloor
from server.models import FloorRow
from server.services import coverage as cov


def _changed(old: dict, new: dict) -> set[str]:
    """Spaces that appear, disappear, or change site or bound flag from ``old`` to ``new``."""
    o, n = old.get("site") or {}, new.get("site") or {}
    ob, nb = set(old.get("bound") or ()), set(new.get("bound") or ())
    return {s for s in o.keys() | n.keys() if s not in o or s not in n or o[s] != n[s]} | (
        (ob ^ nb) & o.keys() & n.keys()
    )


def test_write_cells_writes_only_what_changed(imported, app):
    with app.state.sessionmaker() as s:
        fl = s.scalar(select(FloorRow).where(FloorRow.name == "1"))
        sp = cov.floor_spaces(s, floor_id=fl.id)
        assert len(sp.names) >= 3
        first, second = sp.names[0], sp.names[-1]
        stored = cov.read_cells(s, floor_id=fl.id)
        written = []
        for bound in ([first], [first, second], [second], []):
            new = VoronoiFloor.from_bound(sp.xy, sp.names, bound).to_state()
            n = cov.write_cells(s, floor_id=fl.id, old=stored, new=new)
            assert n == len(_changed(stored, new))
            assert cov.read_cells(s, floor_id=fl.id) == new
            written.append(n)
            stored = new
        # binding a second space moves only the spaces nearer to it (here: not all)
        assert 0 < written[1] < len(sp.names)
        # a space gone from the plan loses its row; one that is new gets one
        gone = dict(stored, site={k: v for k, v in stored["site"].items() if k != first})
        assert cov.write_cells(s, floor_id=fl.id, old=stored, new=gone) == 1
        assert first not in cov.read_cells(s, floor_id=fl.id)["site"]
        assert cov.write_cells(s, floor_id=fl.id, old=gone, new=stored) == 1
        assert cov.read_cells(s, floor_id=fl.id) == stored
        assert cov.write_cells(s, floor_id=fl.id, old=stored, new=stored) == 0
        s.rollback()


def test_no_rows_read_as_no_diagram(imported, app):
    with app.state.sessionmaker() as s:
        fl = s.scalar(select(FloorRow).where(FloorRow.name == "1"))
        cov.write_cells(s, floor_id=fl.id, old=cov.read_cells(s, floor_id=fl.id), new={})
        assert cov.read_cells(s, floor_id=fl.id) == {}
        s.rollback()
