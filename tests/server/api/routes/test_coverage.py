"""GET /v1/buildings/{b}/floors/{f}/coverage: discrete Voronoi cells, n(b), r(b) (Eq. 3.1)."""

from __future__ import annotations

import math


def _cov(app_client, auth, token, floor="1", etag=None):
    headers = auth(token)
    if etag:
        headers["If-None-Match"] = etag
    return app_client.get(f"/v1/buildings/tiny/floors/{floor}/coverage", headers=headers)


def test_empty_floor_has_no_sites(imported, app_client, auth, user_token):
    r = _cov(app_client, auth, user_token)
    assert r.status_code == 200, r.text
    doc = r.json()
    assert doc["bound"] == 0 and doc["cells"] == [] and doc["coverage"] == 0.0
    assert doc["unassigned"] == ["1-A", "1-B", "1-C", "1-CORR", "1-STAIR"]
    # The inaccessible space takes no part.
    assert _cov(app_client, auth, user_token, floor="2").json()["spaces"] == 2


def test_cells_follow_binds_hand_checked(
    imported, post_bind, make_bind, app_client, auth, user_token
):
    v0 = _cov(app_client, auth, user_token).json()["version"]
    assert post_bind(make_bind("1-A")).status_code == 201
    doc = _cov(app_client, auth, user_token).json()
    assert doc["version"] > v0 and doc["bound"] == 1 and doc["coverage"] == 0.2
    (cell,) = doc["cells"]
    assert cell["site"] == "1-A" and cell["n"] == 4
    assert cell["unbound"] == ["1-B", "1-CORR", "1-C", "1-STAIR"]  # nearest first
    assert math.isclose(cell["r"], math.hypot(11, 3), abs_tol=1e-3)  # 1-STAIR at (13, 5)

    assert post_bind(make_bind("1-C")).status_code == 201
    doc = _cov(app_client, auth, user_token).json()
    cells = {c["site"]: c for c in doc["cells"]}
    # 1-B (6,2) and 1-CORR (6,5) are equidistant from 1-A and 1-C: the first name wins.
    assert cells["1-A"]["unbound"] == ["1-B", "1-CORR"] and cells["1-A"]["r"] == 5.0
    assert cells["1-C"]["unbound"] == ["1-STAIR"]
    assert math.isclose(cells["1-C"]["r"], math.hypot(3, 3), abs_tol=1e-3)
    assert doc["site_of"]["1-A"] == "1-A" and doc["site_of"]["1-STAIR"] == "1-C"


def test_etag_and_version(imported, post_bind, make_bind, app_client, auth, user_token):
    r = _cov(app_client, auth, user_token)
    etag = r.headers["ETag"]
    assert _cov(app_client, auth, user_token, etag=etag).status_code == 304
    post_bind(make_bind("2-HALL"))  # another floor: floor 1's diagram is unchanged
    assert _cov(app_client, auth, user_token, etag=etag).status_code == 304
    post_bind(make_bind("1-B"))
    r2 = _cov(app_client, auth, user_token, etag=etag)
    assert r2.status_code == 200 and r2.json()["version"] > r.json()["version"]
    # A second bind to an already bound space does not change the diagram.
    etag2 = r2.headers["ETag"]
    post_bind(make_bind("1-B"))
    assert _cov(app_client, auth, user_token, etag=etag2).status_code == 304


def test_unknown_floor(imported, app_client, auth, user_token):
    r = _cov(app_client, auth, user_token, floor="9")
    assert r.status_code == 404 and r.json()["field"] == "path.floor"
