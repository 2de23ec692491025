"""Zipped mall folders through the admin import: the three layouts, and the archives that
are refused with a problem naming the member (traversal, absolute paths, bombs, limits)."""

from __future__ import annotations

import io
import json
import zipfile

import pytest

from server.errors import InvalidInput, TooLarge
from server.services.mall_zip import ZipLimits, read_mall_zip
from tests.oil.floorplan.test_mall import mall_doc

URL = "/v1/admin/buildings/mall/floorplan"
INFO = json.dumps({"map_info": {"width": 100.0, "height": 100.0}}).encode()


def _zip(members: dict[str, bytes], *, compression: int = zipfile.ZIP_DEFLATED) -> bytes:
    buf = io.BytesIO()
    with zipfile.ZipFile(buf, "w", compression=compression) as zf:
        for name, data in members.items():
            zf.writestr(name, data)
    return buf.getvalue()


def _floor_doc(name: str) -> bytes:
    doc = mall_doc()
    doc["features"][0]["properties"]["name"] = name
    return json.dumps(doc).encode()


def _post(app_client, auth, token, body: bytes, **params):
    headers = {**auth(token), "Content-Type": "application/zip"}
    return app_client.post(URL, content=body, headers=headers, params=params)


@pytest.mark.parametrize(
    ("members", "floors"),
    [
        (
            {"F1/geojson_map.json": "F1", "F1/floor_info.json": None, "B1/geojson_map.json": "B1"},
            ["B1", "F1"],
        ),
        ({"site1/F2/geojson_map.json": "F2", "site1/F2/floor_image.png": None}, ["F2"]),
        ({"geojson_map.json": "F1", "floor_info.json": None, "__MACOSX/x": None}, ["F1"]),
    ],
)
def test_zipped_mall_layouts_import(imported, app_client, auth, admin_token, members, floors):
    body = _zip(
        {
            k: (_floor_doc(v) if v else INFO if k.endswith("floor_info.json") else b"\x89PNG")
            for k, v in members.items()
        }
    )
    r = _post(app_client, auth, admin_token, body)
    assert r.status_code == 200, r.text
    out = r.json()
    assert out["format"] == "mall" and out["floors"] == len(floors) and out["spaces"] > 5
    got = app_client.get("/v1/buildings/mall/floors", headers=auth(admin_token)).json()
    assert sorted(f["name"] for f in got) == floors  # B1 < F1: levels -1, 1
    dry = _post(app_client, auth, admin_token, body, dry_run="true")
    assert dry.status_code == 200 and dry.json()["dry_run"] is True


@pytest.mark.parametrize(
    ("name", "code"),
    [
        ("../F1/geojson_map.json", "unsafe-zip-path"),
        ("F1/../../geojson_map.json", "unsafe-zip-path"),
        ("/etc/F1/geojson_map.json", "unsafe-zip-path"),
        ("C:/F1/geojson_map.json", "unsafe-zip-path"),
        ("F1\\geojson_map.json", "unsafe-zip-path"),
        ("a\x01b/geojson_map.json", "invalid-name"),
    ],
)
def test_unsafe_member_names_are_refused(name, code) -> None:
    with pytest.raises(InvalidInput) as exc:
        read_mall_zip(_zip({name: _floor_doc("F1")}))
    assert (exc.value.code, exc.value.field, exc.value.extra["member"]) == (code, "body", name)


def test_an_unsafe_member_is_a_problem_naming_it(imported, app_client, auth, admin_token):
    name = "F1/../../etc/geojson_map.json"
    r = _post(app_client, auth, admin_token, _zip({name: _floor_doc("F1")}))
    assert r.status_code == 422, r.text
    assert r.headers["content-type"].startswith("application/problem+json")
    p = r.json()
    assert (p["type"], p["field"], p["member"]) == ("urn:oil:problem:unsafe-zip-path", "body", name)


def test_zip_bombs_and_oversize_members_are_413(imported, app_client, auth, admin_token):
    bomb = _zip({"F1/geojson_map.json": b" " * (20 * 1024 * 1024)})  # 20 MiB of spaces
    assert len(bomb) < 100_000
    r = _post(app_client, auth, admin_token, bomb)
    assert r.status_code == 413, r.text
    p = r.json()
    assert p["type"] == "urn:oil:problem:zip-too-large"
    assert (p["field"], p["member"]) == ("body", "F1/geojson_map.json")
    # the ratio alone: a small member inflating 1,000 times
    with pytest.raises(TooLarge, match="zip bomb"):
        read_mall_zip(_zip({"F1/geojson_map.json": b"0" * 1_000_000}))
    # the sum over members, on the bytes inflated
    two = _zip({"F1/geojson_map.json": b"1" * 600, "F2/geojson_map.json": b"2" * 600})
    with pytest.raises(TooLarge) as exc:
        read_mall_zip(two, limits=ZipLimits(max_member_bytes=1000, max_total_bytes=1000))
    assert exc.value.extra["member"] == "F2/geojson_map.json"
    many = _zip({f"F{i}/geojson_map.json": b"{}" for i in range(5)})
    with pytest.raises(TooLarge, match="more than 3 floors"):
        read_mall_zip(many, limits=ZipLimits(max_floors=3))


def test_bad_archives_are_422(imported, app_client, auth, admin_token):
    cases = {
        b"PK\x03\x04 not really a zip": "invalid-zip",
        _zip({"readme.txt": b"hello"}): "invalid-zip",  # no geojson_map.json
        _zip({"F1/geojson_map.json": b"{not json"}): None,  # the mall parser's problem
    }
    for body, code in cases.items():
        r = _post(app_client, auth, admin_token, body)
        assert r.status_code == 422, r.text
        assert code is None or r.json()["type"] == f"urn:oil:problem:{code}"
    r = _post(app_client, auth, admin_token, _zip({"F1/geojson_map.json": b"{}"}), format="geojson")
    assert r.status_code == 422 and r.json()["field"] == "query.format"
    twice = io.BytesIO()
    with zipfile.ZipFile(twice, "w") as zf:
        zf.writestr("F1/geojson_map.json", _floor_doc("F1"))
        with pytest.warns(UserWarning, match="Duplicate name"):
            zf.writestr("F1/geojson_map.json", _floor_doc("F1"))
    with pytest.raises(InvalidInput, match="twice"):
        read_mall_zip(twice.getvalue())


def test_encrypted_members_are_refused() -> None:
    raw = bytearray(_zip({"F1/geojson_map.json": b"{}"}, compression=zipfile.ZIP_STORED))
    for sig, at in ((b"PK\x03\x04", 6), (b"PK\x01\x02", 8)):  # local and central headers
        i = raw.index(sig) + at
        raw[i] |= 0x1  # the "encrypted" flag (checked before any read)
    with pytest.raises(InvalidInput, match="encrypted"):
        read_mall_zip(bytes(raw))
