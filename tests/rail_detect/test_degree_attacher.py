"""Attaching degrees to stage-1 reports in a stream, with the shipped degree models and a
simulated run (the real estimator, a real healthy-twin reference)."""
from __future__ import annotations

import math

import pytest

from rail_detect.degree_attacher import DegreeAttacher
from rail_detect.degree_estimator import DegreeEstimator
from rail_features.reference import TrackReference, healthy_twin
from rail_msgs_py.codecs import Defect
from rail_sim.scenario import parse_scenario
from rail_sim.streaming import stream_scenario

SCENARIO = {'name': 'attach', 'vehicle': 'CRH3', 'speed_kmh': 300, 'sampling_hz': 10000,
            'seed': 3, 'track': {'type': 'crts2_slab', 'length_m': 110, 'start_mileage_m': 0,
                                 'irregularity': {'psd': 'chinese_hsr', 'seed': 4}},
            'noise': {'white_percent': 1},
            'defects': [{'type': 'ca_mortar_disengagement', 'start_m': 60, 'length_m': 3.25}]}


@pytest.fixture(scope='module')
def stream():
    scen = parse_scenario(SCENARIO)
    blocks = [b.block for b in stream_scenario(scen, 0.1)]
    ref = TrackReference.from_blocks(b.block for b in stream_scenario(healthy_twin(scen), 0.1))
    return blocks, ref


def _report(vehicle_type: str) -> Defect:
    return Defect(defect_type='ca_mortar_disengagement', severity_level=1,
                  mileage_start_m=60.0, mileage_end_m=65.0, confidence=0.9, stage='svm',
                  defect_id='ca-1', vehicle_type=vehicle_type)


@pytest.mark.parametrize('vehicle_type, labelled, stage', [
    ('CRH3', None, 'resnet'), ('CRH2', None, 'resnet'),
    ('CRH2', ['CRH3'], 'transfer')])   # the paper's case: CRH2 only through MFMM
def test_the_degree_comes_once_the_span_is_covered_for_every_wheelset(stream, vehicle_type,
                                                                      labelled, stage):
    blocks, ref = stream
    att = DegreeAttacher(DegreeEstimator.from_directory(None, stage2_vehicles=labelled), ref)
    assert math.isnan(att.on_report(_report(vehicle_type)).degree)
    start, end = att.pending['ca-1'].span
    updated = []
    for b in blocks:
        out = att.on_block(b)
        if out:
            covered_to = b.mileage_m + b.speed_mps * b.samples / b.sample_rate_hz
            assert covered_to >= end + b.wheelset_offsets_m[-1]   # trailing wheelset passed
            updated += out
    assert len(updated) == 1 and att.failures == 0, att.last_error
    d = updated[0]
    assert d.defect_id == 'ca-1' and d.degree_unit == 'm' and d.stage == stage
    assert 0.325 <= d.degree <= 6.5 and d.model_version
    assert 0 < d.evidence['degree_confidence'] <= 1 and d.evidence['degree_reads'] == 1  # CA: one read
    again = att.on_report(_report(vehicle_type))       # a later update keeps the degree
    assert again.degree == d.degree and again.stage == stage


def test_a_report_that_comes_after_the_whole_span_gets_its_degree_at_once(stream):
    blocks, ref = stream
    att = DegreeAttacher(DegreeEstimator.from_directory(None), ref)
    for b in blocks:                       # the train has passed before stage 1 reports
        assert att.on_block(b) == []
    d = att.on_report(_report('CRH3'))
    assert d.stage == 'resnet' and 0.325 <= d.degree <= 6.5 and not att.pending and att.failures == 0


@pytest.mark.parametrize('stand_in', [True, False])
def test_a_degree_read_on_a_vehicle_with_a_flat_wheelset_says_how_it_read_that_wheelset(stream, stand_in):
    blocks, ref = stream
    est = DegreeEstimator.from_directory(None, flat_stand_in=stand_in)
    att = DegreeAttacher(est, ref)
    assert att.set_flat_wheelsets({2}) == []   # the detector judged wheelset 2 flat (no degree yet)
    for b in blocks:
        att.on_block(b)
    d = att.on_report(_report('CRH3'))
    assert att.failures == 0 and d.degree_unit == 'm', att.last_error
    if stand_in:
        assert d.evidence['degree_flat_wheelsets_replaced'] == 1
        assert d.evidence['degree_wheelset_2_read_from'] == 1
        assert 'degree_flat_wheelsets_unreplaced' not in d.evidence
    else:
        assert d.evidence['degree_flat_wheelsets_unreplaced'] == 1
        assert 'degree_flat_wheelsets_replaced' not in d.evidence
    healthy = DegreeAttacher(est, ref)     # no flat: no flat evidence
    for b in blocks:
        healthy.on_block(b)
    early = healthy.on_report(_report('CRH3'))
    assert not any('flat' in k for k in early.evidence)
    # a flat judged after the degree was read: the report comes again, the same degree, flagged
    later = healthy.set_flat_wheelsets({2})
    assert [(d.defect_id, d.degree) for d in later] == [('ca-1', early.degree)]
    assert later[0].evidence['degree_flat_wheelsets_unreplaced'] == 1
    assert healthy.set_flat_wheelsets({2}) == []                  # nothing new: nothing again
    assert healthy.on_report(_report('CRH3')).evidence['degree_flat_wheelsets_unreplaced'] == 1


def test_without_a_reference_reports_pass_unchanged(stream):
    att = DegreeAttacher(DegreeEstimator.from_directory(None), None)
    rep = _report('CRH3')
    assert att.on_report(rep) is rep and not att.pending


def test_a_span_that_left_the_buffer_is_given_up(stream):
    blocks, ref = stream
    att = DegreeAttacher(DegreeEstimator.from_directory(None), ref, buffer_m=5.0)
    att.on_report(_report('CRH3'))
    for b in blocks:
        assert att.on_block(b) == []
    assert att.failures == 1 and 'left the buffer' in att.last_error


@pytest.mark.parametrize('length_m, wavelength_m', [
    (6.0, 0.12), (30.0, 0.13),
    # short corrugation at the trailing wheelsets' bogie-phase gain minimum (0.13 m at 300 km/h:
    # a third of the gain at 0.12 m): the entry / exit transients dominate; models trained without
    # 6 m corrugations at 0.13 m read it 0.10 mm (README_degree, "Corrugation length")
    (6.0, 0.13)])
def test_the_shipped_corrugation_models_read_the_depth_of_a_short_and_a_long_corrugation(length_m, wavelength_m):
    """A 6 m corrugation fills half of the 12 m degree span, a 30 m one all of it; the depth is read
    within one class (0.01 mm) either way."""
    scen = parse_scenario({**SCENARIO, 'seed': 5, 'track': {**SCENARIO['track'],
                                                             'irregularity': {'psd': 'chinese_hsr', 'seed': 9}},
                           'defects': [{'type': 'rail_corrugation', 'start_m': 60, 'length_m': length_m,
                                        'wavelength_m': wavelength_m, 'depth_mm': 0.08, 'rail': 'both'}]})
    blocks = [b.block for b in stream_scenario(scen, 0.1)]
    ref = TrackReference.from_blocks(b.block for b in stream_scenario(healthy_twin(scen), 0.1))
    att = DegreeAttacher(DegreeEstimator.from_directory(None), ref)
    att.on_report(Defect(defect_type='rail_corrugation', severity_level=2, mileage_start_m=60.0,
                         mileage_end_m=60.0 + length_m, confidence=0.9, stage='svm', defect_id='c-1',
                         vehicle_type='CRH3'))
    updated = [r for b in blocks for r in att.on_block(b)]
    assert len(updated) == 1 and att.failures == 0, att.last_error
    assert updated[0].degree_unit == 'mm' and updated[0].degree == pytest.approx(0.08, abs=0.0101)


@pytest.mark.parametrize('defect, true_start_m, degree, tolerance', [
    # the training voids all start 3.5 m into a slab; this one 3.6 m, and 3.25 m reads 2.6 m at
    # most starts (README_degree, Known limits): within two classes, where the exact-start models
    # read 4.875 m here (and 0.325-6.5 m across the window)
    ({'type': 'ca_mortar_disengagement', 'length_m': 3.25}, 61.6, 3.25, 0.66),
    ({'type': 'fastener_looseness', 'count': 6, 'rail': 'both'}, 63.2, 6, 1.0)])
def test_a_support_defect_is_read_from_the_middle_of_its_first_window(defect, true_start_m, degree, tolerance):
    """Stage 1 reports a fastener group or a CA void from the start of the first 5 m support window
    that saw it ([60, 65) here), not from where the defect starts. The shipped models are trained
    for a start within 2.5 m of the one given, the middle of that window (models trained on exact
    starts read 15-23 % of such held-out spans right)."""
    scen = parse_scenario({**SCENARIO, 'seed': 6, 'defects': [{**defect, 'start_m': true_start_m}]})
    blocks = [b.block for b in stream_scenario(scen, 0.1)]
    ref = TrackReference.from_blocks(b.block for b in stream_scenario(healthy_twin(scen), 0.1))
    att = DegreeAttacher(DegreeEstimator.from_directory(None), ref, window_length_m=5.0)
    report = Defect(defect_type=defect['type'], severity_level=1, mileage_start_m=60.0, mileage_end_m=70.0,
                    confidence=0.9, stage='svm', defect_id='d-1', vehicle_type='CRH3')
    assert att.defect_start_m(report) == 62.5
    corrugation = Defect(defect_type='rail_corrugation', severity_level=1, mileage_start_m=60.0,
                         mileage_end_m=80.0, confidence=0.9, stage='svm', defect_id='c-1', vehicle_type='CRH3')
    assert att.defect_start_m(corrugation) == 60.0  # corrugation spans are located to centimetres
    for b in blocks:
        att.on_block(b)
    d = att.on_report(report)
    assert att.failures == 0, att.last_error
    assert d.degree == pytest.approx(degree, abs=tolerance)
    assert d.evidence['degree_reads'] == 1  # the default: one read
    with pytest.raises(ValueError, match="window_length_m"):
        DegreeAttacher(DegreeEstimator.from_directory(None), ref, window_length_m=0.0)


@pytest.fixture(scope='module')
def with_flat_model(tmp_path_factory):
    """The shipped models and a copy of the shipped CRH3 CA model marked as trained with wheel flats
    (same weights, so it reads the same degree; its own file, so its own model version)."""
    from dataclasses import replace

    from rail_detect.degree_estimator import default_model_dir
    from rail_detect.model_store import load_torch_model, save_torch_model

    d = tmp_path_factory.mktemp('flat_models')
    for f in default_model_dir().glob('stage*.pt'):
        (d / f.name).symlink_to(f)
    model, meta = load_torch_model(default_model_dir() / 'stage2_ca_void_CRH3.pt')
    save_torch_model(d / 'stage2_ca_void_CRH3_wheel_flat.pt', model,
                     replace(meta, extra={**meta.extra, 'wheel_flat_runs': 1}))
    return d


def test_a_degree_read_before_the_flat_was_judged_is_read_again_with_the_flat_trained_model(stream, with_flat_model):
    blocks, ref = stream
    est = DegreeEstimator.from_directory(with_flat_model)
    att = DegreeAttacher(est, ref)
    for b in blocks:
        att.on_block(b)
    early = att.on_report(_report('CRH3'))
    assert early.model_version.startswith('stage2_ca_void_CRH3@') and 'degree_flat_model' not in early.evidence
    [again] = att.set_flat_wheelsets({2})
    assert again.model_version.startswith('stage2_ca_void_CRH3_wheel_flat@')
    assert again.evidence['degree_flat_model'] == 1 and again.evidence['degree_flat_wheelsets_unreplaced'] == 1
    assert again.degree == early.degree          # same weights, same span: the span was read again right
    assert again.evidence['degree_confidence'] == pytest.approx(early.evidence['degree_confidence'], rel=1e-5)
    # judged flat before the report: the flat-trained model from the start
    first = DegreeAttacher(est, ref)
    first.set_flat_wheelsets({2})
    for b in blocks:
        first.on_block(b)
    assert first.on_report(_report('CRH3')).evidence['degree_flat_model'] == 1
    # a span that has left the buffer cannot be read again: the report only says the wheelset is flat
    short = DegreeAttacher(est, ref, buffer_m=40.0)   # holds the span once, not at the end
    short.on_report(_report('CRH3'))
    done = [d for b in blocks for d in short.on_block(b)]
    assert len(done) == 1 and short.failures == 0, short.last_error
    [flagged] = short.set_flat_wheelsets({2})
    assert flagged.model_version == done[0].model_version and 'degree_flat_model' not in flagged.evidence
    assert flagged.evidence['degree_flat_wheelsets_unreplaced'] == 1
