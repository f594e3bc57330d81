"""The streaming detector: one defect one report (updated with the same id), spans split and
merged as the windows say, wheel flats per wheel, dips judged against the calibration."""
from __future__ import annotations

import numpy as np
import pytest

from rail_detect.detector import DetectorConfig, StreamingDetector
from rail_msgs_py.codecs import WheelRevolutions

from stage1_helpers import SPEED_MPS, pass_over, synthetic_models, window


@pytest.fixture(scope='module')
def models():
    return synthetic_models()


def run(det, records):
    latest, order = {}, []
    for r in records:
        for d in det.on_track_features(r):
            if d.defect_id not in latest:
                order.append(d.defect_id)
            latest[d.defect_id] = d
    for d in det.flush():
        if d.defect_id not in latest:
            order.append(d.defect_id)
        latest[d.defect_id] = d
    return [latest[i] for i in order]


def test_one_support_defect_is_one_report_with_the_span(models):
    rng = np.random.default_rng(1)
    recs = pass_over({4: 'fastener_looseness', 5: 'fastener_looseness'}, 'fea2', 12, 5.0, rng)
    det = StreamingDetector(models)
    seen = []
    for r in recs:
        seen += det.on_track_features(r)
    seen += det.flush()
    assert len({d.defect_id for d in seen}) == 1
    assert len(seen) == 2  # opened at cell 4, updated (same id) when cell 5 joined
    final = seen[-1]
    assert final.defect_type == 'fastener_looseness'
    assert (final.mileage_start_m, final.mileage_end_m) == (1020.0, 1030.0)
    assert final.stage == 'svm' and 0.5 <= final.confidence <= 1.0


def test_separate_defects_split_and_a_one_cell_gap_merges(models):
    rng = np.random.default_rng(2)
    cells = {2: 'ca_mortar_disengagement', 4: 'ca_mortar_disengagement',  # gap of 1: merged
             9: 'ca_mortar_disengagement',                                # far: a second span
             12: 'fastener_looseness'}                                    # other class
    reports = run(StreamingDetector(models), pass_over(cells, 'fea2', 16, 5.0, rng))
    spans = [(d.defect_type, d.mileage_start_m, d.mileage_end_m) for d in reports]
    assert spans == [('ca_mortar_disengagement', 1010.0, 1025.0),
                     ('ca_mortar_disengagement', 1045.0, 1050.0),
                     ('fastener_looseness', 1060.0, 1065.0)]
    assert len({d.defect_id for d in reports}) == 3


def test_healthy_stream_reports_nothing(models):
    rng = np.random.default_rng(3)
    det = StreamingDetector(models)
    assert run(det, pass_over({}, 'fea2', 20, 5.0, rng) + pass_over({}, 'fea1', 5, 20.0, rng)) == []
    assert all(s.level == 0 for s in det.status.values())


def test_corrugation_span_level_from_its_windows(models):
    rng = np.random.default_rng(4)
    recs = pass_over({1: 3, 2: 3, 3: 2}, 'fea1', 6, 20.0, rng)
    reports = run(StreamingDetector(models), recs)
    assert len(reports) == 1
    d = reports[0]
    assert d.defect_type == 'rail_corrugation'
    assert (d.mileage_start_m, d.mileage_end_m) == (1020.0, 1080.0)
    assert d.severity_level == 3  # two windows of level 3, one of level 2
    assert d.evidence['p_level_3'] > d.evidence['p_level_2']


def test_wheel_flat_reported_once_for_its_wheel(models):
    det = StreamingDetector(models, DetectorConfig(wheel_window_revolutions=6))
    period = 2.7 / SPEED_MPS
    out = []
    for rec in range(3):
        mil = 1000.0 + 2.7 * (np.arange(6) + 6 * rec)
        for ws, side, cf, wfi in ((1, 'left', 2.1, 5.5), (2, 'left', 6.0, 40.0)):
            rev = WheelRevolutions(wheelset=ws, side=side, revolution_period_s=period,
                                   mileage_m=mil, rms=np.full(6, 5.0), crest_factor=np.full(6, cf),
                                   wfi=np.full(6, wfi))
            out += det.on_wheel_revolutions(rev)
    assert len(out) == 1
    d = out[0]
    assert (d.defect_type, d.wheelset, d.side, d.stage) == ('wheel_flat', 2, 'left', 'rule')
    assert d.severity_level == 3  # WFI 40 is > 4x the healthy threshold (~7.5)


def _dip_records(p2p_by_cell, n_cells=8, over=(1, 2, 3)):
    recs = []
    for k in range(n_cells):
        for w in range(1, 5):
            p = p2p_by_cell.get(k, 30.0) if w in over else 30.0
            recs.append(window('indices', [p], w, 1000.0 + 5 * k, 5.0))
    return recs


def test_dip_angle_from_the_calibration(models):
    # below the 60 m/s^2 threshold: nothing; 90 m/s^2 on 3 of 4 wheelsets: a dip
    assert run(StreamingDetector(models), _dip_records({3: 55.0})) == []
    reports = run(StreamingDetector(models), _dip_records({3: 90.0}))
    dips = [d for d in reports if d.defect_type == 'dipped_joint']
    assert len(dips) == 1
    d = dips[0]
    assert d.degree_unit == 'rad'
    assert d.degree == pytest.approx(90.0 / 4000.0)  # p2p / slope
    assert d.severity_level == 3  # 0.0225 rad >= 0.014 rad
    assert (d.mileage_start_m, d.mileage_end_m) == (1015.0, 1020.0)


def test_dip_on_one_wheelset_only_is_not_a_dip(models):
    # a wheel flat raises one wheelset's peak-to-peak everywhere: not a track dip
    reports = run(StreamingDetector(models), _dip_records({3: 300.0}, over=(2,)))
    assert reports == []


def test_dip_inside_corrugation_is_dropped(models):
    rng = np.random.default_rng(5)
    corr = pass_over({0: 2}, 'fea1', 2, 20.0, rng)  # 1000-1020 corrugated
    reports = run(StreamingDetector(models), _dip_records({2: 200.0}) + corr)
    assert [d.defect_type for d in reports] == ['rail_corrugation']


def test_window_with_wrong_feature_names_is_refused(models):
    det = StreamingDetector(models)
    from rail_msgs_py.codecs import TrackFeatureVector
    bad = TrackFeatureVector(names=('a', 'b', 'c'), values=np.zeros(3), wheelset=1,
                    mileage_start_m=1000.0, mileage_end_m=1005.0, speed_mps=80.0,
                    feature_set='fea2')
    assert det.on_track_features(bad) == []
    assert det.windows_rejected == 1 and 'expects' in det.last_error


def test_support_defect_inside_corrugation_is_not_reported(models):
    # classifier 2 never saw corrugated rail: its windows there count as normal
    rng = np.random.default_rng(6)
    corr = pass_over({0: 2}, 'fea1', 3, 20.0, rng)                          # 1000-1020
    supp = pass_over({1: 'ca_mortar_disengagement', 8: 'fastener_looseness'}, 'fea2', 10,
                     5.0, rng)                                             # 1005, 1040
    recs = sorted(corr + supp, key=lambda r: r.mileage_end_m)
    reports = run(StreamingDetector(models), recs)
    assert sorted((d.defect_type, d.mileage_start_m) for d in reports) == [
        ('fastener_looseness', 1040.0), ('rail_corrugation', 1000.0)]


def test_support_reports_come_before_the_end_without_corrugation_windows(models):
    # no fea1 (and no wheel revolutions) in the stream: a support defect is reported once the
    # train is horizon_m (and wheel_wait_m) past it
    rng = np.random.default_rng(7)
    det = StreamingDetector(models, DetectorConfig(horizon_m=30.0, wheel_wait_m=30.0))
    early = []
    for r in pass_over({2: 'fastener_looseness'}, 'fea2', 12, 5.0, rng):
        early += det.on_track_features(r)
    assert [d.defect_type for d in early] == ['fastener_looseness']


def test_support_windows_ringing_after_a_dip_are_not_reported(models):
    # 0.15 s at 83.3 m/s = 12.5 m: the 3 windows after the dip cell count as normal
    rng = np.random.default_rng(8)
    supp = pass_over({4: 'ca_mortar_disengagement', 5: 'ca_mortar_disengagement',
                      12: 'ca_mortar_disengagement'}, 'fea2', 16, 5.0, rng)
    dips = _dip_records({3: 90.0}, n_cells=16)
    recs = sorted(supp + dips, key=lambda r: r.mileage_end_m)
    reports = run(StreamingDetector(models), recs)
    assert sorted((d.defect_type, d.mileage_start_m) for d in reports) == [
        ('ca_mortar_disengagement', 1060.0), ('dipped_joint', 1015.0)]


def test_support_windows_of_a_flat_wheelset_do_not_count(models):
    """A flat wheel raises its wheelset's support features everywhere: once the wheel-flat rule
    has judged wheelset 2 flat, a cell only it (and one other wheelset) calls defective is not a
    support defect, while the same windows without the flat finding are."""
    rng = np.random.default_rng(4)
    recs = pass_over({}, 'fea2', 10, 5.0, rng)
    for r in recs:  # wheelsets 1, 2 and 3 call cells 3-4 CA: 3 of 4 votes
        if r.wheelset in (1, 2, 3) and 1015.0 <= r.mileage_start_m < 1025.0:
            r.values[:] = -5.0 + 0.3 * rng.standard_normal(r.values.size)
    without = run(StreamingDetector(models), recs)
    assert [d.defect_type for d in without] == ['ca_mortar_disengagement']

    det = StreamingDetector(models, DetectorConfig(wheel_window_revolutions=6))
    period = 2.7 / SPEED_MPS
    mil = 990.0 + 2.7 * np.arange(6)
    flat = det.on_wheel_revolutions(WheelRevolutions(
        wheelset=2, side='left', revolution_period_s=period, mileage_m=mil, rms=np.full(6, 5.0),
        crest_factor=np.full(6, 6.0), wfi=np.full(6, 40.0)))
    assert [d.defect_type for d in flat] == ['wheel_flat']
    assert run(det, recs) == []


def test_a_dip_every_wheelset_agrees_on_wins_over_a_support_call(models):
    """Classifier 2 calls a dipped joint's impact a CA void (it never saw dips): a candidate whose
    four wheelsets give the same peak-to-peak is a rail-surface impact and is reported as the
    dip; a candidate whose wheelsets disagree (CV 0.29 here) stays a support defect."""
    rng = np.random.default_rng(9)
    supp = pass_over({3: 'ca_mortar_disengagement'}, 'fea2', 10, 5.0, rng)  # 1015-1020
    for over, expected in (((1, 2, 3, 4), ('dipped_joint', 1015.0)),
                           ((1, 2, 3), ('ca_mortar_disengagement', 1015.0))):
        recs = sorted(supp + _dip_records({3: 90.0}, n_cells=10, over=over),
                      key=lambda r: r.mileage_end_m)
        reports = run(StreamingDetector(models), recs)
        assert [(d.defect_type, d.mileage_start_m) for d in reports] == [expected]


def test_a_uniform_dip_at_the_edge_of_a_support_defect_stays_the_support_defect(models):
    rng = np.random.default_rng(10)
    supp = pass_over({2: 'ca_mortar_disengagement', 3: 'ca_mortar_disengagement'}, 'fea2', 10,
                     5.0, rng)
    recs = sorted(supp + _dip_records({3: 90.0}, n_cells=10, over=(1, 2, 3, 4)),
                  key=lambda r: r.mileage_end_m)
    reports = run(StreamingDetector(models), recs)
    assert [(d.defect_type, d.mileage_start_m, d.mileage_end_m) for d in reports] == [
        ('ca_mortar_disengagement', 1010.0, 1020.0)]


def test_support_windows_wait_for_the_wheel_rule_to_judge_every_wheelset(models):
    """The features node sends a wheel's revolutions in long records, so they can arrive after
    the support windows they cover: the windows wait (up to wheel_wait_m) for the wheel-flat rule
    to judge every wheelset past them, and then the flat wheelset does not vote."""
    rng = np.random.default_rng(4)
    recs = pass_over({}, 'fea2', 20, 5.0, rng)  # the track stream passes the cells' horizon
    for r in recs:  # wheelsets 1, 2 and 3 call cells 3-4 CA: 3 of 4 votes
        if r.wheelset in (1, 2, 3) and 1015.0 <= r.mileage_start_m < 1025.0:
            r.values[:] = -5.0 + 0.3 * rng.standard_normal(r.values.size)
    period = 2.7 / SPEED_MPS
    mil = 990.0 + 2.7 * np.arange(30)  # to 1068 m
    wheels = [WheelRevolutions(wheelset=w, side='left', revolution_period_s=period, mileage_m=mil,
                               rms=np.full(30, 5.0), crest_factor=np.full(30, 6.0 if w == 2 else 2.1),
                               wfi=np.full(30, 40.0 if w == 2 else 5.5)) for w in (1, 2, 3, 4)]
    for wait, expected in ((250.0, []), (0.0, ['ca_mortar_disengagement'])):
        det = StreamingDetector(models, DetectorConfig(wheel_window_revolutions=6, horizon_m=30.0,
                                                       wheel_wait_m=wait))
        out = []
        for r in recs:
            out += det.on_track_features(r)
        for rev in wheels:  # late: after every support window
            out += det.on_wheel_revolutions(rev)
        out += det.flush()
        ids = {d.defect_id: d.defect_type for d in out if d.defect_type != 'wheel_flat'}
        assert sorted(ids.values()) == expected


def test_the_depth_estimate_uses_the_gain_of_the_running_vehicle_type(models):
    """Stage 1 reads depth with the gain of the vehicle type in the window's message."""
    import dataclasses

    seen = []

    class Spy(type(models)):
        def fea1_input(self, X, wheelset, gain=None):
            seen.append(gain)
            return np.atleast_2d(np.asarray(X, dtype=float))

    spy = Spy(**{f.name: getattr(models, f.name) for f in dataclasses.fields(models)})
    crh2_gain = object()  # stands for a CorrugationGain: only its identity is checked here
    det = StreamingDetector(spy, corrugation_gains={'CRH2': crh2_gain})
    rng = np.random.default_rng(4)
    for vehicle, expected in (('CRH2', crh2_gain), ('CRH3', None)):
        seen.clear()
        recs = [dataclasses.replace(r, vehicle_type=vehicle) for r in pass_over({1: 3}, 'fea1', 2, 20.0, rng)]
        run(det, recs)
        assert seen and all(g is expected for g in seen), vehicle


def test_feature_windows_lost_on_the_way_are_counted(models):
    """A wheelset's windows come one after the other on the grid: a hole is records lost (a full
    subscription queue), which the node reports in its diagnostics."""
    rng = np.random.default_rng(12)
    recs = pass_over({}, 'fea2', 12, 5.0, rng) + pass_over({}, 'fea1', 4, 20.0, rng)
    det = StreamingDetector(models)
    run(det, recs)
    assert det.windows_missing == 0
    lost = [r for r in recs if not (r.wheelset == 2 and r.feature_set == 'fea2'
                                    and r.mileage_start_m in (1025.0, 1030.0))]
    lost = [r for r in lost if not (r.wheelset == 4 and r.feature_set == 'fea1' and r.mileage_start_m == 1020.0)]
    det = StreamingDetector(models)
    run(det, lost)
    assert det.windows_missing == 3
    assert 'fea1 window(s) of wheelset 4 missing before 1040.0 m' in det.last_error


def _healthy_wheel_records(start_m: float, end_m: float, record_m: float = 50.0):
    """Each wheel's revolutions in records of ``record_m``, as the features node sends them."""
    out = []
    period = 2.7 / SPEED_MPS
    for a in np.arange(start_m, end_m, record_m):
        mil = a + 2.7 * np.arange(int(record_m // 2.7))
        for w in (1, 2, 3, 4):
            for side in ('left', 'right'):
                out.append(WheelRevolutions(wheelset=w, side=side, revolution_period_s=period,
                                            mileage_m=mil, rms=np.full(mil.size, 5.0),
                                            crest_factor=np.full(mil.size, 2.1),
                                            wfi=np.full(mil.size, 5.5)))
    return out


def _feed(det, items):
    latest = {}
    for it in items:
        got = (det.on_wheel_revolutions(it) if isinstance(it, WheelRevolutions)
               else det.on_track_features(it))
        for d in got:
            latest[d.defect_id] = d
    for d in det.flush():
        latest[d.defect_id] = d
    return sorted((d.defect_type, d.mileage_start_m, d.mileage_end_m, d.severity_level)
                  for d in latest.values())


def test_reports_do_not_depend_on_how_the_two_input_topics_interleave(models):
    """Track windows and wheel records come on two topics. A detector that has fallen behind takes
    one message from each in turn, so the wheel records (a few long ones) get far ahead of the
    track windows (many short ones); the cells' horizons must follow the track windows, or a
    dip cell is judged on one wheelset and lost (seen in the demo on a loaded machine)."""
    rng = np.random.default_rng(8)
    supp = pass_over({12: 'ca_mortar_disengagement', 13: 'ca_mortar_disengagement'}, 'fea2', 40,
                     5.0, rng)
    track = sorted(supp + _dip_records({3: 90.0}, n_cells=40), key=lambda r: r.mileage_end_m)
    wheels = _healthy_wheel_records(990.0, 1240.0)
    # in publication order: each wheel record once the track windows up to its end are out
    in_order = sorted([(r.mileage_end_m, 0, i, r) for i, r in enumerate(track)]
                      + [(float(w.mileage_m[-1]), 1, i, w) for i, w in enumerate(wheels)],
                      key=lambda e: e[:3])
    expected = _feed(StreamingDetector(models), [e[3] for e in in_order])
    assert [(t, a) for t, a, _, _ in expected] == [('ca_mortar_disengagement', 1060.0),
                                                    ('dipped_joint', 1015.0)]
    # backed up: taken in turn, one of each topic, so every wheel record comes early
    turns = []
    for i in range(max(len(track), len(wheels))):
        turns += [x[i] for x in (wheels, track) if i < len(x)]
    assert _feed(StreamingDetector(models), turns) == expected
    assert _feed(StreamingDetector(models), wheels + track) == expected
