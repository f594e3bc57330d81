"""Sweep expansion follows seed 000 §3 and is reproducible."""
from __future__ import annotations

import collections

import pytest

from rail_sim.dataset.sweep import RUN_START_M, RunSpec, SweepConfig, expand, subset


def test_default_sweep_has_the_papers_run_counts_per_vehicle():
    runs = expand(SweepConfig())
    counts = collections.Counter((r.vehicle, r.label) for r in runs)
    for vehicle in ('CRH3', 'CRH2'):
        assert counts[vehicle, 'rail_corrugation'] == 8400
        assert counts[vehicle, 'fastener_looseness'] == 4500
        assert counts[vehicle, 'ca_mortar_disengagement'] == 6000
    assert {r.psd for r in runs} == {'chinese_hsr', 'german_low_disturbance'}
    speeds = sorted({r.speed_kmh for r in runs})
    assert speeds[0] == 250 and speeds[-1] == 350


def test_every_defective_run_has_a_healthy_twin_with_the_same_irregularity():
    cfg = SweepConfig(vehicles=('CRH3',), psds=('chinese_hsr',), speeds_kmh=(300.0,),
                      seeds_per_speed=2)
    runs = expand(cfg)
    by_id = {r.run_id: r for r in runs}
    assert len(by_id) == len(runs)  # ids unique
    for r in runs:
        if r.defect is None:
            assert r.label == 'normal' and r.degree is None
            continue
        twin = by_id[r.twin]
        assert twin.defect is None
        assert (twin.vehicle, twin.psd, twin.speed_kmh, twin.irregularity_seed) == \
            (r.vehicle, r.psd, r.speed_kmh, r.irregularity_seed)
    assert len({r.irregularity_seed for r in runs}) == 2


def test_expansion_is_reproducible_and_seed_dependent():
    a = expand(SweepConfig(speeds_kmh=(250.0, 300.0), seeds_per_speed=1))
    b = expand(SweepConfig(speeds_kmh=(250.0, 300.0), seeds_per_speed=1))
    c = expand(SweepConfig(speeds_kmh=(250.0, 300.0), seeds_per_speed=1, seed=5))
    assert [r.to_dict() for r in a] == [r.to_dict() for r in b]
    assert [r.irregularity_seed for r in a] != [r.irregularity_seed for r in c]


def test_subset_keeps_twins_and_covers_several_defect_types():
    runs = expand(SweepConfig())
    small = subset(runs, limit=12, seed=1)
    ids = {r.run_id for r in small}
    defective = [r for r in small if r.defect is not None]
    assert len(defective) == 12
    assert all(r.twin in ids for r in defective)
    assert len({r.label for r in defective}) >= 2
    assert subset(runs, limit=12, seed=1) == small
    assert len([r for r in subset(runs, fraction=0.001, seed=1) if r.defect]) == \
        round(0.001 * sum(r.defect is not None for r in runs))


@pytest.mark.parametrize('mapping, message', [
    ({'vehicles': []}, 'vehicles: must not be empty'),
    ({'psds': ['swiss']}, "psds: 'swiss' is not one of"),
    ({'speeds_kmh': [500]}, r'speeds_kmh: values must lie in \[30, 400\]'),
    ({'sampling_hz': 8000}, r'sampling_hz: 8000.0 is not one of \[10000, 5000, 2500\]'),
    ({'defects': {'squat': {}}}, "defects: 'squat' is not one of"),
    ({'colour': 'red'}, r"sweep: unknown field\(s\) \['colour'\]"),
    ({'track': {'length_m': 50, 'defect_start_m': 60}}, 'defect_start_m'),
    ({'seeds_per_speed': 0}, 'seeds_per_speed: expected an integer >= 1'),
    ({'track': {'length_m': 40, 'defect_start_m': {'low': 6, 'high': 5}}}, r'high \(5.0\) must be > low'),
    ({'track': {'length_m': 40, 'defect_start_m': {'low': 6}}}, r"a range needs exactly the fields \['high', 'low'\]"),
    ({'track': {'length_m': 40, 'defect_start_m': {'low': 6, 'high': 41}}}, r'defect_start_m \(41.0\) must be inside'),
    ({'defects': {'fastener_looseness': {'rail': 'top'}}},
     r"defects.fastener_looseness.rail: 'top' is not one of \['both', 'left', 'right'\]"),
    ({'defects': {'rail_corrugation': {'rail': ['left', 'left']}}}, 'names a rail twice'),
])
def test_invalid_sweeps_name_the_field(mapping, message):
    with pytest.raises(ValueError, match=message):
        SweepConfig.from_mapping(mapping)


def test_subset_rejects_limit_and_fraction_together():
    with pytest.raises(ValueError, match='either limit or fraction'):
        subset(expand(SweepConfig(speeds_kmh=(300.0,), seeds_per_speed=1)), limit=1,
               fraction=0.5)


def test_the_plan_does_not_depend_on_the_order_of_the_defect_mapping():
    a = SweepConfig(speeds_kmh=(300.0,), seeds_per_speed=1,
                    defects={'fastener_looseness': {}, 'ca_mortar_disengagement': {}})
    b = SweepConfig(speeds_kmh=(300.0,), seeds_per_speed=1,
                    defects={'ca_mortar_disengagement': {}, 'fastener_looseness': {}})
    assert a.config_hash() == b.config_hash()
    assert [r.run_id for r in expand(a)] == [r.run_id for r in expand(b)]


@pytest.mark.parametrize('name, per_class, speeds', [('sweep_degree_medium.yaml', 27, 9),
                                                     ('sweep_degree_large.yaml', 42, 21),
                                                     ('sweep_degree_ca.yaml', 84, 21),
                                                     ('sweep_degree_corrugation.yaml', 26, 13),
                                                     ('sweep_degree_fastener_rails.yaml', 4, 2),
                                                     ('sweep_degree_fastener_one_rail.yaml', 42, 21),
                                                     ('sweep_degree_corrugation_short.yaml', 26, 13),
                                                     ('sweep_degree_ca_anywhere.yaml', 84, 21),
                                                     ('sweep_degree_ca_anywhere_test.yaml', 4, 2),
                                                     ('sweep_degree_ca_anywhere_test_flats.yaml', 4, 2),
                                                     ('sweep_degree_corrugation_test_flats.yaml', 4, 2),
                                                     ('sweep_degree_ca_anywhere_test_large.yaml', 24, 6),
                                                     ('sweep_degree_fastener_sides.yaml', 42, 21),
                                                     ('sweep_degree_fastener_settled.yaml', 42, 21),
                                                     ('sweep_degree_fastener_settled_flats.yaml', 42, 21)])
def test_the_shipped_degree_sweeps_have_the_runs_their_headers_promise(name, per_class, speeds):
    from pathlib import Path

    path = Path(__file__).resolve().parents[2] / 'src' / 'rail_bringup' / 'config' / name
    runs = expand(SweepConfig.from_file(path))
    # (the start is left out of the case: a sweep with a range of starts draws one per run)
    counts = collections.Counter((r.vehicle, r.label, repr(sorted((k, v) for k, v in r.defect.items() if k != 'start_m')))
                                 for r in runs if r.defect is not None)
    assert set(counts.values()) == {per_class}  # every defect case: speeds x seeds runs per vehicle
    assert {r.vehicle for r in runs} == {'CRH3', 'CRH2'}
    assert len({r.speed_kmh for r in runs}) == speeds and {275.0, 325.0} <= {r.speed_kmh for r in runs}
    assert all(r.twin is not None for r in runs if r.defect is not None)
    if name == 'sweep_degree_large.yaml':
        assert len(runs) == 3024
    if name == 'sweep_degree_ca.yaml':  # CA voids only: 2 vehicles x 21 speeds x 4 seeds x (20 + twin)
        assert len(runs) == 3528 and {r.label for r in runs} == {'normal', 'ca_mortar_disengagement'}
    if name.startswith('sweep_degree_ca_anywhere'):  # voids over one slab pitch, 3.5 m into slab 5 to slab 6
        starts = [r.defect['start_m'] for r in runs if r.defect]
        assert len(runs) == {'sweep_degree_ca_anywhere.yaml': 3528, 'sweep_degree_ca_anywhere_test.yaml': 168,
                             'sweep_degree_ca_anywhere_test_flats.yaml': 168,
                             'sweep_degree_ca_anywhere_test_large.yaml': 1008}[name]
        assert 36.0 <= min(starts) < 36.5 and 42.0 < max(starts) <= 42.5
    if name == 'sweep_degree_ca_anywhere_test_flats.yaml':  # the CA test sweep, half its runs with a flat wheel
        test = expand(SweepConfig.from_file(path.with_name('sweep_degree_ca_anywhere_test.yaml')))
        assert [(r.irregularity_seed, r.noise_seed, r.defect) for r in runs] == \
            [(r.irregularity_seed, r.noise_seed, r.defect) for r in test]
        assert 50 < sum(r.wheel_flat is not None for r in runs) < 110
    if name == 'sweep_degree_corrugation_test_flats.yaml':  # held-out speeds, new tracks, half with a flat
        train = expand(SweepConfig.from_file(path.with_name('sweep_degree_corrugation.yaml')))
        assert len(runs) == 232 and {r.speed_kmh for r in runs} == {275.0, 325.0}
        assert {r.irregularity_seed for r in runs}.isdisjoint({r.irregularity_seed for r in train})
        assert 80 < sum(r.wheel_flat is not None for r in runs) < 145
    if name == 'sweep_degree_ca_anywhere_test_large.yaml':  # only speeds the training split never sees
        trained = {r.speed_kmh for r in expand(SweepConfig.from_file(path.with_name('sweep_degree_ca_anywhere.yaml')))}
        assert {r.speed_kmh for r in runs} & (trained - {275.0, 325.0}) == set()
    if name == 'sweep_degree_fastener_rails.yaml':  # 2 vehicles x 2 speeds x 2 seeds x (15 x 3 rails + twin)
        assert len(runs) == 368 and {r.defect['rail'] for r in runs if r.defect} == {'both', 'left', 'right'}
    if name == 'sweep_degree_fastener_sides.yaml':  # 2 vehicles x 21 speeds x 2 seeds x (15 x 3 rails + twin)
        assert len(runs) == 3864 and all(r.axle_box_sides for r in runs)
        new = expand(SweepConfig.from_file(path.with_name('sweep_degree_fastener_sides_new.yaml')))
        assert len(new) == 736 and all(r.axle_box_sides for r in new)
        assert {r.irregularity_seed for r in new}.isdisjoint({r.irregularity_seed for r in runs})
    if name == 'sweep_degree_fastener_settled.yaml':  # the side sweep's grid, the defect 30 m into 64 m
        sides = expand(SweepConfig.from_file(path.with_name('sweep_degree_fastener_sides.yaml')))
        assert len(runs) == 3864 and all(r.axle_box_sides for r in runs)
        assert [(r.vehicle, r.speed_kmh, r.irregularity_seed, r.label) for r in runs] == \
            [(r.vehicle, r.speed_kmh, r.irregularity_seed, r.label) for r in sides]
        assert {r.track_length_m for r in runs} == {64.0}
        assert {r.defect['start_m'] - RUN_START_M for r in runs if r.defect} == {30.0}
    if name == 'sweep_degree_fastener_settled_flats.yaml':  # the settled sweep, half its runs with a flat wheel
        settled = expand(SweepConfig.from_file(path.with_name('sweep_degree_fastener_settled.yaml')))
        assert [(r.vehicle, r.speed_kmh, r.irregularity_seed, r.noise_seed, r.defect) for r in runs] == \
            [(r.vehicle, r.speed_kmh, r.irregularity_seed, r.noise_seed, r.defect) for r in settled]
        flat = [r for r in runs if r.wheel_flat]
        assert 1790 < len(flat) < 1990 and not any(r.wheel_flat for r in runs if r.defect is None)
        assert {r.wheel_flat['wheelset'] for r in flat} == {1, 2, 3, 4}
        assert {r.run_id for r in runs if not r.wheel_flat} <= {r.run_id for r in settled}
    if name == 'sweep_degree_fastener_one_rail.yaml':  # 2 vehicles x 21 speeds x 2 seeds x (15 x 2 rails + twin)
        assert len(runs) == 2604 and {r.defect['rail'] for r in runs if r.defect} == {'left', 'right'}
    if name == 'sweep_degree_corrugation_short.yaml':  # 2 vehicles x 13 speeds x 2 seeds x (7 x 2 + twin)
        assert len(runs) == 780 and {r.defect['length_m'] for r in runs if r.defect} == {6.0}
    if name == 'sweep_degree_corrugation.yaml':  # 2 vehicles x 13 speeds x 2 seeds x (7 x 4 + twin)
        assert len(runs) == 1508 and {r.label for r in runs} == {'normal', 'rail_corrugation'}
        corrugations = [r.defect for r in runs if r.defect is not None]
        assert {d['wavelength_m'] for d in corrugations} == {0.12, 0.13, 0.14, 0.15}
        # longer than the 12 m degree span that starts 1 m before the defect: the span sees no end
        assert min(d['length_m'] for d in corrugations) > 12.0 - 1.0


def test_a_list_of_rails_gives_a_defect_case_per_rail_and_one_rail_keeps_the_plan():
    one = SweepConfig(speeds_kmh=(300.0,), seeds_per_speed=1, vehicles=('CRH3',), psds=('chinese_hsr',),
                      defects={'fastener_looseness': {'count': [3, 5], 'rail': 'both'}})
    three = SweepConfig(speeds_kmh=(300.0,), seeds_per_speed=1, vehicles=('CRH3',), psds=('chinese_hsr',),
                        defects={'fastener_looseness': {'count': [3, 5], 'rail': ['both', 'left', 'right']}})
    runs1, runs3 = expand(one), expand(three)
    cases = [(r.defect['count'], r.defect['rail']) for r in runs3 if r.defect is not None]
    assert sorted(cases) == sorted((c, rail) for c in (3, 5) for rail in ('both', 'left', 'right'))
    assert len({r.twin for r in runs3 if r.defect is not None}) == 1  # one healthy twin for all six
    # the 'both' runs of the three-rail sweep are the one-rail sweep's cases on the same track
    both = {r.run_id: r for r in runs3 if r.defect is not None and r.defect['rail'] == 'both'}
    assert set(both) == {r.run_id for r in runs1 if r.defect is not None}
    assert {r.irregularity_seed for r in runs3} == {r.irregularity_seed for r in runs1}


def test_a_range_of_defect_starts_draws_each_run_its_own_start_and_keeps_the_twins():
    """A CA void or fastener group can be placed anywhere against the slabs: each defective run
    draws its start (seeded, uniform in [low, high]); the healthy twins and their irregularity
    are those of the sweep with one start."""
    base = {'name': 'starts', 'vehicles': ['CRH3'], 'psds': ['chinese_hsr'], 'speeds_kmh': [300, 310],
            'seeds_per_speed': 2, 'defects': {'ca_mortar_disengagement': {'length_m': [1.3, 3.25]}}}
    fixed = SweepConfig.from_mapping({**base, 'track': {'length_m': 40, 'defect_start_m': 6}})
    ranged = SweepConfig.from_mapping({**base, 'track': {'length_m': 40, 'defect_start_m': {'low': 6, 'high': 12.5}}})
    a, b = expand(ranged), expand(ranged)
    assert a == b
    starts = [r.defect['start_m'] for r in a if r.defect]
    assert len(starts) == 8 and len(set(starts)) == 8
    assert all(36.0 <= s <= 42.5 for s in starts)  # RUN_START_M + [low, high]
    assert {r.defect['start_m'] for r in expand(fixed) if r.defect} == {36.0}
    twins = lambda runs: [(r.run_id, r.irregularity_seed) for r in runs if r.defect is None]  # noqa: E731
    assert twins(a) == twins(expand(fixed))
    assert ranged.config_hash() != fixed.config_hash()
    # a sweep with one start serialises as before the range existed (its datasets keep their hash)
    assert 'defect_start_range_m' not in fixed.to_dict()
    assert ranged.to_dict()['defect_start_range_m'] == [6.0, 12.5]


def test_axle_box_sides_are_a_sweep_option_that_leaves_sweeps_without_them_as_they_were():
    base = {'name': 'sides', 'vehicles': ['CRH3'], 'psds': ['chinese_hsr'], 'speeds_kmh': [300],
            'seeds_per_speed': 1, 'defects': {'fastener_looseness': {'count': [2], 'rail': 'left'}}}
    plain = SweepConfig.from_mapping(base)
    sides = SweepConfig.from_mapping({**base, 'axle_box_sides': True})
    assert 'axle_box_sides' not in plain.to_dict()
    assert SweepConfig.from_mapping({**base, 'axle_box_sides': False}).config_hash() == plain.config_hash()
    assert sides.config_hash() != plain.config_hash()
    runs, runs_sides = expand(plain), expand(sides)
    # the same runs (ids, seeds, tracks), told to store the axle boxes too
    assert [r.run_id for r in runs] == [r.run_id for r in runs_sides]
    assert all(r.axle_box_sides for r in runs_sides) and not any(r.axle_box_sides for r in runs)
    assert 'axle_box_sides' not in runs[0].to_dict()
    assert RunSpec.from_dict(runs_sides[1].to_dict()) == runs_sides[1]
    with pytest.raises(ValueError, match='axle_box_sides: must be true or false'):
        SweepConfig.from_mapping({**base, 'axle_box_sides': 'yes'})


def test_wheel_flats_put_a_seeded_flat_wheel_on_a_share_of_the_defective_runs_and_none_on_the_twins():
    base = {'name': 'flats', 'vehicles': ['CRH3', 'CRH2'], 'psds': ['chinese_hsr'],
            'speeds_kmh': [250, 300, 350], 'seeds_per_speed': 2, 'track': {'length_m': 40, 'defect_start_m': 6},
            'defects': {'fastener_looseness': {'count': list(range(1, 16)), 'rail': ['left', 'right']}}}
    plain = SweepConfig.from_mapping(base)
    flats = SweepConfig.from_mapping({**base, 'wheel_flats': {
        'fraction': 0.5, 'length_mm': {'low': 30, 'high': 80}, 'depth_mm': 0.08, 'wheelsets': [2, 3]}})
    runs, flat_runs = expand(plain), expand(flats)
    assert expand(flats) == flat_runs                                  # seeded
    assert 'wheel_flats' not in plain.to_dict() and flats.config_hash() != plain.config_hash()
    assert SweepConfig.from_mapping({**base, 'wheel_flats': None}).config_hash() == plain.config_hash()
    # the same tracks, twins and noise; a flat changes a run's id only where it has one
    for r, f in zip(runs, flat_runs):
        assert (r.irregularity_seed, r.noise_seed, r.defect, r.twin) == (f.irregularity_seed, f.noise_seed,
                                                                         f.defect, f.twin)
        assert (r.run_id == f.run_id) == (f.wheel_flat is None)
    assert not any(r.wheel_flat for r in flat_runs if r.defect is None)
    drawn = [r.wheel_flat for r in flat_runs if r.wheel_flat]
    n_defective = sum(r.defect is not None for r in flat_runs)           # 360
    assert abs(len(drawn) - 0.5 * n_defective) < 3 * (0.25 * n_defective) ** 0.5   # binomial, 3 sigma
    assert {d['wheelset'] for d in drawn} == {2, 3} and {d['side'] for d in drawn} == {'left', 'right'}
    assert all(30 <= d['length_mm'] <= 80 and d['depth_mm'] == 0.08 for d in drawn)
    # each is a valid simulator defect, and a run simulates it with its track defect
    from rail_sim.defects import WheelFlat, parse_defect
    with_flat = next(r for r in flat_runs if r.wheel_flat)
    assert isinstance(parse_defect(with_flat.wheel_flat), WheelFlat)
    assert [d['type'] for d in with_flat.simulation_defects()] == ['fastener_looseness', 'wheel_flat']
    assert RunSpec.from_dict(with_flat.to_dict()) == with_flat
    assert 'wheel_flat' not in runs[1].to_dict()


@pytest.mark.parametrize('flats, message', [
    ({'fraction': 0}, r'wheel_flats.fraction: must be in \(0, 1\]'),
    ({'fraction': 1.5}, r'wheel_flats.fraction: must be in \(0, 1\]'),
    ({'length_mm': {'low': 80, 'high': 30}}, r'wheel_flats.length_mm: must lie in \(0.0, 200.0\]'),
    ({'depth_mm': {'low': 0.1}}, r"wheel_flats.depth_mm: a range needs exactly the fields \['high', 'low'\]"),
    ({'wheelsets': [0]}, r'wheel_flats.wheelsets: expected an integer >= 1'),
    ({'size': 3}, r"wheel_flats: unknown field\(s\) \['size'\]"),
    ([1, 2], r'wheel_flats: expected a mapping')])
def test_invalid_wheel_flats_name_the_field(flats, message):
    with pytest.raises(ValueError, match=message):
        SweepConfig.from_mapping({'name': 'x', 'wheel_flats': flats})
