"""The stream-case check reads degrees through the node's path (DegreeAttacher)."""
from __future__ import annotations

import pytest

from rail_detect.degree_stream_cases import (StreamCase, _scenario, corrugation_cases, default_cases,
                                             read_stream_cases, summarise)


def test_default_cases_cover_the_window_for_each_defect():
    cases = default_cases()
    assert {c.offset_m for c in cases} == {0.0, 1.0, 2.5, 3.2, 4.5}
    assert {(c.defect_type, c.rail) for c in cases} == {
        ('fastener_looseness', 'both'), ('fastener_looseness', 'left'), ('ca_mortar_disengagement', 'both')}
    assert all(0 <= c.offset_m < 5.0 for c in cases)


def test_summary_counts_classes_of_each_defect():
    rows = [{'defect_type': 'fastener_looseness', 'rail': 'both', 'error': e} for e in (0.0, 1.0, -2.0, 3.0)]
    rows += [{'defect_type': 'ca_mortar_disengagement', 'rail': 'both', 'error': e} for e in (0.0, -0.325, 0.65)]
    s = summarise(rows)
    assert s['fastener_looseness/both'] == {'cases': 4, 'exact': 1, 'within_one': 2, 'within_two': 3}
    assert s['ca_mortar_disengagement'] == {'cases': 3, 'exact': 1, 'within_one': 2, 'within_two': 3}


def test_an_unknown_defect_type_is_named():
    with pytest.raises(ValueError, match="defect_type"):
        _scenario(StreamCase('wheel_flat', 1, 0.0), 'CRH3', 300.0, 6)
    with pytest.raises(ValueError, match="cases"):
        read_stream_cases([])


def test_a_fastener_group_is_read_from_the_stream_with_its_stage_and_model():
    (row,) = read_stream_cases([StreamCase('fastener_looseness', 6, 3.2)], progress=False)
    assert row['failure'] == '' and row['unit'] == 'count' and row['stage'] == 'resnet'
    assert row['model'].startswith('stage2_fastener_looseness')
    assert abs(row['error']) <= 1.0


def test_the_command_reads_every_case_on_each_speed_and_seed(tmp_path, monkeypatch):
    import json

    from rail_detect import degree_stream_cases as sc

    monkeypatch.setattr(sc, 'default_cases', lambda: [StreamCase('ca_mortar_disengagement', 1.3, 1.0)])
    assert sc.main(['--out', str(tmp_path), '--defects', 'ca_mortar_disengagement',
                    '--speed-kmh', '280', '--seed', '6', '7', '--noise-percent', '2']) == 0
    out = json.loads((tmp_path / 'stream_cases.json').read_text())
    assert [(r['speed_kmh'], r['seed']) for r in out['rows']] == [(280.0, 6), (280.0, 7)]
    assert all(r['failure'] == '' and r['noise_percent'] == 2.0 for r in out['rows'])
    assert out['summary']['ca_mortar_disengagement']['cases'] == 2
    md = (tmp_path / 'stream_cases.md').read_text()
    assert '| 280 | 7 |' in md and 'white noise 2 %' in md


def test_the_noise_level_reaches_the_simulated_stream():
    case = StreamCase('ca_mortar_disengagement', 1.3, 1.0)
    assert _scenario(case, 'CRH3', 300.0, 6)['noise'] == {'white_percent': 1.0}
    assert _scenario(case, 'CRH3', 300.0, 6, noise_percent=2.5)['noise'] == {'white_percent': 2.5}


def test_corrugation_cases_cover_depth_wavelength_and_length_and_reach_the_scenario():
    cases = corrugation_cases()
    assert {c.wavelength_m for c in cases} == {0.12, 0.13, 0.14, 0.15} and {c.length_m for c in cases} == {6.0, 20.0}
    assert {c.degree for c in cases} == {0.04, 0.07, 0.10} and len(cases) == 24
    (defect,) = _scenario(cases[0], 'CRH2', 300.0, 6)['defects']
    assert defect == {'type': 'rail_corrugation', 'start_m': 60.0, 'depth_mm': 0.04, 'wavelength_m': 0.12,
                      'length_m': 6.0, 'rail': 'both'}


def test_a_corrugation_depth_is_read_from_the_stream_with_its_stage_and_model():
    (row,) = read_stream_cases([StreamCase('rail_corrugation', 0.08, 0.0, wavelength_m=0.13, length_m=20.0)],
                               progress=False)
    assert row['failure'] == '' and row['unit'] == 'mm' and row['stage'] == 'resnet'
    assert row['model'].startswith('stage2_corrugation_CRH3')
    assert abs(row['error']) <= 0.01 + 1e-9  # within one class of 0.01 mm


def test_a_flat_wheel_on_the_stream_is_read_with_the_flat_trained_model_unless_it_is_turned_off():
    flat = {'wheelset': 2, 'side': 'left', 'length_mm': 50.0, 'depth_mm': 0.2}
    case = StreamCase('fastener_looseness', 6, 3.2)
    (on,) = read_stream_cases([case], progress=False, wheel_flat=flat)
    (off,) = read_stream_cases([case], progress=False, wheel_flat=flat, flat_models=False)
    (clean,) = read_stream_cases([case], progress=False)
    assert on['failure'] == off['failure'] == '' and on['wheel_flat'] == flat and clean['wheel_flat'] is None
    assert on['flat_model'] and on['model'].startswith('stage2_fastener_looseness_CRH3_wheel_flat@')
    assert not off['flat_model'] and off['model'] == clean['model']
    assert off['model'].startswith('stage2_fastener_looseness_CRH3@')
    assert abs(on['error']) <= 1.0
