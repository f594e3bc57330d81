"""A wheelset that reads its own vehicle (a flat wheel's bogie partner) in the support vote: its
persistent class counts as normal, the others' and its other classes still count."""
from __future__ import annotations

import numpy as np
import pytest

from rail_detect.detector import DetectorConfig, StreamingDetector
from rail_detect.vehicle_background import VehicleBackground

from stage1_helpers import fea2, pass_over, synthetic_models

CA, FAST, NORMAL = 'ca_mortar_disengagement', 'fastener_looseness', 'normal'


@pytest.fixture(scope='module')
def models():
    return synthetic_models()


def _votes(bg, cells, wheelset_votes):
    for k in cells:
        for w in (1, 2, 3, 4):
            bg.record(k, w, wheelset_votes(k, w))


def test_a_wheelset_voting_one_class_where_the_others_vote_normal_has_it_as_background():
    bg = VehicleBackground(4, cells=20, fraction=0.6)
    # wheelset 4 votes CA in cells 0-11 and 15-19 (17 of 20), the others normal everywhere
    _votes(bg, range(20), lambda k, w: CA if w == 4 and k not in (12, 13, 14) else NORMAL)
    assert bg.background(4, 20) == CA
    assert bg.background(1, 20) is None
    assert bg.latest == {4: CA, 1: None}
    # only cells before the judged one count: at cell 19 only 19 decided cells lie before it
    assert bg.background(4, 19) is None


def test_too_few_cells_no_background_and_a_defect_every_wheelset_sees_builds_none():
    bg = VehicleBackground(4, cells=20, fraction=0.6)
    _votes(bg, range(20), lambda k, w: CA if w == 4 and k < 11 else NORMAL)  # 11 of 20 < 12
    assert bg.background(4, 20) is None
    bg = VehicleBackground(4, cells=20, fraction=0.6)
    # a 100 m CA stretch of the track: every wheelset votes CA, so it is not wheelset 4's own
    _votes(bg, range(20), lambda k, w: CA)
    assert bg.background(4, 20) is None


def test_flat_wheelsets_are_not_the_others_and_an_undecided_cell_is_not_history():
    bg = VehicleBackground(4, cells=10, fraction=0.6)
    # wheelsets 2 and 4 vote CA everywhere, 1 and 3 normal: for 4 the others' majority is
    # normal (1, 3 against 2) unless 3 is judged flat, whose windows say nothing either way
    _votes(bg, range(10), lambda k, w: CA if w in (2, 4) else NORMAL)
    assert bg.background(4, 10) == CA
    assert bg.background(4, 10, flat={3}) is None
    bg = VehicleBackground(4, cells=10, fraction=0.6)
    _votes(bg, range(10), lambda k, w: CA if w == 4 else NORMAL)
    bg.record(10, 4, NORMAL)  # wheelsets 1-3 have not passed cell 10 yet: not decided
    bg.record(10, 4, CA)      # a repeated window changes nothing
    assert bg.background(4, 11) == CA


def test_the_settings_are_checked():
    with pytest.raises(ValueError, match='fraction'):
        VehicleBackground(4, fraction=0.0)
    with pytest.raises(ValueError, match='cells'):
        VehicleBackground(4, cells=-1)
    with pytest.raises(ValueError, match='vehicle_background_cells'):
        DetectorConfig(vehicle_background_cells=-1)
    with pytest.raises(ValueError, match='vehicle_background_fraction'):
        DetectorConfig(vehicle_background_fraction=1.5)


def _stream(rng):
    """50 cells; wheelset 4 votes CA everywhere except where the track has a defect; cell 30:
    wheelsets 1 and 2 vote CA too (3 of 4); cells 40-41: loose fasteners seen by all four;
    cell 45: a CA void seen by wheelsets 1-3."""
    recs = pass_over({40: FAST, 41: FAST}, 'fea2', 50, 5.0, rng)
    for r in recs:
        k = int(round((r.mileage_start_m - 1000.0) / 5.0))
        if (r.wheelset == 4 and k not in (40, 41)) or (r.wheelset in (1, 2) and k == 30) or \
                (r.wheelset in (1, 2, 3) and k == 45):
            r.values[:] = fea2(CA, rng)
    return recs


def _reports(det, recs):
    latest = {}
    for r in recs:
        for d in det.on_track_features(r):
            latest[d.defect_id] = d
    for d in det.flush():
        latest[d.defect_id] = d
    return sorted(((d.defect_type, d.mileage_start_m) for d in latest.values()), key=lambda t: t[1])


def test_a_wheelset_reading_its_vehicle_does_not_make_a_support_report(models):
    recs = _stream(np.random.default_rng(5))
    off = _reports(StreamingDetector(models, DetectorConfig(vehicle_background_cells=0)), recs)
    assert off == [(CA, 1150.0), (FAST, 1200.0), (CA, 1225.0)]  # cell 30: 3 of 4 votes
    det = StreamingDetector(models)
    assert _reports(det, recs) == [(FAST, 1200.0), (CA, 1225.0)]
    assert det.vehicle_background == {4: CA}
    # cells 20-49 but the two fastener cells (the first 20 build the history; cell 20's own
    # history is cells 0-19)
    assert det.background_windows == 28
