"""Model files with metadata: round trips for torch and scikit-learn models, refusal of mismatches."""

import hashlib
import json

import numpy as np
import pytest
import torch
from sklearn.pipeline import make_pipeline
from sklearn.preprocessing import StandardScaler
from sklearn.svm import SVC

from rail_detect.degree_classes import DEGREE_CLASSES
from rail_detect.degree_input import DEGREE_CHANNELS
from rail_detect.model_store import (FORMAT_VERSION, ModelFileError, ModelMetadata, degree_model_metadata,
                                     load_sklearn_model,
                                     load_torch_model, manifest_hash, read_metadata, save_sklearn_model,
                                     save_torch_model, sidecar_path)
from rail_detect.resnet1d import MultiWheelsetResNet1d
from rail_detect.sequence_baselines import RecurrentBaseline


def _meta(kind="stage2_degree/corrugation", shape=(4, 5, 256), names=DEGREE_CHANNELS, **kw):
    return ModelMetadata(
        model_kind=kind, class_definitions=DEGREE_CLASSES["corrugation"].to_dict(), feature_names=list(names),
        input_shape=list(shape), sampling_rate_hz=10_000.0, span_length_m=20.0, vehicle_type="CRH3",
        training_manifest_sha256=manifest_hash({"runs": ["a", "b"]}),
        metrics={"val_accuracy": np.float64(0.97), "confusion": np.eye(2, dtype=int)}, **kw)


@pytest.fixture()
def torch_file(tmp_path):
    torch.manual_seed(0)
    model = MultiWheelsetResNet1d(7, width=4, layers=(1, 1, 1, 1), fc_dims=(16, 8)).eval()
    model.set_input_scale([0.1, 2.0, 2.0, 3.0, 3.0])
    path = save_torch_model(tmp_path / "corr.pt", model, _meta())
    return path, model


def test_torch_round_trip_restores_outputs_and_metadata(torch_file):
    path, model = torch_file
    loaded, meta = load_torch_model(path, expected_kind="stage2_degree/corrugation",
                                    expected_input_shape=(4, 5, 256), expected_feature_names=DEGREE_CHANNELS,
                                    expected_sampling_rate_hz=10_000.0)
    x = torch.randn(3, 4, 5, 256)
    torch.testing.assert_close(loaded(x), model(x), rtol=0, atol=0)
    torch.testing.assert_close(loaded.input_scale, model.input_scale)
    assert meta.vehicle_type == "CRH3" and meta.span_length_m == 20.0
    assert meta.metrics["val_accuracy"] == pytest.approx(0.97) and meta.metrics["confusion"] == [[1, 0], [0, 1]]
    assert meta.architecture["name"] == "MultiWheelsetResNet1d"
    assert meta.class_definitions["values"][-1] == pytest.approx(0.10)
    assert meta.format_version == FORMAT_VERSION and "torch" in meta.library_versions
    assert meta.trained_at.endswith("+00:00") and "T" in meta.trained_at
    assert read_metadata(path) == meta
    # the file holds weights-only-safe content
    raw = torch.load(path, weights_only=True)
    assert raw["format"] == "railmon-model" and isinstance(raw["metadata"], str)


def test_baseline_architectures_round_trip(tmp_path):
    m = RecurrentBaseline(15, cell="rnn", hidden=8, num_layers=2, frame=8).eval()
    p = save_torch_model(tmp_path / "rnn.pt", m, _meta(kind="stage2_baseline/rnn"))
    loaded, _ = load_torch_model(p)
    x = torch.randn(2, 4, 5, 64)
    torch.testing.assert_close(loaded(x), m(x))


@pytest.mark.parametrize("kwargs, message", [
    (dict(expected_kind="stage2_degree/ca_void"), "model_kind is 'stage2_degree/corrugation', expected"),
    (dict(expected_input_shape=(4, 5, 2048)), r"input_shape is \[4, 5, 256\], expected \[4, 5, 2048\]"),
    (dict(expected_feature_names=["a", "b"]), "feature_names"),
    (dict(expected_sampling_rate_hz=5000.0), "sampling_rate_hz is 10000.0, expected 5000.0"),
])
def test_torch_load_refuses_a_model_that_does_not_fit(torch_file, kwargs, message):
    with pytest.raises(ModelFileError, match=message):
        load_torch_model(torch_file[0], **kwargs)


def test_torch_load_refuses_missing_foreign_and_incompatible_files(torch_file, tmp_path):
    path, _ = torch_file
    with pytest.raises(ModelFileError, match="does not exist"):
        load_torch_model(tmp_path / "nope.pt")
    torch.save({"state_dict": {}}, tmp_path / "foreign.pt")
    with pytest.raises(ModelFileError, match="no 'railmon-model' marker"):
        load_torch_model(tmp_path / "foreign.pt")
    (tmp_path / "garbage.pt").write_bytes(b"not a torch file")
    with pytest.raises(ModelFileError, match="is not a railmon torch model file"):
        load_torch_model(tmp_path / "garbage.pt")

    raw = torch.load(path, weights_only=True)
    future = dict(raw, format_version=FORMAT_VERSION + 1)
    torch.save(future, tmp_path / "future.pt")
    with pytest.raises(ModelFileError, match="format_version 2 is not supported"):
        load_torch_model(tmp_path / "future.pt")

    meta = json.loads(raw["metadata"])
    meta["architecture"]["kwargs"]["width"] = 8  # weights no longer fit
    torch.save(dict(raw, metadata=json.dumps(meta)), tmp_path / "wrong_arch.pt")
    with pytest.raises(ModelFileError, match="weights do not fit architecture MultiWheelsetResNet1d"):
        load_torch_model(tmp_path / "wrong_arch.pt")

    meta["architecture"] = {"name": "os:system", "kwargs": {}}
    torch.save(dict(raw, metadata=json.dumps(meta)), tmp_path / "evil.pt")
    with pytest.raises(ModelFileError, match="is not one of"):
        load_torch_model(tmp_path / "evil.pt")

    del meta["model_kind"]
    torch.save(dict(raw, metadata=json.dumps(meta)), tmp_path / "no_kind.pt")
    with pytest.raises(ModelFileError, match=r"missing fields \['model_kind'\]"):
        load_torch_model(tmp_path / "no_kind.pt")


def test_sklearn_round_trip_and_tamper_detection(tmp_path):
    rng = np.random.default_rng(0)
    X = rng.normal(size=(60, 3))
    y = (X[:, 0] + 0.5 * X[:, 1] > 0).astype(int)
    est = make_pipeline(StandardScaler(), SVC(kernel="rbf", C=3.0)).fit(X, y)
    meta = _meta(kind="stage1_svm/classifier2", shape=(3,), names=["VDI", "LDI", "EIV"])
    path = save_sklearn_model(tmp_path / "svm.joblib", est, meta)
    loaded, m2 = load_sklearn_model(path, expected_kind="stage1_svm/classifier2", expected_input_shape=(3,),
                                    expected_feature_names=["VDI", "LDI", "EIV"])
    np.testing.assert_array_equal(loaded.predict(X), est.predict(X))
    assert m2 == read_metadata(path)
    side = json.loads(sidecar_path(path).read_text())
    assert side["payload_sha256"] == hashlib.sha256(path.read_bytes()).hexdigest()
    assert side["estimator_class"].endswith("Pipeline")

    with pytest.raises(ModelFileError, match="feature_names"):
        load_sklearn_model(path, expected_feature_names=["VDI", "LDI"])
    with pytest.raises(ModelFileError, match="model_kind"):
        load_sklearn_model(path, expected_kind="stage1_svm/classifier1")
    path.write_bytes(path.read_bytes() + b"\0")
    with pytest.raises(ModelFileError, match="SHA-256 differs"):
        load_sklearn_model(path)
    sidecar_path(path).unlink()
    with pytest.raises(ModelFileError, match="sidecar .* does not exist"):
        load_sklearn_model(path)


def test_manifest_hash_is_canonical_and_content_sensitive(tmp_path):
    a = manifest_hash({"runs": [1, 2], "vehicle": "CRH3"})
    assert a == manifest_hash({"vehicle": "CRH3", "runs": [1, 2]})
    assert a != manifest_hash({"vehicle": "CRH2", "runs": [1, 2]})
    f = tmp_path / "manifest.json"
    f.write_bytes(b'{"x": 1}')
    assert manifest_hash(f) == hashlib.sha256(b'{"x": 1}').hexdigest()
    with pytest.raises(TypeError):
        manifest_hash(3.0)


def test_metadata_validation():
    with pytest.raises(ValueError, match="model_kind must be a non-empty string"):
        _meta(kind="")
    with pytest.raises(ValueError, match="input_shape entries must be >= 1"):
        _meta(shape=(4, 0, 256))


def test_degree_model_metadata_fills_classes_channels_and_kind(tmp_path):
    meta = degree_model_metadata("ca_void", stage=3, input_shape=(4, 5, 256), sampling_rate_hz=10_000.0,
                                 span_length_m=20.0, vehicle_type="CRH2", manifest={"runs": [1]},
                                 metrics={"target_accuracy": 0.9}, extra={"source_vehicle_type": "CRH3"})
    assert meta.model_kind == "stage3_degree/ca_void"
    assert len(meta.class_definitions["values"]) == 20 and meta.class_definitions["unit"] == "m"
    assert meta.feature_names == list(DEGREE_CHANNELS)
    model = MultiWheelsetResNet1d(20, width=4, layers=(1, 1, 1, 1))
    p = save_torch_model(tmp_path / "ca.pt", model, meta)
    _, back = load_torch_model(p, expected_kind="stage3_degree/ca_void")
    assert back.extra == {"source_vehicle_type": "CRH3"} and back.vehicle_type == "CRH2"
    with pytest.raises(ValueError, match="input_shape must be"):
        degree_model_metadata("ca_void", stage=2, input_shape=(4, 3, 256), sampling_rate_hz=1.0,
                              span_length_m=1.0, vehicle_type="x", manifest={})


def test_degree_model_metadata_names_the_side_channels_of_a_seven_channel_model():
    from rail_detect.degree_input import SIDE_DEGREE_CHANNELS

    meta = degree_model_metadata("fastener_looseness", stage=2, input_shape=(4, 7, 256), sampling_rate_hz=1e4,
                                 span_length_m=17.0, vehicle_type="CRH3", manifest={})
    assert meta.feature_names == list(SIDE_DEGREE_CHANNELS) and meta.feature_names[:5] == list(DEGREE_CHANNELS)
