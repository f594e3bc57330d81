"""Multibody rail vehicle assembled from data: rigid bodies linked by linear suspension elements.

For a car with one car body, two bogie frames and four wheelsets this gives Zhai's 35-DOF
high-speed vehicle (car body and bogies: y, z, roll, pitch, yaw; wheelsets: y, z, roll, yaw and
the spin perturbation 'pitch').  Other layouts (Co-Co locomotive, two-mass model) are data only.

Coordinate convention (REP-103, shared by the whole simulator): x forward along the track,
y lateral positive to the LEFT, z vertical positive UP; rotations right-handed about x (roll),
y (pitch), z (yaw).  Left rail/wheel = +y side (wheel column 0), right = column 1.  Vertical
irregularity/defect profiles are rail-top elevation deviations positive up; a wheel flat is a
negative wheel-radius deviation; the wheel-rail normal force is positive in compression.
Generalized coordinates are small displacements from the nominal (unloaded, undeflected)
configuration, measured at each body's centre of gravity; gravity enters as ``gravity_force``.

Body positions are longitudinal ``offset_m`` BEHIND the vehicle reference point (the leading
wheelset, offset 0) and c.g. heights above the rail top; body-frame x = -offset.

A suspension element is a linear spring-damper "bushing" at one attachment point P between an
upper and a lower body with stiffness / damping along x, y, z (and optional rotational
stiffness / damping on the relative roll, pitch, yaw).  The relative displacement of P is
``u_upper(P) - u_lower(P)`` with ``u(P) = u_cg + theta x (P - cg)``; its energy gives
K += B^T diag(k) B (symmetric, positive semi-definite by construction).  Wheelset pitch is the
spin perturbation: axle boxes do not rotate with the wheel, so elements never see it.
DOFs a body lacks (e.g. x in the 35-DOF model) are held at zero.

The data side (YAML schema, validation, parameter types) lives in ``rail_sim.vehicle_data``;
its public names are re-exported here.
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numba import njit

from .contact import (N_OUT, OUT_COMPRESSION, OUT_FZ, OUT_NORMAL, ContactModel, build_contact_model,
                      wheel_rail_forces_kernel)
from .vehicle_data import (DATA_DIR, DOF_ORDER, BodyParameters, SuspensionElement, VehicleParameters,
                           available_vehicles, load_vehicle, parse_vehicle)

__all__ = [
    'DATA_DIR', 'DOF_ORDER', 'BodyParameters', 'SuspensionElement', 'VehicleParameters', 'WheelsetInfo',
    'VehicleModel', 'available_vehicles', 'load_vehicle', 'parse_vehicle', 'build_vehicle',
    'static_equilibrium', 'static_wheel_loads', 'contact_generalized_forces', 'linearised_rigid_track_system',
    'wheel_kinematics_kernel', 'apply_wheel_forces_kernel', 'suspension_force_kernel',
    'axle_box_half_distances', 'WS_Y', 'WS_Z', 'WS_ROLL', 'WS_YAW', 'WS_PITCH',
]

#: Column order of ``VehicleModel.ws_dof``.
WS_Y, WS_Z, WS_ROLL, WS_YAW, WS_PITCH = 0, 1, 2, 3, 4
_WS_FIELDS = ('y', 'z', 'roll', 'yaw', 'pitch')


@dataclass(frozen=True)
class WheelsetInfo:
    """Wheelset bookkeeping.  DOF indices into the state vector, -1 when the DOF is absent."""

    index: int
    name: str
    offset_m: float
    y: int
    z: int
    roll: int
    yaw: int
    pitch: int
    wheel_radius_m: float
    contact_half_distance_m: float
    mass_kg: float


@dataclass(frozen=True, eq=False)
class VehicleModel:
    """Assembled linear vehicle model  M q'' + C q' + K q = gravity_force + Q_contact(q, q', t).

    Attributes
    ----------
    dof_names : (n,) 'body/dof' names, e.g. 'carbody/y', 'bogie_1/z', 'wheelset_3/yaw'.
    M, C, K : (n, n) mass (diagonal), damping and stiffness of the suspension, SI.
    M_diag, M_inv_diag : (n,) diagonal of M and its inverse.
    gravity_force : (n,) weights, N (-m g on z DOFs).
    wheelsets : per-wheelset info, leading first.
    ws_dof : (nw, 5) int64 columns y, z, roll, yaw, pitch (WS_* constants), -1 if absent.
    ws_geom : (nw, 2) float columns contact half-distance b (m), nominal wheel radius R0 (m).
    ws_offset_m : (nw,) distance of each wheelset behind the reference point, m.
    contact : numba-ready contact data (``rail_sim.contact.ContactModel``).
    total_mass_kg, weight_N : vehicle mass and weight.
    static_wheel_load_N : mean static load per wheel, weight / (2 nw), N.
    """

    vehicle_type: str
    parameters: VehicleParameters
    dof_names: tuple[str, ...]
    body_names: tuple[str, ...]
    M: np.ndarray
    C: np.ndarray
    K: np.ndarray
    M_diag: np.ndarray
    M_inv_diag: np.ndarray
    gravity_force: np.ndarray
    wheelsets: tuple[WheelsetInfo, ...]
    ws_dof: np.ndarray
    ws_geom: np.ndarray
    ws_offset_m: np.ndarray
    contact: ContactModel
    total_mass_kg: float
    weight_N: float
    static_wheel_load_N: float

    @property
    def n_dof(self) -> int:
        return len(self.dof_names)

    @property
    def n_wheelsets(self) -> int:
        return len(self.wheelsets)

    def index(self, dof_name: str) -> int:
        """State-vector index of a DOF name such as 'wheelset_2/z'."""
        try:
            return self.dof_names.index(dof_name)
        except ValueError:
            raise ValueError(f'unknown DOF {dof_name!r}; available: {", ".join(self.dof_names)}') from None


# ------------------------------------------------------------------------------- assembly
def _point_map(rx: float, ry: float, rz: float, spin_free: bool) -> np.ndarray:
    """(3, 6) map of body DOFs (x, y, z, roll, pitch, yaw) to the displacement of a body point at
    r = (rx, ry, rz) from the c.g.: u = u_cg + theta x r (small rotations)."""
    t = np.zeros((3, 6))
    t[0, 0] = t[1, 1] = t[2, 2] = 1.0
    # theta x r = (pitch rz - yaw ry, yaw rx - roll rz, roll ry - pitch rx)
    t[0, 4], t[0, 5] = rz, -ry
    t[1, 5], t[1, 3] = rx, -rz
    t[2, 3], t[2, 4] = ry, -rx
    if spin_free:
        t[:, 4] = 0.0
    return t


def build_vehicle(params: VehicleParameters) -> VehicleModel:
    """Assemble M, C, K, gravity and wheelset bookkeeping from a vehicle description."""
    if not isinstance(params, VehicleParameters):
        raise TypeError(f'params must be VehicleParameters (use load_vehicle), got {type(params).__name__}')
    dof_names: list[str] = []
    sel: dict[str, np.ndarray] = {}  # body -> (6,) global index per DOF_ORDER entry, -1 if absent
    for b in params.bodies:
        idx = -np.ones(6, dtype=np.int64)
        for d in b.dofs:
            idx[DOF_ORDER.index(d)] = len(dof_names)
            dof_names.append(f'{b.name}/{d}')
        sel[b.name] = idx
    n = len(dof_names)
    m_diag = np.zeros(n)
    grav = np.zeros(n)
    g = params.gravity_m_s2
    for b in params.bodies:
        idx = sel[b.name]
        per = (b.mass_kg, b.mass_kg, b.mass_kg) + tuple(b.inertia_kg_m2)
        for j in range(6):
            if idx[j] >= 0:
                m_diag[idx[j]] = per[j]
        grav[idx[2]] = -b.mass_kg * g

    by_name = {b.name: b for b in params.bodies}

    def _b_matrix(body: BodyParameters, p: np.ndarray, rotational: bool) -> np.ndarray:
        out = np.zeros((3, n))
        idx = sel[body.name]
        if rotational:
            tm = np.zeros((3, 6))
            tm[0, 3] = tm[1, 4] = tm[2, 5] = 1.0
            if body.kind == 'wheelset':
                tm[1, 4] = 0.0
        else:
            r = p - np.array([-body.offset_m, 0.0, body.height_m])
            tm = _point_map(r[0], r[1], r[2], spin_free=body.kind == 'wheelset')
        for j in range(6):
            if idx[j] >= 0:
                out[:, idx[j]] += tm[:, j]
        return out

    k_mat = np.zeros((n, n))
    c_mat = np.zeros((n, n))
    for e in params.elements:
        p = np.array([-e.offset_m, e.lateral_m, e.height_m])
        up, lo = by_name[e.upper], by_name[e.lower]
        bt = _b_matrix(up, p, False) - _b_matrix(lo, p, False)
        br = _b_matrix(up, p, True) - _b_matrix(lo, p, True)
        k_mat += bt.T @ np.diag(e.stiffness_N_m) @ bt + br.T @ np.diag(e.rotational_stiffness_N_m_rad) @ br
        c_mat += bt.T @ np.diag(e.damping_N_s_m) @ bt + br.T @ np.diag(e.rotational_damping_N_m_s_rad) @ br
    k_mat = 0.5 * (k_mat + k_mat.T)
    c_mat = 0.5 * (c_mat + c_mat.T)

    ws_bodies = sorted((b for b in params.bodies if b.kind == 'wheelset'), key=lambda b: b.offset_m)
    infos = []
    ws_dof = -np.ones((len(ws_bodies), 5), dtype=np.int64)
    ws_geom = np.zeros((len(ws_bodies), 2))
    for w, b in enumerate(ws_bodies):
        idx = sel[b.name]
        cols = [int(idx[DOF_ORDER.index(f)]) for f in _WS_FIELDS]
        ws_dof[w] = cols
        ws_geom[w] = b.contact_half_distance_m, b.wheel_radius_m
        infos.append(WheelsetInfo(w, b.name, b.offset_m, *cols, b.wheel_radius_m,
                                  b.contact_half_distance_m, b.mass_kg))
    total = float(sum(b.mass_kg for b in params.bodies))
    weight = total * g
    contact = build_contact_model(params.contact, ws_geom[:, 1], ws_geom[:, 0],
                                  reference_load_N=weight / (2 * len(ws_bodies)))
    arrays = dict(M=np.diag(m_diag), C=c_mat, K=k_mat, M_diag=m_diag, M_inv_diag=1.0 / m_diag,
                  gravity_force=grav, ws_dof=ws_dof, ws_geom=ws_geom,
                  ws_offset_m=np.array([b.offset_m for b in ws_bodies]))
    for a in arrays.values():
        a.flags.writeable = False
    return VehicleModel(vehicle_type=params.vehicle_type, parameters=params, dof_names=tuple(dof_names),
                        body_names=tuple(b.name for b in params.bodies), wheelsets=tuple(infos),
                        contact=contact, total_mass_kg=total, weight_N=weight,
                        static_wheel_load_N=weight / (2 * len(ws_bodies)), **arrays)


def axle_box_half_distances(model: VehicleModel) -> np.ndarray:
    """Lateral position of each wheelset's axle boxes (where the axle-box accelerometers sit), m.

    The axle boxes carry the primary suspension, so this is the largest ``|lateral_m|`` of the
    suspension elements whose lower body is the wheelset (1.0 m on the CRH3 and CRH2); a
    wheelset without such elements uses its contact half-distance. Shape ``(n_wheelsets,)``,
    leading wheelset first. The vertical acceleration of the left (+y) axle box is then
    ``a_z + b * roll''`` and of the right one ``a_z - b * roll''`` (REP-103, small rotations).
    """
    out = np.empty(model.n_wheelsets)
    for w, info in enumerate(model.wheelsets):
        arms = [abs(e.lateral_m) for e in model.parameters.elements if e.lower == info.name]
        out[w] = max(arms) if arms and max(arms) > 0 else info.contact_half_distance_m
    return out


# ------------------------------------------------------------------------ numba kernels
@njit(cache=True)
def wheel_kinematics_kernel(q, qd, ws_dof, ws_geom, out_z, out_zd, out_y, out_yd):
    """Displacement / velocity of each wheel's nominal contact point (0, s b, -R0) from the state.

    out_z, out_zd : (nw, 2) vertical, m and m/s (+up): z_w + s b roll.
    out_y, out_yd : (nw, 2) lateral, m and m/s (+left): y_w + R0 roll.
    s = +1 for the left wheel (column 0), -1 for the right (column 1).
    """
    for w in range(ws_dof.shape[0]):
        iy = ws_dof[w, 0]
        iz = ws_dof[w, 1]
        ir = ws_dof[w, 2]
        b = ws_geom[w, 0]
        r0 = ws_geom[w, 1]
        y = q[iy] if iy >= 0 else 0.0
        yd = qd[iy] if iy >= 0 else 0.0
        z = q[iz] if iz >= 0 else 0.0
        zd = qd[iz] if iz >= 0 else 0.0
        ph = q[ir] if ir >= 0 else 0.0
        phd = qd[ir] if ir >= 0 else 0.0
        for side in range(2):
            s = 1.0 if side == 0 else -1.0
            out_z[w, side] = z + s * b * ph
            out_zd[w, side] = zd + s * b * phd
            out_y[w, side] = y + r0 * ph
            out_yd[w, side] = yd + r0 * phd


@njit(cache=True)
def apply_wheel_forces_kernel(fx, fy, fz, ws_dof, ws_geom, gen_force):
    """Add global forces on each wheel, applied at its nominal contact point (0, s b, -R0), to the
    generalized force vector (in place).  fx, fy, fz : (nw, 2) N on the wheel (+x, +y left, +z up)."""
    for w in range(ws_dof.shape[0]):
        iy = ws_dof[w, 0]
        iz = ws_dof[w, 1]
        ir = ws_dof[w, 2]
        ipsi = ws_dof[w, 3]
        ib = ws_dof[w, 4]
        b = ws_geom[w, 0]
        r0 = ws_geom[w, 1]
        for side in range(2):
            s = 1.0 if side == 0 else -1.0
            if iy >= 0:
                gen_force[iy] += fy[w, side]
            if iz >= 0:
                gen_force[iz] += fz[w, side]
            if ir >= 0:
                gen_force[ir] += s * b * fz[w, side] + r0 * fy[w, side]
            if ib >= 0:
                gen_force[ib] += -r0 * fx[w, side]
            if ipsi >= 0:
                gen_force[ipsi] += -s * b * fx[w, side]


@njit(cache=True)
def suspension_force_kernel(q, qd, K, C, out):
    """out = -(K q + C qd): the suspension's generalized force (dense; n ~ 35)."""
    n = q.shape[0]
    for i in range(n):
        acc = 0.0
        for j in range(n):
            acc += K[i, j] * q[j] + C[i, j] * qd[j]
        out[i] = -acc


def contact_generalized_forces(model: VehicleModel, f_normal, f_lateral, f_longitudinal,
                               contact_angle_rad=None, rolling_radius_m=None) -> np.ndarray:
    """Generalized force vector (n,) from per-wheel contact forces on the wheels.

    Parameters
    ----------
    f_normal, f_lateral, f_longitudinal : (nw, 2) N, column 0 left wheel.  Without
        ``contact_angle_rad`` they are global components on the wheel (vertical +up, lateral
        +left, longitudinal +forward).  With it, f_normal is along the contact normal
        n = (0, -s sin d, cos d) (compression positive) and f_lateral along the contact-plane
        lateral axis t_y = (0, cos d, s sin d), s = +1 left / -1 right.
    contact_angle_rad : optional (nw, 2) contact angle d of each wheel, rad.
    rolling_radius_m : optional (nw, 2) actual rolling radius (lever arm of the lateral and
        longitudinal forces); default the nominal R0.
    """
    nw = model.n_wheelsets
    arrs = []
    for name, a in (('f_normal', f_normal), ('f_lateral', f_lateral), ('f_longitudinal', f_longitudinal),
                    ('contact_angle_rad', contact_angle_rad), ('rolling_radius_m', rolling_radius_m)):
        if a is None:
            arrs.append(None)
            continue
        a = np.ascontiguousarray(a, dtype=float)
        if a.shape != (nw, 2):
            raise ValueError(f'{name} must have shape ({nw}, 2), got {a.shape}')
        arrs.append(a)
    fn, fl, fx, ang, rad = arrs
    if ang is None:
        fy, fz = fl, fn
    else:
        side = np.array([1.0, -1.0])
        fy = fl * np.cos(ang) - side * fn * np.sin(ang)
        fz = side * fl * np.sin(ang) + fn * np.cos(ang)
    geom = np.array(model.ws_geom)
    out = np.zeros(model.n_dof)
    if rad is None:
        apply_wheel_forces_kernel(fx, np.ascontiguousarray(fy), np.ascontiguousarray(fz), model.ws_dof, geom, out)
        return out
    # per-wheel lever arm: apply each side with its own radius
    for side in range(2):
        g = geom.copy()
        mask = np.zeros((nw, 2))
        mask[:, side] = 1.0
        for w in range(nw):
            g[w, 1] = rad[w, side]
        apply_wheel_forces_kernel(fx * mask, np.ascontiguousarray(fy * mask), np.ascontiguousarray(fz * mask),
                                  model.ws_dof, g, out)
    return out


# ---------------------------------------------------------------------- static equilibrium
def _level_track_contact(model: VehicleModel, q: np.ndarray):
    """Contact kernel on a rigid, level, perfect track at rest (speed 0: no creep)."""
    nw = model.n_wheelsets
    zero = np.zeros((nw, 2))
    out = np.zeros((nw, 2, N_OUT))
    gen = np.zeros(model.n_dof)
    c = model.contact
    wheel_rail_forces_kernel(np.ascontiguousarray(q, dtype=float), np.zeros(model.n_dof), model.ws_dof,
                             model.ws_geom, zero, zero, zero, zero, 0.0, c.cp, c.creep_coef, c.prof,
                             c.prof_grid, out, gen)
    return out, gen


def _hertz_jacobian(model: VehicleModel, out: np.ndarray) -> np.ndarray:
    """Vertical Hertz stiffness sum_i k_i t_i t_i^T (t_i: wheel i's vertical contact-point map)."""
    n = model.n_dof
    kc = np.zeros((n, n))
    g_h = model.contact.g_hertz
    for w, (_, iz, ir, _, _) in enumerate(model.ws_dof):
        for side, s in enumerate((1.0, -1.0)):
            comp = out[w, side, OUT_COMPRESSION]
            if comp <= 0.0:
                continue
            t = np.zeros(n)
            t[iz] = 1.0
            if ir >= 0:
                t[ir] = s * model.ws_geom[w, 0]
            kc += 1.5 * np.sqrt(comp) / g_h ** 1.5 * np.outer(t, t)
    return kc


def static_equilibrium(model: VehicleModel, tol_m: float = 1e-13, max_iter: int = 200) -> np.ndarray:
    """Vehicle displacement q0 (n,) in static equilibrium on a rigid, level, perfect track.

    Solves K q = gravity_force + Q_contact(q) for the vertical, roll and pitch DOFs, with
    Q_contact from :func:`rail_sim.contact.wheel_rail_forces_kernel` at speed 0 (Zhai's Hertz
    springs, normal forces along the contact normals, no creep), by Newton iterations with the
    vertical Hertz stiffness.  Lateral, yaw and wheelset-spin DOFs are held at zero: at rest the
    track gives no lateral support (no creep), so their position is neutral; for a laterally
    symmetric vehicle their residual is zero."""
    if not isinstance(model, VehicleModel):
        raise TypeError('model must be a VehicleModel (use build_vehicle)')
    n = model.n_dof
    spin = {int(i) for i in model.ws_dof[:, 4] if i >= 0}
    active = np.array([i for i, nm in enumerate(model.dof_names)
                       if nm.split('/')[1] in ('z', 'roll', 'pitch') and i not in spin])
    sub = np.ix_(active, active)
    # start: linear springs at the mean static load
    k_lin = 1.5 * model.static_wheel_load_N ** (1.0 / 3.0) / model.contact.g_hertz
    kc0 = np.zeros((n, n))
    for w, (_, iz, ir, _, _) in enumerate(model.ws_dof):
        kc0[iz, iz] += 2.0 * k_lin
        if ir >= 0:
            kc0[ir, ir] += 2.0 * k_lin * model.ws_geom[w, 0] ** 2
    q = np.zeros(n)
    q[active] = np.linalg.solve((model.K + kc0)[sub], model.gravity_force[active])
    for _ in range(max_iter):
        out, gen = _level_track_contact(model, q)
        resid = model.gravity_force + gen - model.K @ q
        jac = model.K + _hertz_jacobian(model, out)
        dq = np.linalg.solve(jac[sub], resid[active])
        q[active] += dq
        if np.max(np.abs(dq)) < tol_m:
            return q
    raise RuntimeError('static_equilibrium: Newton iteration did not converge')


def static_wheel_loads(model: VehicleModel, q: np.ndarray, normal: bool = False) -> np.ndarray:
    """Wheel loads (nw, 2), N, for vehicle displacement q on a rigid level track.

    normal=False: vertical wheel-rail force Q (sums to the weight in equilibrium).
    normal=True: Hertz normal force N = Q / cos(contact angle)."""
    q = np.asarray(q, dtype=float)
    if q.shape != (model.n_dof,):
        raise ValueError(f'q must have shape ({model.n_dof},), got {q.shape}')
    out, _ = _level_track_contact(model, q)
    return out[..., OUT_NORMAL if normal else OUT_FZ].copy()


def linearised_rigid_track_system(model: VehicleModel, speed_m_s: float, q_ref: np.ndarray | None = None,
                                  step_m: float = 1e-7) -> tuple[np.ndarray, np.ndarray]:
    """Total stiffness and damping (n, n) of the vehicle on a rigid, perfect track at speed V.

    The suspension K, C plus the contact kernel linearised (central differences) about q_ref
    (default: :func:`static_equilibrium`) with zero velocities: Hertz stiffness, conicity and
    gravitational terms, and the creep stiffness / damping of Kalker's linear theory (the
    Shen-Hedrick-Elkins factor is 1 to first order).  The eigenvalues of
    M q'' + C_tot q' + K_tot q = 0 give the linear (hunting) stability at that speed."""
    v = float(speed_m_s)
    if not np.isfinite(v) or v <= 0.0:
        raise ValueError(f'speed_m_s must be finite and > 0, got {speed_m_s!r}')
    q0 = static_equilibrium(model) if q_ref is None else np.asarray(q_ref, dtype=float)
    n = model.n_dof
    nw = model.n_wheelsets
    zero = np.zeros((nw, 2))
    out = np.zeros((nw, 2, N_OUT))
    c = model.contact
    gp = np.zeros(n)
    gm = np.zeros(n)
    k_c = np.zeros((n, n))
    c_c = np.zeros((n, n))
    vel_step = step_m * 1e2
    for i in range(n):
        for target, h, use_q in ((k_c, step_m, True), (c_c, vel_step, False)):
            dq = np.zeros(n)
            dq[i] = h
            args_p = (q0 + dq, np.zeros(n)) if use_q else (q0, dq)
            args_m = (q0 - dq, np.zeros(n)) if use_q else (q0, -dq)
            for args, g in ((args_p, gp), (args_m, gm)):
                wheel_rail_forces_kernel(np.ascontiguousarray(args[0]), np.ascontiguousarray(args[1]),
                                         model.ws_dof, model.ws_geom, zero, zero, zero, zero, v, c.cp,
                                         c.creep_coef, c.prof, c.prof_grid, out, g)
            target[:, i] = -(gp - gm) / (2.0 * h)
    return model.K + k_c, model.C + c_c
