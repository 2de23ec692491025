import itertools

import numpy as np
import pytest

from oil.motion.features import FeatureConfig, extract
from oil.motion.labeller import MotionLabeller, StreamingLabeller
from oil.motion.sensor_log import SensorLog, Stream
from tests.oil.motion.conftest import frame_accuracy


def test_fit_predict_beats_majority_baseline(sim_data, tiny_model):
    _recs, tables, labels = sim_data
    true = np.concatenate(labels[4:])
    pred = np.concatenate([tiny_model.predict_table(t) for t in tables[4:]])
    vals, counts = np.unique(np.concatenate(labels[:4]), return_counts=True)
    majority = vals[np.argmax(counts)]
    base = frame_accuracy(true, np.full(len(true), majority, dtype=object))
    acc = frame_accuracy(true, pred)
    assert acc > base + 0.25, (acc, base)
    assert acc > 0.75


def test_predict_from_log_matches_table(sim_data, tiny_model):
    recs, tables, _ = sim_data
    np.testing.assert_array_equal(
        tiny_model.predict(recs[4].log), tiny_model.predict_table(tables[4])
    )


def test_save_load_identical(tmp_path, sim_data, tiny_model):
    recs, _tables, _ = sim_data
    p = tmp_path / "model.zip"
    tiny_model.save(p)
    back = MotionLabeller.load(p)
    assert back.classes_ == tiny_model.classes_
    assert back.get_params() == tiny_model.get_params()
    for r in recs[4:]:
        np.testing.assert_array_equal(back.predict(r.log), tiny_model.predict(r.log))


def test_load_rejects_other_files(tmp_path):
    p = tmp_path / "x.zip"
    p.write_bytes(b"not a zip")
    with pytest.raises(ValueError, match="not an OIL motion model"):
        MotionLabeller.load(p)


def test_unfitted_and_bad_input(sim_data):
    recs, tables, labels = sim_data
    with pytest.raises(RuntimeError, match="not fitted"):
        MotionLabeller().predict(recs[0].log)
    with pytest.raises(ValueError, match="frames"):
        MotionLabeller().fit([recs[0].log], [labels[0][:-3]], [tables[0]])


def test_marginals_are_distributions(sim_data, tiny_model):
    recs, _, _ = sim_data
    short = recs[5].log.slice(0, 20)
    classes, m = tiny_model.predict_marginals(short)
    assert m.shape[1] == len(classes)
    np.testing.assert_allclose(m.sum(axis=1), 1.0, atol=1e-6)


def _chunks(log: SensorLog, seconds: float):
    t0, t1 = log.t0, log.t1
    edges = np.arange(t0, t1 + seconds, seconds)
    for a, b in itertools.pairwise(edges):
        parts = {}
        for name in ("acc", "gyro", "mag", "pressure"):
            s = getattr(log, name)
            if s is None:
                continue
            m = (s.t >= a) & (s.t < b)
            if m.any():
                parts[name] = Stream(s.t[m], s.values[m])
        if "acc" in parts:
            yield SensorLog(
                parts["acc"], parts.get("gyro"), parts.get("mag"), parts.get("pressure")
            )


def _stream(model, log, lag, chunk_s=2.0):
    s = StreamingLabeller(model, lag=lag)
    got: dict[int, str] = {}
    delay: dict[int, float] = {}
    for chunk in _chunks(log, chunk_s):
        for j, lab in s.push(chunk):
            assert j not in got  # labels are never revised
            got[j] = lab
            delay[j] = chunk.t1 - (log.t0 + (j + 1) * model._cfg.frame_s)
    for j, lab in s.flush():
        got[j] = lab
    return s, got, delay


def test_streaming_equals_batch_up_to_the_lag(sim_data):
    recs, _tables, labels = sim_data
    # features without log-level references are causal: streaming must reproduce batch
    from oil.motion.features import FeatureConfig

    model = MotionLabeller(max_iterations=25, feature_config=FeatureConfig(log_relative=False))
    model.fit([r.log for r in recs[:2]], list(labels[:2]))
    log = recs[4].log.slice(0, 45).without("mag")
    batch = model.predict(log)
    lag = 6
    s, got, delay = _stream(model, log, lag)
    assert sorted(got) == list(range(len(batch)))
    stream = np.array([got[j] for j in range(len(batch))], dtype=object)
    assert (stream == batch).mean() > 0.97
    # bounded delay: a frame is out once lag + look-ahead frames (+ one chunk) have arrived
    fs = model._cfg.frame_s
    assert max(delay.values()) <= (lag + s._look) * fs + 2.0 + 1e-6


def test_streaming_with_log_relative_features_is_close(sim_data, tiny_model):
    recs, _, _ = sim_data
    log = recs[5].log.slice(0, 45)
    batch = tiny_model.predict(log)
    _, got, _ = _stream(tiny_model, log, 6, chunk_s=3.0)
    stream = np.array([got[j] for j in range(len(batch))], dtype=object)
    assert (stream == batch).mean() > 0.8


def test_transition_context_predicts_public_labels(sim_data, tiny_model):
    recs, tables, labels = sim_data
    m = MotionLabeller(max_iterations=25, transition_context=True)
    m.fit([r.log for r in recs[:4]], labels[:4], tables[:4])
    assert any("|" in c for c in m.crf_labels_)  # sim logs sit down and stand up
    assert not any("|" in c for c in m.classes_)
    pred = m.predict_table(tables[4])
    assert set(pred.tolist()) <= set(m.classes_)
    classes, marg = m.predict_marginals(recs[4].log.slice(0, 20))
    assert classes == m.classes_
    np.testing.assert_allclose(marg.sum(axis=1), 1.0, atol=1e-6)


def test_loads_format_1_models(tmp_path, sim_data):
    import json
    import zipfile

    recs, tables, labels = sim_data
    legacy = FeatureConfig(log_binned=(), rest_change=False)  # the features before /2
    model = MotionLabeller(max_iterations=15, feature_config=legacy)
    model.fit([r.log for r in recs[:4]], labels[:4], [extract(r.log, legacy) for r in recs[:4]])
    p, old = tmp_path / "new.zip", tmp_path / "old.zip"
    model.save(p)
    with zipfile.ZipFile(p) as z:
        meta = json.loads(z.read("params.json"))
        crf = z.read("model.crfsuite")
    meta["format"] = "oil-motion-labeller/1"  # as written before transition_context
    del meta["params"]["transition_context"]
    for k in ("log_binned", "rest_relative", "rest_std", "rest_change", "min_rest_s"):
        del meta["params"]["feature_config"][k]
    with zipfile.ZipFile(old, "w") as z:
        z.writestr("model.crfsuite", crf)
        z.writestr("params.json", json.dumps(meta))
    back = MotionLabeller.load(old)
    assert back.transition_context is False
    assert back._cfg.log_binned == () and back._cfg.rest_change is False
    np.testing.assert_array_equal(back.predict(recs[5].log), model.predict(recs[5].log))
