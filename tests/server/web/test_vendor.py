"""The vendored front-end files are exactly what ``make vendor`` copied from npm: every file
in the manifest has its checksum, every vendored file is in the manifest, and the versions
are the exact ones of package.json and package-lock.json (so CI needs no npm)."""

from __future__ import annotations

import hashlib
import json
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[3]
MANIFEST = ROOT / "server/web/vendor.sha256"
VENDOR_DIRS = (ROOT / "server/web/static/vendor", ROOT / "tests/browser/vendor")


def _manifest() -> dict[str, str]:
    entries = {}
    for line in MANIFEST.read_text().splitlines():
        digest, path = line.split(maxsplit=1)
        entries[path.strip()] = digest
    return entries


def test_manifest_lists_licences_and_the_three_packages():
    paths = set(_manifest())
    for need in (
        "server/web/static/vendor/leaflet/leaflet.js",
        "server/web/static/vendor/leaflet/leaflet.css",
        "server/web/static/vendor/leaflet/LICENSE",
        "server/web/static/vendor/swagger-ui/swagger-ui-bundle.js",
        "server/web/static/vendor/swagger-ui/swagger-ui.css",
        "server/web/static/vendor/swagger-ui/LICENSE",
        "tests/browser/vendor/axe-core/axe.min.js",
        "tests/browser/vendor/axe-core/LICENSE",
    ):
        assert need in paths


@pytest.mark.parametrize("path", sorted(_manifest()))
def test_vendored_file_has_its_checksum(path):
    data = (ROOT / path).read_bytes()
    assert hashlib.sha256(data).hexdigest() == _manifest()[path]


def test_every_vendored_file_is_in_the_manifest():
    on_disk = {str(p.relative_to(ROOT)) for d in VENDOR_DIRS for p in d.rglob("*") if p.is_file()}
    assert on_disk == set(_manifest())


def test_versions_are_exact_and_locked():
    pkg = json.loads((ROOT / "package.json").read_text())
    deps = pkg["dependencies"]
    lock = json.loads((ROOT / "package-lock.json").read_text())["packages"]
    assert set(deps) == {"leaflet", "axe-core", "swagger-ui-dist"}
    for name, version in {**deps, **pkg.get("devDependencies", {})}.items():
        assert version[0].isdigit(), f"{name} must be pinned exactly, not {version!r}"
        assert lock[f"node_modules/{name}"]["version"] == version


def test_vendored_leaflet_is_the_pinned_version():
    version = json.loads((ROOT / "package.json").read_text())["dependencies"]["leaflet"]
    js = (ROOT / "server/web/static/vendor/leaflet/leaflet.js").read_text()
    assert f'version="{version}"' in js
    assert version.startswith("1.9.")
