"""CRTS II track building blocks: Ritz rail modes, fastener grid, slab plate modes, CA-mortar supports."""
import numpy as np
import pytest
import scipy.linalg

from rail_sim.track import (SlabLibrary, TrackParameters, build_segment, build_slab_modes, mortar_grid,
                            rail_modal_properties, rail_mode_count, sine_shapes, slab_matrices)


def _quadrature_beam_matrices(EI, m, L, nm, n_gauss=400):
    """Mass / stiffness of the sine basis by Gauss quadrature of m int S S and EI int S'' S''."""
    g, w = np.polynomial.legendre.leggauss(n_gauss)
    x = (g + 1) * L / 2
    w = w * L / 2
    k = np.arange(1, nm + 1) * np.pi / L
    S = np.sin(np.outer(x, k))
    S2 = -S * k ** 2
    return m * (S * w[:, None]).T @ S, EI * (S2 * w[:, None]).T @ S2


def test_ritz_rail_modes_are_exact_for_a_simply_supported_beam():
    p = TrackParameters()
    L, nm = 39.0, 40
    M, K = _quadrature_beam_matrices(p.rail.EI_vertical, p.rail.mass_per_m, L, nm)
    om2_numeric = scipy.linalg.eigh(K, M, eigvals_only=True)
    mass, stiff = rail_modal_properties(p, L, nm)
    om2_exact = (p.rail.EI_vertical / p.rail.mass_per_m) * (np.arange(1, nm + 1) * np.pi / L) ** 4
    np.testing.assert_allclose(stiff[0] / mass[0], om2_exact, rtol=1e-12)
    np.testing.assert_allclose(np.sort(om2_numeric), om2_exact, rtol=1e-9)
    # generalized masses and stiffnesses are the diagonal of the quadrature matrices
    np.testing.assert_allclose(np.diag(M), mass[0], rtol=1e-9)
    np.testing.assert_allclose(np.diag(K), stiff[0], rtol=1e-9)


def test_highest_rail_mode_is_the_pinned_pinned_frequency_for_one_mode_per_fastener():
    # NM = L / a: the shortest half-wavelength is the fastener spacing, f = (pi/a)^2 sqrt(EI/m) / 2pi
    p = TrackParameters()
    seg = build_segment(p, 0, 6, SlabLibrary(p))
    f_top = np.sqrt(seg.rail_stiff[0, -1] / seg.rail_mass[0, -1]) / (2 * np.pi)
    assert seg.n_modes == 60 == rail_mode_count(p, 6)
    assert f_top == pytest.approx(1229.0, rel=2e-3)   # physics-facts §6.3


def test_fastener_grid_makes_the_uniform_fastener_term_diagonal():
    p = TrackParameters()
    seg = build_segment(p, 3, 5, SlabLibrary(p))
    StS = seg.fastener_S.T @ seg.fastener_S
    nf = seg.n_fasteners
    expected = np.full(seg.n_modes, nf / 2.0)
    expected[-1] = nf          # DST-II: the mode with k = NF is +-1 at every fastener
    np.testing.assert_allclose(np.diag(StS), expected, rtol=1e-10)
    assert np.abs(StS - np.diag(np.diag(StS))).max() < 1e-9 * nf
    assert seg.x0_m == pytest.approx(3 * 6.5)
    np.testing.assert_allclose(np.diff(seg.fastener_x), 0.65)


def test_free_free_slab_plate_modes():
    p = TrackParameters().slab
    modes = build_slab_modes(p)
    f = np.sqrt(modes.omega2) / (2 * np.pi)
    assert np.all(f[:3] < 0.01)                       # bounce, pitch, roll rigid-body modes
    # first bending: beam value 19.5 Hz (physics-facts §6.5) times 1/sqrt(1 - nu^2) for a plate strip
    assert f[3] == pytest.approx(19.5 / np.sqrt(1 - p.poisson ** 2), rel=0.03)
    # mass normalisation: int rho h psi_i psi_j = delta_ij (midpoint rule on a fine grid)
    xe, ye, area = mortar_grid(p, fine=True)
    Psi = modes.shape(xe, ye)
    G = p.density * p.thickness_m * area * Psi.T @ Psi
    np.testing.assert_allclose(G, np.eye(G.shape[0]), atol=5e-3)   # midpoint-rule error


def test_slab_bounce_on_ca_mortar_and_void_removes_support():
    p = TrackParameters().slab
    modes = build_slab_modes(p)
    K, C, mass = slab_matrices(modes)
    f = np.sqrt(np.linalg.eigvalsh(K[:-1, :-1])) / (2 * np.pi)
    # rigid slab bounce sqrt(k A / m) = 213.5 Hz (physics-facts §2.2)
    f_bounce = np.sqrt(p.mortar_k_vertical * p.length_m * p.width_m / p.mass) / (2 * np.pi)
    assert f_bounce == pytest.approx(213.5, rel=2e-3)
    assert f[0] == pytest.approx(f_bounce, rel=0.01)
    # fine and coarse grids represent the same continuous support
    Kf, _, _ = slab_matrices(modes, fine=True)
    assert np.abs(Kf - K).max() < 0.02 * np.abs(K).max()
    # a full-width void over 2 m removes that share of the bounce stiffness and lateral support
    xe, ye, area = mortar_grid(p, fine=True)
    w = np.where((xe > 2.0) & (xe < 4.0), 0.0, 1.0)
    Kv, Cv, _ = slab_matrices(modes, w, fine=True)
    share = 1 - ((xe > 2.0) & (xe < 4.0)).mean()
    assert Kv[-1, -1] == pytest.approx(K[-1, -1] * share, rel=0.02)
    assert Kv[0, 0] - modes.omega2[0] == pytest.approx((K[0, 0] - modes.omega2[0]) * share, rel=0.03)
    assert np.all(np.linalg.eigvalsh(Cv[:-1, :-1]) > -1e-9)


def test_bad_parameters_raise():
    with pytest.raises(ValueError, match="modes_per_fastener"):
        TrackParameters(modes_per_fastener=1.5)
    p = TrackParameters()
    with pytest.raises(ValueError, match="n_slabs"):
        build_segment(p, 0, 0, SlabLibrary(p))
    with pytest.raises(ValueError, match="support_weight"):
        slab_matrices(build_slab_modes(p.slab), np.ones(3))


def test_sine_shapes_vanish_at_segment_ends():
    S = sine_shapes(np.array([0.0, 52.0]), 52.0, 30)
    assert np.abs(S).max() < 1e-12


def test_rigid_slab_modes_are_bounce_pitch_roll_whatever_basis_eigh_returns(monkeypatch):
    """The three rigid modes are degenerate (omega = 0): LAPACK may return any basis of them
    (it differs between CPUs and thread counts). The modes must not depend on that choice."""
    p = TrackParameters().slab
    plain = build_slab_modes(p)
    rot = np.linalg.qr(np.random.default_rng(7).standard_normal((3, 3)))[0]
    eigh = scipy.linalg.eigh

    def rotated_eigh(K, M):
        om2, vec = eigh(K, M)
        vec = vec.copy()
        vec[:, :3] = vec[:, :3] @ rot
        return om2, vec

    monkeypatch.setattr(scipy.linalg, "eigh", rotated_eigh)
    turned = build_slab_modes(p)
    np.testing.assert_allclose(turned.coeffs, plain.coeffs, atol=1e-12 * np.abs(plain.coeffs).max())
    # bounce is uniform, pitch linear in x, roll linear in y, each mass-normalised
    x = np.array([0.3, p.length_m / 2, p.length_m - 0.3, 1.0])
    y = np.array([-1.0, 0.0, 1.0, 0.5])
    s = plain.shape(x, y)
    np.testing.assert_allclose(s[:, 0], 1.0 / np.sqrt(p.mass), rtol=1e-9)
    off = x[[0, 2, 3]] - p.length_m / 2
    np.testing.assert_allclose(s[[0, 2, 3], 1] / off, s[0, 1] / off[0], rtol=1e-6)
    np.testing.assert_allclose(s[:, 2][[0, 2, 3]] / y[[0, 2, 3]], s[0, 2] / y[0], rtol=1e-6)
    assert s[2, 1] > 0 and s[2, 2] > 0


def test_a_slab_with_a_void_keeps_the_intact_support_outside_it():
    """A slab that gets a void must not change its support anywhere else: the voided slab's
    matrices are the intact slab's minus the lost share of the voided elements, exactly linear in
    the support weight (intact slabs were once integrated on the coarse grid, whose support
    differs from the fine one's, so every voided slab also changed grids)."""
    p = TrackParameters()
    K0, C0, _, void0 = SlabLibrary(p).for_slab(5)
    assert not void0
    x0 = 5 * p.slab.pitch_m

    def voided(keep):
        lib = SlabLibrary(p, lambda x, y: np.where((x >= x0 + 3.5) & (x < x0 + 3.825), keep, 1.0))
        K, C, _, void = lib.for_slab(5)
        assert void
        return K, C

    K_void, C_void = voided(0.0)
    assert np.abs(K_void - K0).max() > 1e-3 * np.abs(K0 - np.diag(np.diag(K0))).max()
    for keep in (0.9, 0.999):
        K, C = voided(keep)
        np.testing.assert_allclose(K - K0, (1 - keep) * (K_void - K0), rtol=0, atol=1e-11 * np.abs(K0).max())
        np.testing.assert_allclose(C - C0, (1 - keep) * (C_void - C0), rtol=0, atol=1e-11 * np.abs(C0).max())


def test_a_nearly_full_void_differs_from_its_healthy_twin_by_its_lost_support_alone():
    """Axle-box response against the healthy twin: a 0.325 m void keeping 99.9 % of its mortar
    differs 1000 times less than the full void (linear in the lost support), not by a fixed
    offset from the slab's support grid."""
    from rail_sim.simulate import SimulationConfig, simulate

    base = dict(vehicle='CRH3', speed_kmh=300.0, length_m=30.0, start_m=30.0, psd='chinese_hsr',
                irregularity_seed=101)
    ref = simulate(SimulationConfig(**base)).acc_vertical

    def diff(residual):
        void = dict(type='ca_mortar_disengagement', start_m=36.0, length_m=0.325, residual_stiffness=residual)
        return np.linalg.norm(simulate(SimulationConfig(**base, defects=(void,))).acc_vertical - ref)

    full, nearly = diff(0.0), diff(0.999)
    assert full > 1.0
    assert nearly < 3e-3 * full
