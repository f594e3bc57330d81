"""Deep embedded validation against closed forms on Gaussian domains (You et al., ICML 2019)."""
import numpy as np
import pytest
from scipy.stats import norm

from rail_detect.transfer_selection import choose_by_dev, deep_embedded_validation, density_ratio, dev_risk

MU = np.array([0.8, 0.0])  # the target's shift; both domains N(., I_2)


def _domains(n, seed):
    rng = np.random.default_rng(seed)
    return rng.standard_normal((n, 2)), rng.standard_normal((n, 2)) + MU


def test_density_ratio_recovers_the_gaussian_ratio():
    zs, zt = _domains(4000, 0)
    w = density_ratio(zs, zt, seed=1)
    exact = np.exp(zs @ MU - MU @ MU / 2)  # p_t / p_s of two unit-covariance Gaussians
    assert np.corrcoef(np.log(w), np.log(exact))[0, 1] > 0.99
    assert np.median(np.abs(w / exact - 1)) < 0.1
    assert w.mean() == pytest.approx(1.0, abs=0.05)  # E_s[w] = 1


def test_dev_reads_the_target_risk_that_the_source_validation_misses():
    zs, zt = _domains(4000, 2)
    loss = (zs[:, 0] > 1.0).astype(float)  # a model that errs beyond x0 = 1
    est = deep_embedded_validation(zs, loss, zt, seed=3)
    assert est.source_risk == pytest.approx(norm.sf(1.0), abs=0.015)  # 0.159
    assert est.risk == pytest.approx(norm.sf(1.0 - MU[0]), abs=0.04)  # the target's 0.421
    assert 0.2 * len(zs) < est.effective_sample_size < len(zs)


def test_the_control_variate_is_exact_for_a_constant_loss_and_lowers_the_spread():
    zs, zt = _domains(500, 4)
    w = density_ratio(zs, zt)
    assert dev_risk(np.full(len(w), 0.3), w).risk == pytest.approx(0.3, abs=1e-12)
    assert dev_risk(np.r_[0.0, 1.0, 1.0, 0.0], np.ones(4)).risk == pytest.approx(0.5)  # no shift: the mean
    # degenerate weights can push the control variate out of the losses' range: the risk is clipped to it
    wv = np.r_[0.5, 0.1, 0.1, 0.1]  # mean 0.2, where E_s[w] = 1
    e = dev_risk(np.r_[1.0, 0.0, 0.0, 0.0], wv)
    wl = wv * np.r_[1.0, 0, 0, 0]
    eta = -np.cov(wl, wv)[0, 1] / np.var(wv, ddof=1)  # -1.25
    assert e.raw_risk == pytest.approx(wl.mean() + eta * wv.mean() - eta) == pytest.approx(1.125)
    assert e.risk == 1.0
    plain, dev = [], []
    for s in range(20):
        zs, zt = _domains(500, 100 + s)
        e = deep_embedded_validation(zs, (zs[:, 0] > 1.0).astype(float), zt, seed=s)
        plain.append(e.weighted_risk)
        dev.append(e.risk)
    assert np.std(dev) < np.std(plain)
    assert abs(np.mean(dev) - norm.sf(0.2)) < 0.03


def test_choose_by_dev_picks_the_model_that_reads_the_target_better():
    # two models with the same source error (0.159): one errs where the target lies, one where it does not
    zs, zt = _domains(3000, 5)
    toward, away = (zs[:, 0] > 1.0).astype(float), (zs[:, 0] < -1.0).astype(float)
    name, est = choose_by_dev({"toward": (zs, toward, zt), "away": (zs, away, zt)}, seed=6)
    assert name == "away"
    assert est["away"].risk == pytest.approx(norm.cdf(-1.0 - MU[0]), abs=0.03)  # 0.036
    assert abs(est["toward"].source_risk - est["away"].source_risk) < 0.03


def test_bad_inputs_name_the_argument():
    zs, zt = _domains(50, 7)
    with pytest.raises(ValueError, match="source_features must be a 2-D array"):
        density_ratio(zs[:, 0], zt)
    with pytest.raises(ValueError, match="the same features"):
        density_ratio(zs, zt[:, :1])
    with pytest.raises(ValueError, match="n_folds must be an int in 2..50"):
        density_ratio(zs, zt, n_folds=1)
    with pytest.raises(ValueError, match="C must be"):
        density_ratio(zs, zt, C=0.0)
    with pytest.raises(ValueError, match="target_features must be finite"):
        density_ratio(zs, np.full_like(zt, np.nan))
    with pytest.raises(ValueError, match="one length"):
        dev_risk(np.zeros(3), np.ones(4))
    with pytest.raises(ValueError, match="at least one"):
        choose_by_dev({})
