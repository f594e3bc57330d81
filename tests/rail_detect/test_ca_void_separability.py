"""CA-void separability: the shift search against a direct loop, and the slab-joint near twins."""
import json

import numpy as np
import pytest

from rail_detect.ca_void_separability import (SeparabilityConfig, analyse, main, relative_difference,
                                              shift_distances, template_read)


def _brute_force(query, templates, margin, samples):
    a = query[..., margin:margin + samples]
    best = []
    for t in templates:
        d = [((t[..., margin + k:margin + k + samples] - a) ** 2).sum() for k in range(-margin, margin + 1)]
        best.append((min(d), int(np.argmin(d)) - margin))
    return np.array([b[0] for b in best]), np.array([b[1] for b in best])


def test_shift_distances_equal_a_direct_loop_over_shifts():
    rng = np.random.default_rng(3)
    margin, samples = 7, 40
    templates = rng.normal(size=(5, 4, 2, samples + 2 * margin))
    query = rng.normal(size=(4, 2, samples + 2 * margin))
    d2, k = shift_distances(query, templates, margin, samples)
    d2_ref, k_ref = _brute_force(query, templates, margin, samples)
    np.testing.assert_allclose(d2, d2_ref, rtol=1e-9, atol=1e-9)
    np.testing.assert_array_equal(k, k_ref)


def test_a_shifted_copy_is_found_at_its_shift_and_read_as_its_length():
    rng = np.random.default_rng(4)
    margin, samples = 10, 60
    n = samples + 2 * margin
    templates = rng.normal(size=(6, 4, 2, n))
    # the query's span is template 2's span moved 6 samples later, plus a little noise
    query = np.zeros((4, 2, n))
    query[..., margin:margin + samples] = templates[2][..., margin + 6:margin + 6 + samples]
    query += 1e-3 * rng.normal(size=query.shape)
    d2, k = shift_distances(query, templates, margin, samples)
    assert int(np.argmin(d2)) == 2 and k[2] == 6
    lengths = np.array([0.325, 0.65, 0.975, 1.3, 1.625, 1.95])
    assert template_read(query[None], templates, lengths, margin, samples, progress=False)[0] == 0.975


def test_shift_distances_name_the_shapes_that_do_not_fit():
    with pytest.raises(ValueError, match="query shape"):
        shift_distances(np.zeros((4, 2, 50)), np.zeros((3, 4, 1, 50)), 5, 40)
    with pytest.raises(ValueError, match="margin"):
        shift_distances(np.zeros((4, 2, 50)), np.zeros((3, 4, 2, 50)), 6, 40)


def test_relative_difference_is_the_norm_ratio_of_the_centred_span():
    rng = np.random.default_rng(5)
    a, b = rng.normal(size=(2, 3, 4, 2, 30))
    got = relative_difference(a, b, 5, 20)
    want = [np.linalg.norm(b[i][..., 5:25] - a[i][..., 5:25]) / np.linalg.norm(a[i][..., 5:25]) for i in range(3)]
    np.testing.assert_allclose(got, want)


def test_config_names_bad_fields():
    with pytest.raises(ValueError, match="seeds"):
        SeparabilityConfig(seeds=(1, 1))
    with pytest.raises(ValueError, match="start_step_m"):
        SeparabilityConfig(start_step_m=0.0)


def test_the_slab_joint_pair_is_a_near_twin_and_a_fastener_pair_is_not():
    """Voids starting 3.5 m into a slab (as sweep_degree_ca.yaml): 2.925 m ends 0.025 m before the
    slab end and 3.25 m adds the joint and 0.25 m of the next slab, short of its first fastener;
    2.6 -> 2.925 m takes the support from under the slab's last fastener (6.175 m)."""
    cfg = SeparabilityConfig(n_starts=1, lengths_m=(2.6, 2.925, 3.25))
    res = analyse(cfg, progress=False)
    contrast = np.asarray(res["contrast"])[0]
    assert contrast[1] < 0.15          # 2.925 -> 3.25 m
    assert contrast[0] > 3 * contrast[1]  # 2.6 -> 2.925 m
    assert res["starts_in_slab_m"] == pytest.approx([3.5])
    assert res["summary"]["pairs"] == 2 and res["summary"]["template_cases"] == 3


def test_command_line_writes_the_report_and_plot(tmp_path):
    assert main(["--out", str(tmp_path), "--n-starts", "1", "--lengths", "1.3", "1.625"]) == 0
    res = json.loads((tmp_path / "separability.json").read_text())
    assert np.asarray(res["contrast"]).shape == (1, 1)
    assert "template reading" in (tmp_path / "separability.md").read_text()
    assert (tmp_path / "separability.png").stat().st_size > 0
