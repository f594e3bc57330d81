"""CRTS II slab ballastless track: modal rails, discrete fasteners, modal slabs on discrete CA-mortar supports.

Coordinates follow REP-103 (x forward, y left, z up). A *segment* is a stretch of track of ``n_slabs``
slabs that starts at a slab joint (global mileage ``x0_m``). Inside it:

* each rail (0 = left, y > 0; 1 = right) is an Euler-Bernoulli beam in vertical bending (Z), lateral
  bending (Y) and torsion (T, about the shear centre), expanded in simply supported sine modes
  ``S_k(x) = sin(k pi x / L)``, k = 1..NM (Ritz method). Modal mass ``m L / 2``, modal stiffness
  ``EI (k pi / L)^4 L / 2`` (bending) and ``GK (k pi / L)^2 L / 2`` (torsion) are exact for this basis;
* fasteners sit at ``(f + 1/2) a`` (a = 0.65 m), 10 per 6.5 m slab pitch; on this grid the sine modes are
  discretely orthogonal (DST-II), so the uniform linear fastener term ``sum_f S_k(x_f) S_j(x_f)`` is the
  diagonal ``D_k`` exactly (checked when the segment is built);
* each slab is a free-free Kirchhoff plate expanded in products of free-free beam functions (Zhai's choice:
  rigid translation/rotation plus the free-free bending shapes in x and y), reduced to its mass-normalised
  plate modes, plus one rigid lateral translation. The CA mortar is a grid of discrete support springs
  (100 x 40 per slab, under every slab, so a healthy twin differs from a voided run by the void
  alone); a voided element carries no force.
  Because the mortar is linear the support grid enters as the exact modal matrices
  ``Psi_e^T diag(k_e A_e) Psi_e`` (and the same for damping), so the fine grid costs nothing per step;
* the base is rigid.
"""
from __future__ import annotations

from dataclasses import dataclass, field
from typing import Callable, Optional, Sequence

import numpy as np
import scipy.linalg

__all__ = ['RailParameters', 'FastenerParameters', 'SlabParameters', 'TrackParameters', 'rail_mode_count', 'rail_modal_properties', 'rail_mode_frequencies_hz', 'sine_shapes', 'SlabModes', 'build_slab_modes', 'mortar_grid', 'slab_matrices', 'LooseFastener', 'TrackSegment', 'SlabLibrary', 'build_segment', 'fastener_positions']


@dataclass(frozen=True)
class RailParameters:
    """CHN60 rail (physics-facts §2.1). SI units."""

    E: float = 2.059e11          # Pa [V Zhai et al. 2004 via TTB-2D]
    G: float = 7.9e10            # Pa [V SV 2020:6878252]
    density: float = 7860.0      # kg/m^3
    mass_per_m: float = 60.64    # kg/m [V]
    I_vertical: float = 3.217e-5  # m^4, vertical bending [V]
    I_lateral: float = 5.24e-6    # m^4, lateral bending [K]
    GK: float = 1.9587e5         # N m^2 / rad torsional stiffness [V SV 2019:2015465]
    I_polar: float = 3.741e-5    # m^4 polar inertia (torsional mass rho I0) [K]
    head_height_m: float = 0.126  # shear centre -> rail top (contact) [K: CHN60 176 mm high]
    foot_height_m: float = 0.050  # shear centre -> rail foot (fastener lateral force) [K]
    rail_half_spacing_m: float = 0.75275  # (1.435 + 0.0705)/2, rail centre line from track centre

    @property
    def EI_vertical(self) -> float:
        return self.E * self.I_vertical

    @property
    def EI_lateral(self) -> float:
        return self.E * self.I_lateral

    @property
    def torsional_inertia(self) -> float:
        """rho I0 in kg m (rotary inertia per metre)."""
        return self.density * self.I_polar


@dataclass(frozen=True)
class FastenerParameters:
    """WJ-8-type fastener on CRTS II (physics-facts §2.2/2.3). Per rail seat."""

    spacing_m: float = 0.65
    k_vertical: float = 60e6     # N/m [V SV 2019:1212069 T2]
    c_vertical: float = 47.7e3   # N s/m [V same]
    k_lateral: float = 30e6      # N/m [V Ye et al. 2022 T2; range 15-30 MN/m]
    c_lateral: float = 60e3      # N s/m [K: range 50-150 kN s/m]
    pad_width_m: float = 0.15    # rail-foot width: torsional pad stiffness k_v w^2/12 [K]
    # refined (spring-rod) model, used only where looseness is simulated
    clamp_force_n: float = 18e3  # two spring rods x 9 kN preload [K, WJ-8 nominal]
    k_clip: float = 2.0e6        # N/m vertical stiffness of the two rods together [K]
    lateral_residual: float = 0.2  # share of lateral stiffness that does not depend on clamping [K]

    @property
    def k_torsion(self) -> float:
        return self.k_vertical * self.pad_width_m ** 2 / 12.0

    @property
    def c_torsion(self) -> float:
        return self.c_vertical * self.pad_width_m ** 2 / 12.0


@dataclass(frozen=True)
class SlabParameters:
    """CRTS II track slab on CA mortar (physics-facts §2.2)."""

    length_m: float = 6.45
    width_m: float = 2.55
    thickness_m: float = 0.20
    pitch_m: float = 6.5           # slab + joint; 10 fasteners at 0.65 m per slab
    density: float = 2500.0
    E: float = 3.9e10
    poisson: float = 0.2           # concrete [K]
    n_beam_x: int = 6              # free-free beam functions along x (incl. 2 rigid)
    n_beam_y: int = 3              # across (incl. 2 rigid)
    # CA mortar as Winkler modulus per unit area (physics-facts §2.2 units check)
    mortar_k_vertical: float = 9.0e8   # N/m^3
    mortar_c_vertical: float = 8.3e4   # N s/m^3
    mortar_k_lateral: float = 4.5e8    # N/m^3, ratio 0.5 of vertical as in Ye et al. 2022 [K]
    mortar_c_lateral: float = 2.1e4    # N s/m^3, ratio 0.25 as in Ye et al. 2022 [K]
    coarse_grid: tuple = (20, 10)
    fine_grid: tuple = (100, 40)

    @property
    def mass(self) -> float:
        return self.density * self.length_m * self.width_m * self.thickness_m

    @property
    def D(self) -> float:
        return self.E * self.thickness_m ** 3 / (12.0 * (1.0 - self.poisson ** 2))


@dataclass(frozen=True)
class TrackParameters:
    """All CRTS II parameters; defaults from physics-facts.md §2."""

    rail: RailParameters = field(default_factory=RailParameters)
    fastener: FastenerParameters = field(default_factory=FastenerParameters)
    slab: SlabParameters = field(default_factory=SlabParameters)
    modes_per_fastener: float = 1.0  # NM = round(factor * fasteners per segment); 1.0: half-wavelength >= a

    def __post_init__(self):
        nf = self.slab.pitch_m / self.fastener.spacing_m
        if abs(nf - round(nf)) > 1e-9:
            raise ValueError("slab.pitch_m must be a whole number of fastener.spacing_m")
        if not (0.1 <= self.modes_per_fastener <= 1.0):
            raise ValueError("modes_per_fastener must be in [0.1, 1.0] (the diagonal fastener term needs NM <= NF)")

    @property
    def fasteners_per_slab(self) -> int:
        return int(round(self.slab.pitch_m / self.fastener.spacing_m))


# --------------------------------------------------------------------------------------------------
# rails

def rail_mode_count(params: TrackParameters, n_slabs: int) -> int:
    """Number of sine modes: NM = modes_per_fastener x number of fasteners (half-wavelength L/NM >= a)."""
    nf = n_slabs * params.fasteners_per_slab
    return max(1, int(round(params.modes_per_fastener * nf)))


def rail_modal_properties(params: TrackParameters, length_m: float, n_modes: int):
    """Modal masses and stiffnesses of the simply supported rail, basis S_k = sin(k pi x / L).

    Returns
    -------
    mass : (3, NM) kg (Z, Y) and kg m^2 (T) generalized masses
    stiffness : (3, NM) generalized stiffnesses
    """
    r = params.rail
    kk = np.arange(1, n_modes + 1) * np.pi / length_m
    half = length_m / 2.0
    mass = np.empty((3, n_modes))
    stiff = np.empty((3, n_modes))
    mass[0] = r.mass_per_m * half
    mass[1] = r.mass_per_m * half
    mass[2] = r.torsional_inertia * half
    stiff[0] = r.EI_vertical * kk ** 4 * half
    stiff[1] = r.EI_lateral * kk ** 4 * half
    stiff[2] = r.GK * kk ** 2 * half
    return mass, stiff


def rail_mode_frequencies_hz(params: TrackParameters, length_m: float, n_modes: int) -> np.ndarray:
    """(3, NM) natural frequencies of the free (unsupported) simply supported rail, Hz."""
    m, k = rail_modal_properties(params, length_m, n_modes)
    return np.sqrt(k / m) / (2 * np.pi)


def sine_shapes(x: np.ndarray, length_m: float, n_modes: int) -> np.ndarray:
    """(len(x), NM) values sin(k pi x / L)."""
    k = np.arange(1, n_modes + 1)
    return np.sin(np.outer(np.asarray(x, float), k) * np.pi / length_m)


# --------------------------------------------------------------------------------------------------
# slabs

_FF_BETA = np.array([4.730040745, 7.853204624, 10.995607838, 14.137165491, 17.278759657,
                     20.420352245, 23.561944902, 26.703537556])


def _free_free_beam(n: int, s: np.ndarray, L: float):
    """Free-free beam function n (0: translation, 1: rotation, >=2 bending) and its 2nd derivative.

    s in [0, L]. Bending shapes are X = cosh + cos - sigma (sinh + sin) with beta_n L from the
    frequency equation cos(bL) cosh(bL) = 1.
    """
    if n == 0:
        return np.ones_like(s), np.zeros_like(s)
    if n == 1:
        return (s - L / 2) / (L / 2), np.zeros_like(s)
    bl = _FF_BETA[n - 2] if n - 2 < len(_FF_BETA) else (2 * (n - 2) + 3) * np.pi / 2
    b = bl / L
    sig = (np.cosh(bl) - np.cos(bl)) / (np.sinh(bl) - np.sin(bl))
    bs = b * s
    X = np.cosh(bs) + np.cos(bs) - sig * (np.sinh(bs) + np.sin(bs))
    X2 = b * b * (np.cosh(bs) - np.cos(bs) - sig * (np.sinh(bs) - np.sin(bs)))
    return X, X2


def _free_free_beam_d1(n: int, s: np.ndarray, L: float):
    if n == 0:
        return np.zeros_like(s)
    if n == 1:
        return np.full_like(s, 2.0 / L)
    bl = _FF_BETA[n - 2] if n - 2 < len(_FF_BETA) else (2 * (n - 2) + 3) * np.pi / 2
    b = bl / L
    sig = (np.cosh(bl) - np.cos(bl)) / (np.sinh(bl) - np.sin(bl))
    bs = b * s
    return b * (np.sinh(bs) - np.sin(bs) - sig * (np.cosh(bs) + np.cos(bs)))


@dataclass
class SlabModes:
    """Mass-normalised free-free plate modes of one slab (vertical) from a beam-function Ritz basis.

    Attributes
    ----------
    omega2 : (n,) squared natural frequencies (rad/s)^2 of the free plate (3 rigid modes ~ 0)
    coeffs : (nbx*nby, n) Ritz coefficients of each mode
    """

    params: SlabParameters
    omega2: np.ndarray
    coeffs: np.ndarray

    def shape(self, x_local: np.ndarray, y: np.ndarray) -> np.ndarray:
        """(len(x), n) mode-shape values at slab-local x in [0, length] and y (0 = slab centre)."""
        p = self.params
        x_local = np.asarray(x_local, float)
        y = np.asarray(y, float) + p.width_m / 2
        cols = []
        for i in range(p.n_beam_x):
            X, _ = _free_free_beam(i, x_local, p.length_m)
            for j in range(p.n_beam_y):
                Y, _ = _free_free_beam(j, y, p.width_m)
                cols.append(X * Y)
        return np.stack(cols, axis=1) @ self.coeffs


def build_slab_modes(p: SlabParameters, n_quad: tuple = (64, 32)) -> SlabModes:
    """Ritz plate modes: Kirchhoff energy of beam-function products by Gauss quadrature, then eigh."""
    gx, wx = np.polynomial.legendre.leggauss(n_quad[0])
    gy, wy = np.polynomial.legendre.leggauss(n_quad[1])
    xs = (gx + 1) * p.length_m / 2
    ys = (gy + 1) * p.width_m / 2
    wx = wx * p.length_m / 2
    wy = wy * p.width_m / 2
    nb = p.n_beam_x * p.n_beam_y
    X = [_free_free_beam(i, xs, p.length_m) for i in range(p.n_beam_x)]
    X1 = [_free_free_beam_d1(i, xs, p.length_m) for i in range(p.n_beam_x)]
    Y = [_free_free_beam(j, ys, p.width_m) for j in range(p.n_beam_y)]
    Y1 = [_free_free_beam_d1(j, ys, p.width_m) for j in range(p.n_beam_y)]
    W = np.outer(wx, wy)
    w, wxx, wyy, wxy = [], [], [], []
    for i in range(p.n_beam_x):
        for j in range(p.n_beam_y):
            w.append(np.outer(X[i][0], Y[j][0]))
            wxx.append(np.outer(X[i][1], Y[j][0]))
            wyy.append(np.outer(X[i][0], Y[j][1]))
            wxy.append(np.outer(X1[i], Y1[j]))
    w, wxx, wyy, wxy = (np.array(a).reshape(nb, -1) for a in (w, wxx, wyy, wxy))
    Wf = W.ravel()
    rho_h = p.density * p.thickness_m
    nu = p.poisson
    M = rho_h * (w * Wf) @ w.T
    K = p.D * ((wxx * Wf) @ wxx.T + (wyy * Wf) @ wyy.T + nu * ((wxx * Wf) @ wyy.T + (wyy * Wf) @ wxx.T)
               + 2 * (1 - nu) * (wxy * Wf) @ wxy.T)
    K = 0.5 * (K + K.T)
    om2, vec = scipy.linalg.eigh(K, M)
    om2 = np.clip(om2, 0.0, None)
    # The three rigid modes share omega = 0, so eigh may return any M-orthonormal basis of their
    # space, and which one depends on the LAPACK build, the CPU and the thread count. Rotate it
    # into bounce, pitch, roll (in that order) so the modes are the same on every machine.
    rigid = np.flatnonzero(om2 <= 1e-6 * om2.max())
    if rigid.size == 3:
        XX, YY = np.meshgrid(xs - p.length_m / 2, ys - p.width_m / 2, indexing='ij')
        targets = np.stack([np.ones(XX.size), XX.ravel(), YY.ravel()], axis=1)
        shapes = w.T @ vec[:, rigid]                              # (quadrature points, n_rigid)
        A = shapes.T @ (rho_h * Wf[:, None] * targets)            # M-projections of the targets
        Q, R = np.linalg.qr(A)
        Q = Q * np.where(np.diag(R) < 0, -1.0, 1.0)               # positive bounce / pitch / roll
        vec[:, rigid] = vec[:, rigid] @ Q
        om2[rigid] = 0.0
    return SlabModes(params=p, omega2=om2, coeffs=vec)


def mortar_grid(p: SlabParameters, fine: bool):
    """Centres (x_local, y) and area of the CA-mortar support elements under one slab."""
    nx, ny = p.fine_grid if fine else p.coarse_grid
    dx, dy = p.length_m / nx, p.width_m / ny
    xc = (np.arange(nx) + 0.5) * dx
    yc = (np.arange(ny) + 0.5) * dy - p.width_m / 2
    XX, YY = np.meshgrid(xc, yc, indexing='ij')
    return XX.ravel(), YY.ravel(), dx * dy


def slab_matrices(modes: SlabModes, support_weight: Optional[np.ndarray] = None, fine: bool = False):
    """Modal stiffness and damping (n+1, n+1) of a slab on its mortar, last DOF the rigid lateral translation.

    Parameters
    ----------
    support_weight : per support element factor on its stiffness and damping (1 intact, 0 void:
        no force; in between: residual stiffness of a partly disengaged layer) or None (all 1)
    fine : use the fine 100 x 40 grid (for slabs with a void)

    Returns
    -------
    K, C : (n+1, n+1) generalized stiffness/damping; the generalized mass is the identity for the
        plate modes and the slab mass for the lateral DOF (returned as ``mass`` (n+1,)).
    """
    p = modes.params
    xe, ye, area = mortar_grid(p, fine)
    wgt = np.ones(xe.size) if support_weight is None else np.asarray(support_weight, float)
    if wgt.shape != xe.shape:
        raise ValueError(f"support_weight must have {xe.size} elements for this grid, got {wgt.size}")
    if np.any(wgt < 0) or np.any(wgt > 1):
        raise ValueError("support_weight must lie in [0, 1]")
    Psi = modes.shape(xe, ye)
    n = Psi.shape[1]
    K = np.zeros((n + 1, n + 1))
    C = np.zeros((n + 1, n + 1))
    PtWP = (Psi * wgt[:, None]).T @ Psi
    K[:n, :n] = np.diag(modes.omega2) + p.mortar_k_vertical * area * PtWP
    C[:n, :n] = p.mortar_c_vertical * area * PtWP
    a_act = area * wgt.sum()
    K[n, n] = p.mortar_k_lateral * a_act
    C[n, n] = p.mortar_c_lateral * a_act
    mass = np.ones(n + 1)
    mass[n] = p.mass
    return K, C, mass


# --------------------------------------------------------------------------------------------------
# segment assembly

@dataclass
class LooseFastener:
    """A fastener with the refined spring-rod model. ``degree`` = lost share of clamping force, 0..1."""

    index: int      # global fastener index (0 at mileage a/2)
    rail: int       # 0 left, 1 right
    degree: float


@dataclass
class TrackSegment:
    """Arrays describing one track segment (consumed by the numba kernel)."""

    x0_m: float                 # global mileage of the segment start (a slab joint)
    n_slabs: int
    length_m: float
    n_modes: int
    rail_mass: np.ndarray       # (3, NM)
    rail_stiff: np.ndarray      # (3, NM)
    fastener_x: np.ndarray      # (NF,) local positions
    fastener_S: np.ndarray      # (NF, NM)
    fastener_D: np.ndarray      # (NM,) sum_f S_k(x_f)^2
    fastener_slab: np.ndarray   # (NF,) slab index inside the segment
    fastener_psi: np.ndarray    # (NF, 2, ns) slab vertical mode shapes at each fastener/rail
    slab_K: np.ndarray          # (n_slabs, ns, ns)
    slab_C: np.ndarray          # (n_slabs, ns, ns)
    slab_mass: np.ndarray       # (n_slabs, ns)
    slab_global: np.ndarray     # (n_slabs,) global slab index
    loose: np.ndarray           # (nl, 3): local fastener index, rail, degree
    slab_void: np.ndarray       # (n_slabs,) bool: slab has a void

    @property
    def n_fasteners(self) -> int:
        return self.fastener_x.size

    @property
    def n_slab_dof(self) -> int:
        return self.slab_K.shape[1]

    @property
    def n_dof(self) -> int:
        return 6 * self.n_modes + self.n_slabs * self.n_slab_dof


class SlabLibrary:
    """Caches slab matrices: one intact set, one per void pattern.

    Every slab, intact or not, integrates its mortar support on the fine grid. On the coarse grid
    the intact support's modal matrix differs from the fine one's by up to 6 % (largest entry), so
    a slab that switched grids when it got a void changed its response with no void at all: a
    0.325 m void carried a spurious difference from its healthy twin of about a fifth of its own
    signal (CRH3, 300 km/h). The grid enters only the precomputed modal matrices, so the fine grid
    costs nothing per step.
    """

    def __init__(self, params: TrackParameters,
                 support_weight_fn: Optional[Callable[[np.ndarray, np.ndarray], np.ndarray]] = None):
        """support_weight_fn(x_global (n,), y (n,)) -> (n,) factor in [0, 1] of the mortar support."""
        self.params = params
        self.modes = build_slab_modes(params.slab)
        self.void_mask_fn = support_weight_fn
        self._intact = slab_matrices(self.modes, None, fine=True)
        self._cache: dict = {}

    def for_slab(self, global_index: int):
        """(K, C, mass, has_void) for the slab with this global index."""
        p = self.params.slab
        if self.void_mask_fn is not None:
            x0 = global_index * p.pitch_m
            xe, ye, _ = mortar_grid(p, fine=True)
            mask = np.asarray(self.void_mask_fn(x0 + xe, ye), float)
            if np.any(mask < 1.0):
                if global_index not in self._cache:
                    self._cache[global_index] = slab_matrices(self.modes, mask, fine=True)
                K, C, m = self._cache[global_index]
                return K, C, m, True
        K, C, m = self._intact
        return K, C, m, False


def build_segment(params: TrackParameters, first_slab: int, n_slabs: int, slabs: SlabLibrary,
                  loose: Sequence[LooseFastener] = ()) -> TrackSegment:
    """Assemble the segment that starts at global slab ``first_slab`` and spans ``n_slabs`` slabs."""
    if n_slabs < 1:
        raise ValueError("n_slabs must be >= 1")
    p = params
    nfs = p.fasteners_per_slab
    a = p.fastener.spacing_m
    L = n_slabs * p.slab.pitch_m
    nm = rail_mode_count(p, n_slabs)
    mass, stiff = rail_modal_properties(p, L, nm)
    nf = n_slabs * nfs
    xf = (np.arange(nf) + 0.5) * a
    S = sine_shapes(xf, L, nm)
    StS = S.T @ S
    D = np.diag(StS).copy()
    off = StS - np.diag(D)
    if np.abs(off).max() > 1e-8 * D.max():
        raise RuntimeError("fastener grid and rail modes are not discretely orthogonal")
    f_slab = np.arange(nf) // nfs
    x_in_slab = xf - f_slab * p.slab.pitch_m
    yr = p.rail.rail_half_spacing_m
    psi_l = slabs.modes.shape(x_in_slab, np.full(nf, yr))
    psi_r = slabs.modes.shape(x_in_slab, np.full(nf, -yr))
    ns = psi_l.shape[1] + 1
    psi = np.zeros((nf, 2, ns))
    psi[:, 0, :ns - 1] = psi_l
    psi[:, 1, :ns - 1] = psi_r
    sK = np.empty((n_slabs, ns, ns))
    sC = np.empty((n_slabs, ns, ns))
    sM = np.empty((n_slabs, ns))
    voids = np.zeros(n_slabs, bool)
    for j in range(n_slabs):
        K, C, m, v = slabs.for_slab(first_slab + j)
        sK[j], sC[j], sM[j], voids[j] = K, C, m, v
    f0 = first_slab * nfs
    lz = [(lf.index - f0, lf.rail, lf.degree) for lf in loose if f0 <= lf.index < f0 + nf]
    loose_arr = np.array(lz, float).reshape(-1, 3)
    return TrackSegment(x0_m=first_slab * p.slab.pitch_m, n_slabs=n_slabs, length_m=L, n_modes=nm,
                        rail_mass=mass, rail_stiff=stiff, fastener_x=xf, fastener_S=np.ascontiguousarray(S),
                        fastener_D=D, fastener_slab=f_slab.astype(np.int64), fastener_psi=psi,
                        slab_K=sK, slab_C=sC, slab_mass=sM,
                        slab_global=np.arange(first_slab, first_slab + n_slabs, dtype=np.int64),
                        loose=loose_arr, slab_void=voids)


def fastener_positions(params: TrackParameters, length_m: float) -> np.ndarray:
    """Global mileage of every fastener over [0, length_m] (index i at (i + 1/2) a)."""
    a = params.fastener.spacing_m
    n = int(np.floor(length_m / a))
    return (np.arange(n) + 0.5) * a
