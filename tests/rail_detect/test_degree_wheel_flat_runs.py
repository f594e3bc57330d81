"""Degree models record how many of their training runs had a flat wheel (the estimator's choice
of model on a vehicle with a flat wheelset rests on it)."""
from __future__ import annotations

from dataclasses import replace

import numpy as np
import pytest

from rail_detect.degree_data import DegreeSpanConfig, build_degree_data, held_out_split, wheel_flat_runs
from rail_detect.degree_pipeline import DegreeTrainSettings, build_model, stage2_metadata, with_wheel_flat_runs
from rail_sim.dataset.factory import generate
from rail_sim.dataset.store import Dataset
from rail_sim.dataset.sweep import SweepConfig

FLATS = {
    "name": "degree_tiny_flats", "seed": 11, "vehicles": ["CRH3"], "psds": ["chinese_hsr"],
    "speeds_kmh": [250, 300, 350], "seeds_per_speed": 1, "sampling_hz": 2500,
    "track": {"length_m": 32, "defect_start_m": 4}, "healthy_twins": True,
    "defects": {"ca_mortar_disengagement": {"length_m": [3.25]}},
    "wheel_flats": {"fraction": 0.5, "length_mm": {"low": 40, "high": 60}, "depth_mm": {"low": 0.1, "high": 0.3}},
}
SPAN = DegreeSpanConfig(span_length_m=8.0, span_before_m=1.0, samples=256, noise_percent=0.0)


@pytest.fixture(scope="module")
def flat_dataset(tmp_path_factory):
    out = tmp_path_factory.mktemp("flats") / "degree_tiny_flats"
    generate(SweepConfig.from_mapping(FLATS), out, workers=1, progress=False, shard_size=4)
    return out


def test_the_count_is_that_of_the_runs_whose_vehicle_had_a_flat_wheel(flat_dataset):
    with Dataset(flat_dataset) as ds:
        specs = [s for s in ds.specs if s.label == "ca_mortar_disengagement"]
    truth = sum(s.wheel_flat is not None for s in specs)
    assert 0 < truth < len(specs)                        # the seeded half: some, not all
    assert wheel_flat_runs(flat_dataset, [s.run_id for s in specs]) == truth
    assert wheel_flat_runs(flat_dataset, [s.run_id for s in specs if s.wheel_flat is None]) == 0
    with pytest.raises(ValueError, match="in none of the datasets"):
        wheel_flat_runs(flat_dataset, ["no-such-run"])


def test_a_stage2_model_file_records_its_training_runs_with_a_flat_and_an_older_file_gets_it_again(flat_dataset):
    data = build_degree_data(flat_dataset, "ca_void", SPAN, progress=False)
    train, test = held_out_split(data, [300.0])
    tr = data.subset(train)
    st = DegreeTrainSettings(width=4, fc_dims=(16, 8))
    model = build_model("proposed", "ca_void", 4, st).eval()
    meta = stage2_metadata(model, tr, "CRH3", {"n_train": len(tr), "test_speeds_kmh": [300.0]}, st)
    with Dataset(flat_dataset) as ds:
        by_id = {s.run_id: s for s in ds.specs}
    expected = sum(by_id[r].wheel_flat is not None for r in tr.run_id)
    assert meta.extra["wheel_flat_runs"] == expected
    older = replace(meta, extra={k: v for k, v in meta.extra.items() if k != "wheel_flat_runs"})
    assert with_wheel_flat_runs(older).extra["wheel_flat_runs"] == expected
    wrong = replace(older, metrics={**older.metrics, "n_train": len(tr) + 1})
    with pytest.raises(ValueError, match="n_train"):
        with_wheel_flat_runs(wrong)
    assert np.all(np.isin(tr.run_id, list(by_id)))
