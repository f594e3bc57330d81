"""Which stage-2 model a stage-3 model was adapted from (Table 14's "not transfer" of saved models)."""
from __future__ import annotations

from dataclasses import replace

import pytest

from rail_detect.degree_estimator import DegreeEstimator
from rail_detect.degree_model_evaluation import source_model_of


@pytest.fixture(scope="module")
def shipped():
    return DegreeEstimator.from_directory().models


def _with_extra(model, **extra):
    return replace(model, metadata=replace(model.metadata, extra={**model.metadata.extra, **extra}))


def test_each_shipped_stage3_model_finds_the_stage2_model_of_its_source_vehicle_and_runs(shipped):
    stage3 = [m for m in shipped if m.stage == 3]
    assert len(stage3) == 8  # 3 defects x 2 directions, and the flat-trained fastener pair
    for m in stage3:
        source, how = source_model_of(m, shipped)
        assert source is not None, (m.path.name, how)
        ex = m.metadata.extra
        assert source.stage == 2 and source.defect == m.defect
        assert source.metadata.vehicle_type == ex["source_vehicle_type"] != m.metadata.vehicle_type
        assert source.metadata.training_manifest_sha256 == ex["source_training_manifest_sha256"]
        # the flat-trained stage-3 models come from the flat-trained stage-2 models, the others not
        assert source.trained_with_wheel_flats == m.trained_with_wheel_flats
        # the shipped files predate extra.source_model_version: found by training manifest
        assert how == ("version" if "source_model_version" in ex else "training manifest")


def test_a_recorded_source_version_must_be_present_and_a_shared_manifest_is_not_guessed(shipped):
    m = next(x for x in shipped if x.path.name == "stage3_ca_void_CRH3_to_CRH2.pt")
    src = next(x for x in shipped if x.path.name == "stage2_ca_void_CRH3.pt")
    found, how = source_model_of(_with_extra(m, source_model_version=src.version), shipped)
    assert found is src and how == "version"
    found, how = source_model_of(_with_extra(m, source_model_version="stage2_ca_void_CRH3@000000000000.00000000"),
                                 shipped)
    assert found is None and "no stage-2 model of version stage2_ca_void_CRH3@000000000000.00000000" in how
    # two stage-2 models trained on the same runs: which weights were adapted is unknown
    twin = replace(src, path=src.path.with_name("stage2_ca_void_CRH3_copy.pt"))
    found, how = source_model_of(m, [*shipped, twin])
    assert found is None and "2 stage-2 CRH3 models share its source's training manifest" in how
    # a source vehicle the directory has no model of
    found, how = source_model_of(_with_extra(m, source_vehicle_type="CR400AF"), shipped)
    assert found is None and "no stage-2 CR400AF model" in how
