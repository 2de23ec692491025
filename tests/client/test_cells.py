"""Cell fingerprints on the device: a survey walk uploaded with the SDK, the floor's cell
fingerprints downloaded, cached by version (304 revalidation) and used offline."""

from __future__ import annotations

import uuid
from datetime import timedelta

import numpy as np

from client import CellFingerprintSet, OilDevice, Reading, Scan
from oil.matching.emission import EmissionParams
from oil.matching.wifi import DEFAULT_BETA, CellWiFiModel
from server.models import ScanRow
from server.survey_models import SurveyRow
from tests.client.conftest import offline_client
from tests.server import conftest as _server_fixtures
from tests.server.api.routes.test_surveys import (
    WAY_T,
    WAY_XY,
    built,
    in_process,
    in_process_emission,
    walk_scans,
)

BSSIDS = ("aa:bb:cc:00:00:01", "aa:bb:cc:00:00:02")

imported = _server_fixtures.imported


def submit(client, seed: int):
    t0 = _server_fixtures.T0 + timedelta(minutes=seed)
    scans = [
        Scan(
            t0 + timedelta(seconds=h),
            tuple(Reading(b, float(r)) for b, r in zip(bs, rs, strict=True)),
        )
        for bs, rs, h in walk_scans(seed)
    ]
    way = [
        (t0 + timedelta(seconds=float(t)), float(x), float(y))
        for t, (x, y) in zip(WAY_T, WAY_XY, strict=True)
    ]
    return client.submit_survey("tiny", "1", way, scans, ages=[None] * len(scans))


def test_device_caches_cell_fingerprints_and_uses_them_offline(
    imported, app, oil_client, user_token, tmp_path, tiny_building
):
    client = oil_client(user_token)
    assert submit(client, 1).placed_scans == 12
    sid = uuid.uuid4()
    first, again = (submit_with_id(client, 2, sid) for _ in range(2))
    assert not first.replayed and again.replayed and again.id == sid
    assert first.floor_surveys == again.floor_surveys == 2
    assert submit(client, 3).floor_surveys == 3
    assert client.survey(sid).floor_surveys == 3  # the floor's count now
    built(app)
    dev = OilDevice(client, cache=tmp_path)
    cs = dev.cell_fingerprints("tiny", "1")
    assert cs.doc["wire"] == 2  # the SDK asks for the compact form
    assert isinstance(cs, CellFingerprintSet) and cs.grid["spacing"] == 1.5
    ref = in_process(tiny_building, (1, 2, 3))
    np.testing.assert_allclose(cs.fingerprints.mu, ref.mu, atol=0.1 + 1e-4)
    entry = dev.cache.get("cells", "tiny", "1")
    assert entry is not None and entry.version == cs.version and entry.etag
    assert dev.cell_fingerprints("tiny", "1").version == cs.version  # a 304
    off = OilDevice(offline_client(user_token), cache=tmp_path)
    model = off.cell_wifi_model("tiny", "1")
    assert model is off.cell_wifi_model("tiny", "1")  # held while the version holds
    xy = model.positions(
        model.sq_distance(
            model.batch([(("aa:bb:cc:00:00:01", "aa:bb:cc:00:00:02"), np.array([-43.0, -73.0]))])
        )
    )
    assert xy[0, 0] < 4.0  # heard at the west end
    # the served emission: the parameters fitted in process on the same walks
    fitted = in_process_emission(tiny_building, (1, 2, 3))
    assert cs.emission == fitted and fitted.fitted == "held_out"
    assert (model.beta, model.eps, model.kappa, model.alpha) == (
        fitted.beta, fitted.eps, fitted.kappa, fitted.alpha
    )  # fmt: skip
    scans = [(BSSIDS, np.array([-40.0 - 3 * x, -76.0 + 3 * x])) for x in (1.0, 6.0, 11.0)]
    ours = model.log_emission(model.batch(scans))
    same = CellWiFiModel(cs.fingerprints, fitted.beta, fitted.eps, kappa=fitted.kappa,
                         alpha=fitted.alpha)  # fmt: skip
    np.testing.assert_array_equal(ours, same.log_emission(same.batch(scans)))
    ref_model = fitted.model(ref)  # the in-process fingerprints (form 2 rounds the means:
    # within 0.25 of the log-emission here, where beta D spans ~14)
    np.testing.assert_allclose(ours, ref_model.log_emission(ref_model.batch(scans)), atol=0.25)


def test_document_without_emission_means_the_defaults(
    imported, app, oil_client, user_token, tmp_path
):
    client = oil_client(user_token)
    for seed in (1, 2):
        submit(client, seed)
    built(app)
    doc = OilDevice(client, cache=tmp_path).cell_fingerprints("tiny", "1").to_json()
    assert doc["emission"]["fitted"] == "held_out"
    old = CellFingerprintSet.from_json({k: v for k, v in doc.items() if k != "emission"})
    assert old.emission == EmissionParams() and old.n_cells == len(doc["xy"])
    m = old.wifi_model()
    assert (m.beta, m.eps, m.kappa, m.alpha) == (DEFAULT_BETA, 1e-4, 0.0, 0.0)
    assert old.wifi_model(eps=1e-3, kappa=0.1).kappa == 0.1


def submit_with_id(client, seed: int, sid: uuid.UUID):
    t0 = _server_fixtures.T0 + timedelta(minutes=seed)
    scans = [
        Scan(
            t0 + timedelta(seconds=h),
            tuple(Reading(b, float(r)) for b, r in zip(bs, rs, strict=True)),
            id=uuid.uuid5(sid, str(i)),
        )
        for i, (bs, rs, h) in enumerate(walk_scans(seed))
    ]
    way = [
        (t0 + timedelta(seconds=float(t)), float(x), float(y))
        for t, (x, y) in zip(WAY_T, WAY_XY, strict=True)
    ]
    return client.submit_survey("tiny", "1", way, scans, survey_id=sid)


def test_tracker_takes_cell_factors(imported, app, oil_client, user_token, tmp_path):
    client = oil_client(user_token)
    for seed in (1, 2, 3):
        submit(client, seed)
    built(app)
    dev = OilDevice(client, cache=tmp_path)
    tr = dev.track("tiny", cells={"1": dev.cell_wifi_model("tiny", "1", beta=0.01)})
    scan = {"aa:bb:cc:00:00:01": -73.0, "aa:bb:cc:00:00:02": -43.0}  # the east end
    f = tr.cell_log_factor(scan)
    assert f is not None and f.shape == (tr.n_states,)
    g = tr.graph
    xy, on1 = g.node_xy[g.dst_node], g.floor.astype(str) == "1"
    east, west = on1 & (xy[:, 0] > 9.0), on1 & (xy[:, 0] < 3.0)
    assert east.any() and west.any() and f[east].max() > f[west].max()
    assert np.all(f[~on1] == np.log(tr.wifi_floor))  # floor 2 has no cells: the floor
    tr.add_scan(scan)  # held for the next motions, from the cells
    assert tr._pending is not None and np.array_equal(tr._pending, f)
    served = dev.cell_wifi_model("tiny", "1")  # what track(cells=...) takes by default
    assert served.beta == dev.cell_fingerprints("tiny", "1").emission.beta != 0.01


def survey_args(seed: int) -> tuple:
    t0 = _server_fixtures.T0 + timedelta(minutes=seed)
    scans = [
        Scan(
            t0 + timedelta(seconds=h),
            tuple(Reading(b, float(r)) for b, r in zip(bs, rs, strict=True)),
        )
        for bs, rs, h in walk_scans(seed)
    ]
    way = [
        (t0 + timedelta(seconds=float(t)), float(x), float(y))
        for t, (x, y) in zip(WAY_T, WAY_XY, strict=True)
    ]
    return "tiny", "1", way, scans


def test_survey_through_the_outbox_survives_a_restart_and_a_lost_response(
    imported, app, app_client, user_token, tmp_path
):
    from client import OilClient
    from tests.client.test_outbox import Switch, _count

    net = Switch(app_client._transport)

    def device() -> OilDevice:
        c = OilClient(
            base_url="http://testserver", token=user_token, transport=net, retry_horizon=0
        )
        return OilDevice(c, cache=tmp_path)

    net.up = False
    dev = device()
    queued = dev.submit_survey(*survey_args(1))
    assert queued.state == "queued" and queued.kind == "survey" and len(queued.scan_ids) == 12
    dev.close()  # killed offline: the survey waits on disk, ids and all
    assert _count(app, SurveyRow) == 0
    net.up, net.lose = True, 1
    dev = device()
    (lost,) = dev.flush()  # the server commits, the answer is lost: still queued
    assert lost.state == "queued" and lost.id == queued.id and "reset" in (lost.error or "")
    assert _count(app, SurveyRow) == 1
    (sent,) = dev.flush()
    assert sent.state == "delivered" and sent.survey is not None and sent.survey.replayed
    assert sent.survey.id == queued.id and sent.survey.floor_surveys == 1
    assert dev.pending() == [] and _count(app, SurveyRow) == 1 and _count(app, ScanRow) == 12
    # a survey refused for good (its scans already surveyed) is kept aside, the rest flows
    again = dev.submit_survey(*survey_args(1)[:3], sent_scans(app))
    assert again.state == "failed" and again.error
    assert dev.submit_survey(*survey_args(2)).state == "delivered"
    assert [d.state for d in dev.pending()] == ["failed"] and _count(app, SurveyRow) == 2
    dev.close()


def sent_scans(app) -> list[Scan]:
    """The stored scans again, with their ids (a second survey over them is refused)."""
    from sqlalchemy import select

    with app.state.sessionmaker() as s:
        rows = s.execute(select(ScanRow.client_uuid, ScanRow.timestamp)).all()
    return [Scan(t, (Reading("aa:bb:cc:00:00:01", -50.0),), id=u) for u, t in rows]


def test_served_ap_noise_weights_reach_the_device_model():
    doc = {"kind": "cell_fingerprints", "floor": "F1", "version": 1, "bandwidth": 1.5,
           "ap_ids": ["aa", "bb"], "xy": [[0, 0], [9, 0]], "weight": [1, 1],
           "indptr": [0, 2, 4], "indices": [0, 1, 0, 1], "mu_dB10": [600, 100, 100, 600],
           "emission": {"beta": 0.02, "eps": 0.001, "kappa": 0.0, "alpha": 0.0,
                        "fitted": "held_out", "walks": 4,
                        "ap_noise": {"ap_ids": ["bb"], "weight": [0.0]}}}  # fmt: skip
    m = CellFingerprintSet.from_json(doc).wifi_model()
    assert m.ap_weight_ is not None and m.ap_weight_.tolist() == [1.0, 0.0]
    # bb left out: aa heard halfway between the cells' means (60, 10) cannot tell them apart
    le = m.log_emission(m.batch([(["aa", "bb"], np.array([-65.0, -40.0]))]))
    assert le[0, 0] == le[0, 1]
    del doc["emission"]["ap_noise"]
    assert CellFingerprintSet.from_json(doc).wifi_model().noise is None
