"""The thin client installs and runs alone: a fresh virtual environment holding only
``pip install oil`` (no extras) imports ``client``, localizes from a cached building with
no network and labels a short sensor log with the CRF labeller — and no server, plotting
or CLI package is importable there, let alone imported."""

from __future__ import annotations

import json
import shutil
import subprocess
import sys
import textwrap
from pathlib import Path

import pytest

from client import OilDevice
from tests.client.conftest import offline_client
from tests.client.test_localize import SIG
from tests.client.test_prefetch import scan
from tests.server import conftest as _server_fixtures
from tests.server.services.test_organic import body

imported = _server_fixtures.imported
post_bind = _server_fixtures.post_bind

REPO = Path(__file__).resolve().parents[2]

#: Packages of the server, the CLI and the evaluations: none may reach a device.
FORBIDDEN = (
    "fastapi",
    "starlette",
    "sqlalchemy",
    "alembic",
    "uvicorn",
    "matplotlib",
    "click",
    "tqdm",
    "ezdxf",
    "psycopg",
    "pydantic",
    "shapely",
)

ON_DEVICE = textwrap.dedent(
    """
    import importlib.util, json, sys

    forbidden = sys.argv[1].split(",")
    importable = [m for m in forbidden if importlib.util.find_spec(m) is not None]

    from client import OilClient, OilDevice
    from oil.motion.labeller import MotionLabeller
    from oil.motion.sensor_log import read_csv

    cache, model, log, here = sys.argv[2:6]
    # Port 9 (discard) on loopback: nothing answers, the device is offline.
    client = OilClient(base_url="http://127.0.0.1:9", token="t", max_retries=0, timeout=1)
    device = OilDevice(client, cache=cache)
    res = device.localize(json.loads(here))
    labeller = MotionLabeller.load(model)
    labels = labeller.predict(read_csv(log)).tolist()
    tracker = device.track("tiny")  # the matcher, from the cached route network
    tracker.add_scan(json.loads(here))
    tracker.add_sensor_log(read_csv(log), labeller)
    tracker.finish()
    rows = tracker.trajectory().rows()
    imported = sorted({m.split(".")[0] for m in sys.modules} & set(forbidden))
    print(json.dumps({
        "importable": importable,
        "imported": imported,
        "space": res.space,
        "probability": res.probability,
        "region": res.region.site if res.region else None,
        "labels": labels,
        "track_rows": len(rows),
        "track_floors": sorted({r[3] for r in rows}),
        "track_states": tracker.n_states,
        "prefix": sys.prefix,
    }))
    """
)


def _client_venv(root: Path) -> Path:
    """A fresh venv (no pip of its own) with the repository installed, no extras; pip
    runs from this interpreter and takes wheels from its cache."""
    subprocess.run([sys.executable, "-m", "venv", "--without-pip", str(root)], check=True)
    py = root / "bin" / "python"
    subprocess.run(
        [sys.executable, "-m", "pip", "--python", str(py), "install", "-q", "--no-compile", "."],
        cwd=REPO,
        check=True,
    )
    return py


@pytest.mark.slow
@pytest.mark.parametrize("db_backend", ["sqlite"])  # the device side knows no back end
def test_client_alone_localizes_offline_and_labels_motion(
    imported, post_bind, oil_client, user_token, tmp_path
):
    from oil.motion.features import FeatureConfig, extract, labels_at
    from oil.motion.labeller import MotionLabeller
    from oil.motion.sensor_log import write_csv
    from oil.sim.imu import simulate_many

    # A cached building, made online through the real app.
    for sp, aps in SIG.items():
        post_bind(body(sp, aps))
    device = OilDevice(oil_client(user_token), cache=tmp_path / "cache")
    device.fingerprints("tiny")
    device.coverage("tiny", "1")
    device.routes("tiny")
    here = scan({1: -47.0, 2: -71.0, 3: -84.0})
    expected = device.localize(here)
    device.close()
    # A tiny trained labeller and a short log (20 s of simulated walking).
    recs = simulate_many(3, seed=3, duration_s=40.0)
    cfg = FeatureConfig()
    tables = [extract(r.log, cfg) for r in recs[:2]]
    labels = [
        labels_at(r.sample_t, r.sample_labels, t.frame_t)
        for r, t in zip(recs[:2], tables, strict=True)
    ]
    model = MotionLabeller(max_iterations=20).fit([r.log for r in recs[:2]], labels, tables)
    model.save(tmp_path / "labeller.zip")
    short = recs[2].log.slice(recs[2].log.t0, recs[2].log.t0 + 20.0)
    write_csv(short, tmp_path / "walk.csv")
    expected_labels = model.predict(short).tolist()
    device = OilDevice(offline_client(user_token), cache=tmp_path / "cache")
    tracker = device.track("tiny")
    tracker.add_scan(here)
    tracker.add_sensor_log(short, model)
    tracker.finish()
    expected_rows = tracker.trajectory().rows()
    device.close()

    venv = tmp_path / "device-venv"
    py = _client_venv(venv)
    out = subprocess.run(
        [
            str(py),
            "-c",
            ON_DEVICE,
            ",".join(FORBIDDEN),
            str(tmp_path / "cache"),
            str(tmp_path / "labeller.zip"),
            str(tmp_path / "walk.csv"),
            json.dumps(here),
        ],
        capture_output=True,
        text=True,
        cwd=tmp_path,  # not the repository: only the installed packages are importable
        check=False,
    )
    assert out.returncode == 0, out.stderr
    got = json.loads(out.stdout)
    shutil.rmtree(venv)
    assert Path(got["prefix"]) == venv
    assert got["importable"] == [] and got["imported"] == []
    assert (got["space"], got["region"]) == ("1-A", "1-A") == (expected.space, "1-A")
    assert got["probability"] == pytest.approx(expected.probability, rel=1e-12)
    assert len(got["labels"]) == len(expected_labels) > 30
    assert got["labels"] == expected_labels
    # The walk tracked on the device: the same state graph, the same trajectory shape.
    assert got["track_states"] == tracker.n_states > 0
    assert got["track_rows"] == len(expected_rows) > 30
    assert got["track_floors"] == sorted({r[3] for r in expected_rows})


def test_importing_client_loads_no_heavy_or_server_module():
    """``import client`` is stdlib only: httpx, numpy, scipy and oil's science load with
    the first client, fit or localize (a cold import fit for a phone)."""
    code = "import sys, client; print(' '.join(sorted({m.split('.')[0] for m in sys.modules})))"
    out = subprocess.run(
        [sys.executable, "-c", code], capture_output=True, text=True, cwd=REPO, check=True
    )
    loaded = set(out.stdout.split())
    assert "client" in loaded
    assert loaded & {*FORBIDDEN, "httpx", "numpy", "scipy", "oil", "server", "cli"} == set()
