"""The normal-condition reference by mileage: from arrays, from blocks, from an MCAP bag written
with rosbags, and its use by the extractor (EIV = 0 and VDI = LDI = 0 on the reference itself)."""
from __future__ import annotations

import numpy as np
import pytest

from rail_features.pipeline import FeatureConfig, FeatureExtractor
from rail_features.reference import TrackReference, reference_from_bag
from rail_features.support_indices import direction_features
from rail_msgs_py import topics
from rail_msgs_py.codecs import AccelerationBlock, acceleration_to_msg

FS = 5000.0
SPEED = 40.0
OFFSETS = (0.0, 3.0)
CHANNELS = ('wheelset_1/vertical', 'wheelset_1/lateral', 'wheelset_2/vertical',
            'wheelset_2/lateral')


def _run_blocks(n_blocks: int = 12, size: int = 500, seed: int = 3,
                start_m: float = 500.0) -> list[AccelerationBlock]:
    rng = np.random.default_rng(seed)
    data = rng.standard_normal((4, n_blocks * size)).astype(np.float32)
    return [AccelerationBlock(data=data[:, i * size:(i + 1) * size], channels=CHANNELS,
                              sample_rate_hz=FS, mileage_m=start_m + SPEED * i * size / FS,
                              speed_mps=SPEED, wheelset_offsets_m=OFFSETS, sequence=i,
                              stamp_ns=10**18 + i * size * 200_000)
            for i in range(n_blocks)]


def _write_bag(path, blocks, extra_topic: bool = True) -> None:
    from rosbags.rosbag2 import StoragePlugin, Writer

    from rail_msgs_py.typestore import rail_typestore
    store = rail_typestore()
    msgtype = 'rail_msgs/msg/AxleBoxAcceleration'
    with Writer(path, version=9, storage_plugin=StoragePlugin.MCAP) as writer:
        conn = writer.add_connection(topics.ACCELERATION, msgtype, typestore=store)
        if extra_topic:
            other = writer.add_connection('/other', msgtype, typestore=store)
        for b in blocks:
            raw = store.serialize_cdr(acceleration_to_msg(b, 'rosbags'), msgtype)
            writer.write(conn, b.stamp_ns, raw)
            if extra_topic:  # a second stream that must not be mixed in
                writer.write(other, b.stamp_ns, raw)


def test_reference_from_blocks_maps_each_wheelset_to_track_mileage():
    blocks = _run_blocks()
    ref = TrackReference.from_blocks(blocks)
    assert ref.n_wheelsets == 2 and ref.fs_hz == FS and ref.wheelsets == (1, 2)
    n = 12 * 500
    for pos, off in enumerate(OFFSETS):
        lo, hi = ref.coverage_m(pos)
        assert lo == pytest.approx(500.0 - off)
        assert hi == pytest.approx(500.0 + SPEED * (n - 1) / FS - off)
    # the samples of wheelset 2 over [510, 512) are the block samples at reference-point
    # mileage [513, 515): sample indices (13 .. 15) / (SPEED / FS)
    v, lat = ref.signals(1, 510.0, 512.0)
    i0 = round(13.0 / (SPEED / FS))
    whole = np.concatenate([b.data for b in blocks], axis=1)
    np.testing.assert_allclose(v, whole[2, i0:i0 + v.size])
    np.testing.assert_allclose(lat, whole[3, i0:i0 + v.size])
    assert v.size == round(2.0 / (SPEED / FS))
    assert ref.covers(0, 500.0, 510.0) and not ref.covers(0, 495.0, 505.0)
    assert not ref.covers(5, 500.0, 510.0)


def test_a_reference_run_with_a_sensor_per_axle_box_holds_the_side_difference_too():
    """Sided channels: the track signals are the two boxes' mean, and the reference also keeps
    (left - right) / 2 of the vertical, which a one-sensor-per-wheelset reference cannot give."""
    plain = _run_blocks()
    rng = np.random.default_rng(8)
    sided_names = tuple(f'wheelset_{w}/{s}/{d}' for w in (1, 2) for s in ('left', 'right')
                        for d in ('vertical', 'lateral'))
    sided = []
    for b in plain:
        half = rng.standard_normal((2, b.samples)).astype(np.float32)   # per wheelset
        rows = []
        for w in range(2):
            v, lat = b.data[2 * w], b.data[2 * w + 1]
            rows += [v + half[w], lat, v - half[w], lat]
        sided.append(AccelerationBlock(data=np.stack(rows), channels=sided_names, sample_rate_hz=FS,
                                       mileage_m=b.mileage_m, speed_mps=SPEED, wheelset_offsets_m=OFFSETS,
                                       sequence=b.sequence, stamp_ns=b.stamp_ns))
    ref, ref_plain = TrackReference.from_blocks(sided), TrackReference.from_blocks(plain)
    assert ref.has_side_difference and not ref_plain.has_side_difference
    for got, want in zip(ref.signals(1, 510.0, 512.0), ref_plain.signals(1, 510.0, 512.0)):
        np.testing.assert_allclose(got, want, atol=1e-6)
    d = ref.side_difference(1, 510.0, 512.0)
    i0 = round(13.0 / (SPEED / FS))
    whole = np.concatenate([np.asarray(b.data, float) for b in sided], axis=1)
    np.testing.assert_allclose(d, 0.5 * (whole[4, i0:i0 + d.size] - whole[6, i0:i0 + d.size]))
    with pytest.raises(ValueError, match='one sensor per axle box'):
        ref_plain.side_difference(1, 510.0, 512.0)
    arrays = TrackReference.from_arrays(np.arange(100) * 0.01, [np.ones(100)] * 2, [np.zeros(100)] * 2, FS,
                                        side_difference=[np.full(100, 0.5)] * 2)
    assert arrays.has_side_difference and np.all(arrays.side_difference(0, 0.1, 0.5) == 0.5)


def test_reference_from_an_mcap_bag_equals_the_blocks(tmp_path):
    blocks = _run_blocks()
    bag = tmp_path / 'reference_bag'
    _write_bag(bag, blocks)
    from_bag = reference_from_bag(bag)
    direct = TrackReference.from_blocks(blocks)
    for pos in range(2):
        assert from_bag.coverage_m(pos) == direct.coverage_m(pos)
        for a, b in zip(from_bag.signals(pos, 505.0, 540.0), direct.signals(pos, 505.0, 540.0)):
            np.testing.assert_array_equal(a, b)


def test_bad_blocks_of_a_reference_run_are_skipped():
    blocks = _run_blocks()
    nan = blocks[3].data.copy()
    nan[0, 0] = np.nan
    bad = AccelerationBlock(data=nan, channels=CHANNELS, sample_rate_hz=FS,
                            mileage_m=blocks[3].mileage_m, speed_mps=SPEED,
                            wheelset_offsets_m=OFFSETS, sequence=3)
    ref = TrackReference.from_blocks(blocks[:3] + [bad] + blocks[4:] + [blocks[5]])
    assert ref.skipped_blocks == 2  # the NaN block and the repeated one
    # the lost block leaves a hole in mileage; the spans around it are still there
    assert ref.covers(0, 500.0, 545.0)


def test_missing_bag_or_topic_is_a_clear_error(tmp_path):
    with pytest.raises(FileNotFoundError, match='reference_bag'):
        reference_from_bag(tmp_path / 'nope')
    bag = tmp_path / 'bag'
    _write_bag(bag, _run_blocks(2), extra_topic=False)
    with pytest.raises(ValueError, match="no topic '/rail/nothing'"):
        reference_from_bag(bag, topic='/rail/nothing')


def test_reference_features_are_cached_and_equal_direct_computation():
    blocks = _run_blocks()
    ref = TrackReference.from_blocks(blocks)
    cfg = FeatureConfig().support
    v, lat = ref.signals(0, 505.0, 510.0)
    fv, fl = ref.direction_features(0, 505.0, 510.0, cfg)
    assert fv.band_power == direction_features(v, FS, cfg).band_power
    np.testing.assert_array_equal(fl.t, direction_features(lat, FS, cfg).t)
    assert ref.direction_features(0, 505.0, 510.0, cfg)[0] is fv
    assert ref.precompute(5.0, None, cfg) > 0


def test_the_reference_run_itself_gives_zero_defect_indices():
    blocks = _run_blocks()
    ref = TrackReference.from_blocks(blocks)
    ex = FeatureExtractor(FeatureConfig(feature_sets=('fea2', 'indices')), ref)
    out = [o for b in blocks for o in ex.push(b)]
    fea2 = [o for o in out if o.feature_set == 'fea2']
    assert len(fea2) >= 2 * 6
    for v in fea2:
        d = v.as_dict()
        assert d['EIV'] == pytest.approx(0.0, abs=1e-9) and d['EIL'] == pytest.approx(0.0, abs=1e-9)
    idx = [o.as_dict() for o in out if o.feature_set == 'indices' and 'VDI' in o.names]
    assert len(idx) == len(fea2)
    assert all(d['VDI'] == pytest.approx(0.0, abs=1e-9) and d['LDI'] == pytest.approx(0.0, abs=1e-9)
               for d in idx)
