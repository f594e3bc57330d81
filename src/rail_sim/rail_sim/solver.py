"""Zhai's fast explicit two-step integration and the coupled vehicle / slab-track kernel (numba).

Integration (seed 000 Eq. 7, physics-facts §5), psi = phi = 1/2 by default; the first step uses
psi = phi = 0 (no A_{n-1})::

    X_{n+1} = X_n + V_n dt + (1/2 + psi) A_n dt^2 - psi A_{n-1} dt^2
    V_{n+1} = V_n + (1 + phi) A_n dt - phi A_{n-1} dt
    A_{n+1} = M^-1 [F(X_{n+1}, V_{n+1}, t_{n+1})]

DOF layout of the coupled state vector (length nv + 6 NM + n_slabs ns)::

    [ vehicle (nv) | rail0 Z, Y, T (NM each) | rail1 Z, Y, T | slab0 (ns) ... ]

Rail modal coordinates multiply S_k(x) = sin(k pi x / L) (so they are displacements in m, twist in rad);
slab plate coordinates are mass-normalised; the last slab DOF is its rigid lateral translation (m).
Forces are in N; the wheel-rail normal force is positive in compression; the reported lateral
wheel-rail force is the force the wheel applies to the rail, +y (left).
"""
from __future__ import annotations

from collections import namedtuple

import numba as nb
import numpy as np

from .contact import OUT_FY, OUT_FZ, OUT_NORMAL, wheel_rail_forces_kernel

__all__ = ['zhai_integrate', 'newmark_integrate', 'CoupledModel', 'coupled_accel', 'zhai_run', 'static_jacobian', 'static_equilibrium', 'generalized_masses', 'Workspace', 'accel']

# --------------------------------------------------------------------------------------------------
# generic linear integrators (used for validation and as building blocks)


def zhai_integrate(M, C, K, F, x0, v0, dt: float, n_steps: int, psi: float = 0.5, phi: float = 0.5):
    """Integrate M x'' + C x' + K x = F (constant F) with Zhai's explicit method.

    Returns
    -------
    x : (n_steps + 1, n) displacements at t = 0, dt, ...
    """
    M, C, K = (np.atleast_2d(np.asarray(a, float)) for a in (M, C, K))
    Minv = np.linalg.inv(M)
    F = np.asarray(F, float)
    x = np.asarray(x0, float).copy()
    v = np.asarray(v0, float).copy()
    a = Minv @ (F - C @ v - K @ x)
    a_prev = a.copy()
    out = np.empty((n_steps + 1, x.size))
    out[0] = x
    for n in range(n_steps):
        p, f = (0.0, 0.0) if n == 0 else (psi, phi)
        x = x + v * dt + (0.5 + p) * a * dt * dt - p * a_prev * dt * dt
        v = v + (1 + f) * a * dt - f * a_prev * dt
        a_prev = a
        a = Minv @ (F - C @ v - K @ x)
        out[n + 1] = x
    return out


def newmark_integrate(M, C, K, F, x0, v0, dt: float, n_steps: int, beta: float = 0.25, gamma: float = 0.5):
    """Newmark (average acceleration by default) for M x'' + C x' + K x = F (constant F)."""
    M, C, K = (np.atleast_2d(np.asarray(a, float)) for a in (M, C, K))
    F = np.asarray(F, float)
    x = np.asarray(x0, float).copy()
    v = np.asarray(v0, float).copy()
    a = np.linalg.solve(M, F - C @ v - K @ x)
    Keff = K + gamma / (beta * dt) * C + M / (beta * dt * dt)
    out = np.empty((n_steps + 1, x.size))
    out[0] = x
    for n in range(n_steps):
        rhs = F + M @ (x / (beta * dt * dt) + v / (beta * dt) + (0.5 / beta - 1) * a) \
            + C @ (gamma / (beta * dt) * x + (gamma / beta - 1) * v + dt * (gamma / (2 * beta) - 1) * a)
        xn = np.linalg.solve(Keff, rhs)
        an = (xn - x) / (beta * dt * dt) - v / (beta * dt) - (0.5 / beta - 1) * a
        v = v + dt * ((1 - gamma) * a + gamma * an)
        x, a = xn, an
        out[n + 1] = x
    return out


# --------------------------------------------------------------------------------------------------
# coupled model arrays

CoupledModel = namedtuple('CoupledModel', [
    # vehicle
    'nv', 'MinvV', 'KV', 'CV', 'FgV',   # MinvV: (nv,) inverse of the diagonal mass matrix
    'ws_dof',        # (nw, 5) int: y, z, roll, yaw, pitch
    'ws_off',        # (nw,) m behind the reference point
    'ws_geom',       # (nw, 2) contact half distance b, wheel radius R0 (m)
    'cp', 'creep_coef', 'cprof', 'cprof_grid',   # rail_sim.contact kernel data
    'rail_z', 'rail_y', 'rail_yd', 'wheel_dr', 'cout', 'gen',   # contact scratch (nw,2)..., (nv,)
    'flat',          # (nw, 2, nth) wheel radius deviation table over one revolution (m)
    'flat_on',       # (nw, 2) int 0/1
    # track segment
    'nm', 'L', 'seg_x0',
    'rail_minv',     # (3, NM)
    'rail_k',        # (3, NM)
    'S', 'D',        # (NF, NM), (NM,)
    'f_x', 'f_slab', 'f_psi',   # (NF,), (NF,), (NF, 2, ns)
    'slab_K', 'slab_C', 'slab_minv',   # (nsl, ns, ns), (nsl, ns, ns), (nsl, ns)
    'loose',         # (nl, 3): local fastener index, rail, degree
    'fp',            # fastener parameters (12,)
    'window',        # m: fastener/slab coupling evaluated within this distance of a wheel
    # excitation
    'prof_x0', 'prof_dx', 'prof',  # profile grid (8, np): z_left, z_right, y_left, y_right (m), then d/dx
    # motion
    'speed', 'xref0',
])

# fp layout
FP_KV, FP_CV, FP_KY, FP_CY, FP_KT, FP_CT, FP_HF, FP_HH, FP_FPRE, FP_KCLIP, FP_LATRES = range(11)


@nb.njit(cache=True, fastmath=True)
def _interp_profile(prof, x0, dx, ch, x):
    """Cubic Hermite interpolation of profile channel ``ch`` (values in rows 0-3, exact slopes in
    rows 4-7) at x: C1-continuous value and slope (the slope enters the creepage)."""
    u = (x - x0) / dx
    i = int(np.floor(u))
    n = prof.shape[1]
    if i < 0:
        return prof[ch, 0], 0.0
    if i >= n - 1:
        return prof[ch, n - 1], 0.0
    t = u - i
    p0 = prof[ch, i]
    p1 = prof[ch, i + 1]
    m0 = prof[4 + ch, i] * dx
    m1 = prof[4 + ch, i + 1] * dx
    t2 = t * t
    t3 = t2 * t
    val = (2 * t3 - 3 * t2 + 1) * p0 + (t3 - 2 * t2 + t) * m0 + (-2 * t3 + 3 * t2) * p1 + (t3 - t2) * m1
    der = ((6 * t2 - 6 * t) * p0 + (3 * t2 - 4 * t + 1) * m0 + (-6 * t2 + 6 * t) * p1 + (3 * t2 - 2 * t) * m1) / dx
    return val, der


@nb.njit(cache=True, fastmath=True)
def coupled_accel(X, V, t, m, A, F, Nw, Qw, Svec, active, creep):
    """Accelerations A of the coupled system for state (X, V) at time t.

    Writes the wheel-rail normal forces ``Nw`` (nw, 2) (compression +, N) and the lateral force of
    each wheel on its rail ``Qw`` (nw, 2) (+y, N). ``F``, ``Svec`` (nw + 7, NM), ``active`` (NF) are scratch.
    ``creep`` = False switches the tangential forces off (static equilibrium).
    """
    nv = m.nv
    nm = m.nm
    nw = m.ws_off.shape[0]
    nf = m.f_x.shape[0]
    nsl = m.slab_K.shape[0]
    ns = m.slab_K.shape[1]
    rb = nv
    sb = nv + 6 * nm
    fp = m.fp
    kv = fp[FP_KV]
    cv = fp[FP_CV]
    ky = fp[FP_KY]
    cy = fp[FP_CY]
    kt = fp[FP_KT]
    ct = fp[FP_CT]
    hf = fp[FP_HF]
    hh = fp[FP_HH]
    for i in range(F.shape[0]):
        F[i] = 0.0
    # ---- vehicle suspension (linear)
    for i in range(nv):
        s = m.FgV[i]
        for j in range(nv):
            s -= m.KV[i, j] * X[j] + m.CV[i, j] * V[j]
        F[i] = s
    # ---- rails: bending/torsion and the uniform fastener term (diagonal by discrete orthogonality)
    for r in range(2):
        oz = rb + 3 * r * nm
        oy = oz + nm
        ot = oy + nm
        for k in range(nm):
            d = m.D[k]
            qz = X[oz + k]
            qy = X[oy + k]
            qt = X[ot + k]
            uf = qy + hf * qt
            ufd = V[oy + k] + hf * V[ot + k]
            fl = -d * (ky * uf + cy * ufd)
            F[oz + k] = -m.rail_k[0, k] * qz - d * (kv * qz + cv * V[oz + k])
            F[oy + k] = -m.rail_k[1, k] * qy + fl
            F[ot + k] = -m.rail_k[2, k] * qt + hf * fl - d * (kt * qt + ct * V[ot + k])
    # ---- wheel positions and the active fastener window
    xref = m.xref0 + m.speed * t
    for f in range(nf):
        xg = m.seg_x0 + m.f_x[f]
        act = False
        for w in range(nw):
            if abs(xg - (xref - m.ws_off[w])) < m.window:
                act = True
                break
        active[f] = act
    for li in range(m.loose.shape[0]):
        active[int(m.loose[li, 0])] = True
    # ---- fastener coupling rail <-> slab inside the window
    # scratch rows of Svec: nw+0/1 foot lateral of rail 0/1, nw+2/3 their velocities,
    # nw+4/5 slab-side vertical generalized force on rail 0/1, nw+6 lateral (common to both rails)
    o0 = rb
    o1 = rb + 3 * nm
    UF0 = Svec[nw]
    UF1 = Svec[nw + 1]
    UD0 = Svec[nw + 2]
    UD1 = Svec[nw + 3]
    GZ0 = Svec[nw + 4]
    GZ1 = Svec[nw + 5]
    GY = Svec[nw + 6]
    for k in range(nm):
        UF0[k] = X[o0 + nm + k] + hf * X[o0 + 2 * nm + k]
        UF1[k] = X[o1 + nm + k] + hf * X[o1 + 2 * nm + k]
        UD0[k] = V[o0 + nm + k] + hf * V[o0 + 2 * nm + k]
        UD1[k] = V[o1 + nm + k] + hf * V[o1 + 2 * nm + k]
        GZ0[k] = 0.0
        GZ1[k] = 0.0
        GY[k] = 0.0
    for f in range(nf):
        if not active[f]:
            continue
        j = m.f_slab[f]
        base = sb + j * ns
        z0 = 0.0; z1 = 0.0; u0 = 0.0; u1 = 0.0
        vz0 = 0.0; vz1 = 0.0; vu0 = 0.0; vu1 = 0.0
        for k in range(nm):
            s = m.S[f, k]
            z0 += s * X[o0 + k]
            z1 += s * X[o1 + k]
            vz0 += s * V[o0 + k]
            vz1 += s * V[o1 + k]
            u0 += s * UF0[k]
            u1 += s * UF1[k]
            vu0 += s * UD0[k]
            vu1 += s * UD1[k]
        ws0 = 0.0; ws1 = 0.0; wd0 = 0.0; wd1 = 0.0
        for i in range(ns - 1):
            xs = X[base + i]
            vs = V[base + i]
            ws0 += m.f_psi[f, 0, i] * xs; wd0 += m.f_psi[f, 0, i] * vs
            ws1 += m.f_psi[f, 1, i] * xs; wd1 += m.f_psi[f, 1, i] * vs
        us = X[base + ns - 1]
        usd = V[base + ns - 1]
        # slab part of the fastener force acting on the rail (the rail part is in the diagonal term)
        gz0 = kv * ws0 + cv * wd0
        gz1 = kv * ws1 + cv * wd1
        gy = ky * us + cy * usd
        for k in range(nm):
            s = m.S[f, k]
            GZ0[k] += s * gz0
            GZ1[k] += s * gz1
            GY[k] += s * gy
        # reaction on the slab
        fz0 = kv * (z0 - ws0) + cv * (vz0 - wd0)
        fz1 = kv * (z1 - ws1) + cv * (vz1 - wd1)
        fy = ky * (u0 - us) + cy * (vu0 - usd) + ky * (u1 - us) + cy * (vu1 - usd)
        for i in range(ns - 1):
            F[base + i] += m.f_psi[f, 0, i] * fz0 + m.f_psi[f, 1, i] * fz1
        F[base + ns - 1] += fy
    for k in range(nm):
        F[o0 + k] += GZ0[k]
        F[o1 + k] += GZ1[k]
        F[o0 + nm + k] += GY[k]
        F[o1 + nm + k] += GY[k]
        F[o0 + 2 * nm + k] += hf * GY[k]
        F[o1 + 2 * nm + k] += hf * GY[k]
    # ---- refined fasteners (loose): replace the linear force by the spring-rod / rail-pad model
    for li in range(m.loose.shape[0]):
        f = int(m.loose[li, 0])
        r = int(m.loose[li, 1])
        deg = m.loose[li, 2]
        j = m.f_slab[f]
        base = sb + j * ns
        o = rb + 3 * r * nm
        zr = 0.0; yr = 0.0; tr = 0.0; vzr = 0.0; vyr = 0.0; vtr = 0.0
        for k in range(nm):
            s = m.S[f, k]
            zr += s * X[o + k]; yr += s * X[o + nm + k]; tr += s * X[o + 2 * nm + k]
            vzr += s * V[o + k]; vyr += s * V[o + nm + k]; vtr += s * V[o + 2 * nm + k]
        ws = 0.0; wd = 0.0
        for i in range(ns - 1):
            ws += m.f_psi[f, r, i] * X[base + i]
            wd += m.f_psi[f, r, i] * V[base + i]
        dz = zr - ws
        dzd = vzr - wd
        dy = yr + hf * tr - X[base + ns - 1]
        dyd = vyr + hf * vtr - V[base + ns - 1]
        # linear (integrated) forces on the rail, already applied above
        lin_z = -(kv * dz + cv * dzd)
        lin_y = -(ky * dy + cy * dyd)
        lin_t = -(kt * tr + ct * vtr)
        # refined: F_fz = F_rp - (F_sr1 + F_sr2) on the rail (up +)
        keep = 1.0 - deg
        kclip = fp[FP_KCLIP] * keep
        fpre = fp[FP_FPRE] * keep
        kpad = kv - fp[FP_KCLIP]
        d0 = fpre / kpad
        comp = d0 - dz
        frp = 0.0
        if comp > 0.0:
            frp = kpad * comp - cv * dzd
            if frp < 0.0:
                frp = 0.0
        fsr = fpre + kclip * dz
        if fsr < 0.0:
            fsr = 0.0
        ref_z = frp - fsr
        lat = fp[FP_LATRES] + (1.0 - fp[FP_LATRES]) * keep
        ref_y = lat * lin_y
        ref_t = lat * lin_t
        ez = ref_z - lin_z
        ey = ref_y - lin_y
        et = ref_t - lin_t
        for k in range(nm):
            s = m.S[f, k]
            F[o + k] += s * ez
            F[o + nm + k] += s * ey
            F[o + 2 * nm + k] += s * (hf * ey + et)
        for i in range(ns - 1):
            F[base + i] -= m.f_psi[f, r, i] * ez
        F[base + ns - 1] -= ey
    # ---- slabs (only those that carry an active fastener; the others are at rest)
    for jj in range(nsl):
        act = False
        for f in range(jj * (nf // nsl), (jj + 1) * (nf // nsl)):
            if active[f]:
                act = True
                break
        if not act:
            continue
        base = sb + jj * ns
        for i in range(ns):
            s = 0.0
            for l in range(ns):
                s -= m.slab_K[jj, i, l] * X[base + l] + m.slab_C[jj, i, l] * V[base + l]
            F[base + i] += s
    # ---- wheel-rail contact (rail_sim.contact kernel on the elastic rail + profile)
    for w in range(nw):
        xw = xref - m.ws_off[w]
        sloc = xw - m.seg_x0
        th = np.pi * sloc / m.L
        c2 = 2.0 * np.cos(th)
        s_prev = 0.0
        s_cur = np.sin(th)
        for k in range(nm):
            Svec[w, k] = s_cur
            s_next = c2 * s_cur - s_prev
            s_prev = s_cur
            s_cur = s_next
        r0 = m.ws_geom[w, 1]
        for r in range(2):
            o = rb + 3 * r * nm
            zr = 0.0; yr = 0.0; tr = 0.0; vyr = 0.0; vtr = 0.0
            for k in range(nm):
                s = Svec[w, k]
                zr += s * X[o + k]; yr += s * X[o + nm + k]; tr += s * X[o + 2 * nm + k]
                vyr += s * V[o + nm + k]; vtr += s * V[o + 2 * nm + k]
            zp, _ = _interp_profile(m.prof, m.prof_x0, m.prof_dx, r, xw)
            yp, dyp = _interp_profile(m.prof, m.prof_x0, m.prof_dx, 2 + r, xw)
            m.rail_z[w, r] = zr + zp
            m.rail_y[w, r] = yr - hh * tr + yp
            # the head-twist velocity (-hh vtr) is left out of the creepage: f22 hh^2 / v on the light
            # rail-head torsion is a damper beyond the explicit scheme's limit (c dt / m ~ 1 at 1e-4 s)
            m.rail_yd[w, r] = vyr + m.speed * dyp
            dev = 0.0
            if m.flat_on[w, r] != 0:
                nth = m.flat.shape[2]
                ang = (xw / r0 + X[m.ws_dof[w, 4]]) / (2.0 * np.pi)
                ang = ang - np.floor(ang)
                dev = m.flat[w, r, int(ang * nth) % nth]
            m.wheel_dr[w, r] = dev
    wheel_rail_forces_kernel(X[:nv], V[:nv], m.ws_dof, m.ws_geom, m.rail_z, m.rail_y, m.rail_yd,
                             m.wheel_dr, m.speed if creep else 0.0, m.cp, m.creep_coef, m.cprof,
                             m.cprof_grid, m.cout, m.gen)
    for i in range(nv):
        F[i] += m.gen[i]
    for w in range(nw):
        for r in range(2):
            o = rb + 3 * r * nm
            fy = m.cout[w, r, OUT_FY]
            fz = m.cout[w, r, OUT_FZ]
            Nw[w, r] = m.cout[w, r, OUT_NORMAL]
            Qw[w, r] = -fy
            for k in range(nm):
                s = Svec[w, k]
                F[o + k] -= s * fz
                F[o + nm + k] -= s * fy
                F[o + 2 * nm + k] += s * hh * fy
    # ---- accelerations
    for i in range(nv):
        A[i] = F[i] * m.MinvV[i]
    for r in range(2):
        for fld in range(3):
            o = rb + (3 * r + fld) * nm
            for k in range(nm):
                A[o + k] = F[o + k] * m.rail_minv[fld, k]
    for jj in range(nsl):
        base = sb + jj * ns
        for i in range(ns):
            A[base + i] = F[base + i] * m.slab_minv[jj, i]


@nb.njit(cache=True, fastmath=True)
def zhai_run(X, V, A, Aprev, step0, dt, n_steps, first, m, psi, phi,
             acc_v, acc_l, acc_r, Nout, Qout, F, Nw, Qw, Svec, active):
    """Advance the coupled model ``n_steps`` steps in place; record per-step outputs.

    acc_v, acc_l : (n_steps, nw) wheelset vertical / lateral accelerations (m/s^2)
    acc_r : (n_steps, nw) wheelset roll accelerations (rad/s^2, right-handed about x)
    Nout, Qout : (n_steps, nw, 2) wheel-rail normal / lateral forces (N)
    ``step0``: global index of the current state (t = step0 dt); time is computed from the integer
    step index so that results do not depend on how a run is split into calls.
    ``first`` = True: the first step has no A_{n-1} (psi = phi = 0).
    Returns the time after the last step.
    """
    n = X.shape[0]
    nw = m.ws_off.shape[0]
    dt2 = dt * dt
    t = step0 * dt
    for step in range(n_steps):
        p = psi
        q = phi
        if first and step == 0:
            p = 0.0
            q = 0.0
        for i in range(n):
            a = A[i]
            ap = Aprev[i]
            X[i] += V[i] * dt + (0.5 + p) * a * dt2 - p * ap * dt2
            V[i] += (1.0 + q) * a * dt - q * ap * dt
            Aprev[i] = a
        t = (step0 + step + 1) * dt
        coupled_accel(X, V, t, m, A, F, Nw, Qw, Svec, active, True)
        for w in range(nw):
            acc_v[step, w] = A[m.ws_dof[w, 1]]
            acc_l[step, w] = A[m.ws_dof[w, 0]]
            acc_r[step, w] = A[m.ws_dof[w, 2]] if m.ws_dof[w, 2] >= 0 else 0.0
            Nout[step, w, 0] = Nw[w, 0]
            Nout[step, w, 1] = Nw[w, 1]
            Qout[step, w, 0] = Qw[w, 0]
            Qout[step, w, 1] = Qw[w, 1]
    return t


@nb.njit(cache=True)
def static_jacobian(X, m, J, F, Nw, Qw, Svec, active, h):
    """Forward-difference Jacobian dA/dX at V = 0, t = 0, creep off. J is (n, n)."""
    n = X.shape[0]
    V = np.zeros(n)
    A0 = np.empty(n)
    A1 = np.empty(n)
    coupled_accel(X, V, 0.0, m, A0, F, Nw, Qw, Svec, active, False)
    for j in range(n):
        xj = X[j]
        X[j] = xj + h
        coupled_accel(X, V, 0.0, m, A1, F, Nw, Qw, Svec, active, False)
        X[j] = xj
        for i in range(n):
            J[i, j] = (A1[i] - A0[i]) / h
    return A0


class Workspace:
    """Scratch arrays for one model size."""

    def __init__(self, n_dof: int, n_modes: int, n_fasteners: int, n_wheelsets: int):
        self.F = np.zeros(n_dof)
        self.Nw = np.zeros((n_wheelsets, 2))
        self.Qw = np.zeros((n_wheelsets, 2))
        self.Svec = np.zeros((n_wheelsets + 7, n_modes))   # rows nw.. are kernel scratch
        self.active = np.zeros(n_fasteners, dtype=np.bool_)


def accel(X, V, t, m: CoupledModel, ws: Workspace, creep: bool = True):
    """Python wrapper: accelerations and wheel forces at state (X, V, t)."""
    A = np.empty_like(X)
    coupled_accel(X, V, t, m, A, ws.F, ws.Nw, ws.Qw, ws.Svec, ws.active, creep)
    return A, ws.Nw.copy(), ws.Qw.copy()


def generalized_masses(m: CoupledModel) -> np.ndarray:
    """Diagonal generalized mass of every DOF of the coupled state vector (kg, kg m^2, 1)."""
    rail = np.concatenate([1.0 / m.rail_minv[f] for _ in range(2) for f in range(3)])
    return np.concatenate([1.0 / np.asarray(m.MinvV), rail, (1.0 / m.slab_minv).ravel()])


def static_equilibrium(X0, m: CoupledModel, ws: Workspace, free=None, tol: float = 1.0, max_iter: int = 80,
                       h: float = 1e-7, regularization: float = 1e-10, factor=None,
                       max_jacobians: int = 10, accept: float = 100.0):
    """Static equilibrium (V = 0, no creep) over the ``free`` DOFs.

    Without creep forces the vehicle has no lateral/yaw stiffness against the track (wheels on
    cones, flange clearance) and the wheelset spin has none at all, so these DOFs are held at their
    initial value (``free`` False); the static state is the vertical-plane equilibrium, which is what
    a vehicle settling on a track at rest gives. DOFs with an all-zero Jacobian row (slabs outside
    the coupling window, at rest) are held too.

    Chord-Newton: J = dA/dX by forward differences, LU-factorised, reused while the residual falls by
    at least 70 % per step, refreshed otherwise. The step solves (J_ff - eps I) dx = -A_f with
    eps = ``regularization`` * max|diag J| (a guard against residual singular directions; the
    converged point does not depend on it); a backtracking line search halves it while the residual
    does not fall (a wheel coming into or out of contact).
    ``tol``: target unbalanced generalized force (mass x residual acceleration; N or N m), 1 N by
    default (wheel loads are ~70 kN); ``accept``: residual force accepted when the iteration stalls. ``factor``: the factorisation
    returned by an earlier call, to start from (nearby equilibria).

    Returns
    -------
    X : equilibrium displacement vector
    factor : (lu, free DOF mask) reusable for a nearby equilibrium
    """
    import scipy.linalg
    X = np.array(X0, float)
    n = X.size
    free = np.ones(n, bool) if free is None else np.asarray(free, bool)
    mass = generalized_masses(m)
    V = np.zeros(n)
    A0 = np.empty(n)
    J = np.empty((n, n))
    n_jac = 0
    refresh = factor is None
    res_prev = np.inf
    res = np.inf
    have_A = False
    stalls = 0
    for it in range(max_iter):
        if refresh and n_jac < max_jacobians:
            n_jac += 1
            A0 = static_jacobian(X, m, J, ws.F, ws.Nw, ws.Qw, ws.Svec, ws.active, h)
            f = free & (np.abs(J).sum(axis=1) > 0.0)
            Jf = J[np.ix_(f, f)]
            eps = regularization * np.abs(np.diag(Jf)).max()
            Jf[np.diag_indices(Jf.shape[0])] -= eps
            factor = (scipy.linalg.lu_factor(Jf, check_finite=False, overwrite_a=True), f)
            refresh = False
        elif not have_A:
            coupled_accel(X, V, 0.0, m, A0, ws.F, ws.Nw, ws.Qw, ws.Svec, ws.active, False)
        have_A = False
        lu, f = factor
        res = np.abs(A0[free] * mass[free]).max()
        if res < tol:
            break
        if res > 0.95 * res_prev and res < accept:
            # a unilateral element exactly at its kink (an unloaded loose rail pad) stops Newton
            # short of tol, and a new Jacobian does not help; accept a residual that small
            stalls += 1
            if stalls >= 3:
                break
        elif res > 0.3 * res_prev:
            refresh = True
        res_prev = res
        dfull = np.zeros(n)
        dfull[f] = scipy.linalg.lu_solve(lu, -A0[f], check_finite=False)
        # backtracking: halve the step while the residual does not fall (contact can open/close)
        Xt = X + dfull
        for _ in range(12):
            coupled_accel(Xt, V, 0.0, m, A0, ws.F, ws.Nw, ws.Qw, ws.Svec, ws.active, False)
            rt = np.abs(A0[free] * mass[free]).max()
            if np.isfinite(rt) and rt < res:
                break
            dfull *= 0.5
            Xt = X + dfull
        X = Xt
        have_A = True
    else:
        if res > accept:
            raise RuntimeError(f"static equilibrium did not converge (unbalanced force {res:.3g} N)")
    return X, factor
