"""Segmental solution of the vehicle / slab-track model (seed 000 §2.3, Table 3) and the whole-track mode.

The track under the moving vehicle is modelled as a segment of ``n_slabs`` slabs. While the vehicle
runs, the segment is replaced by the next one, shifted by whole slabs:

* segment k spans [S_k, S_k + L]; every wheel stays at least ``margin_m`` from its ends;
* when the leading wheelset reaches ``x_h = S_k + L - margin - overlap`` the state is handed over:
  the vehicle state is copied (seed Eq. 8); the rail modal coordinates of the next segment (and
  their velocities and accelerations, including A_{n-1} of the two-step method) are the
  minimum-norm least-squares match of the rail displacement field on points that cover the new
  segment, where the old field is taken as zero beyond the old segment's end (seed Eq. 9-10,
  ``numpy.linalg.lstsq``); slab states are carried over by global slab index (seed Eq. 11), new
  slabs start at rest;
* segment k keeps running until the front wheel reaches ``x_e = S_k + L - margin``; its outputs are
  used up to there. Segment k+1 re-runs the overlap ``[x_h, x_e]`` from the handed-over state and its
  outputs are used after ``x_e`` (Method 3 of seed Table 4; ``overlap_slabs = 0`` is Method 2).

The whole-track mode builds one segment that covers the whole run (Method 1).
Memory is bounded by one segment whatever the track length.
"""
from __future__ import annotations

from dataclasses import dataclass
from typing import Callable, Iterator, Optional, Sequence

import numpy as np

from .contact import N_OUT
from .solver import CoupledModel, Workspace, coupled_accel, static_equilibrium, zhai_run
from .track import LooseFastener, TrackParameters, TrackSegment, SlabLibrary, build_segment, sine_shapes

__all__ = ['SegmentSettings', 'ModelFactory', 'SegmentalSolver', 'rail_map_matrix', 'map_state']


@dataclass(frozen=True)
class SegmentSettings:
    """Segment layout.

    n_slabs : slabs per segment (segmental mode).
    margin_m : smallest distance between any wheel and a segment end (simply supported rail end).
    overlap_slabs : length of the overlap zone before the end of the effective range, in slabs.
    window_m : fasteners farther than this from every wheel are coupled to a slab at rest (their
        rail-side force is kept exactly through the diagonal term).
    whole_track : one segment over the whole run (reference solution).
    """

    n_slabs: int = 12
    margin_m: float = 6.5
    overlap_slabs: float = 1.0
    window_m: float = 5.0
    whole_track: bool = False

    def __post_init__(self):
        if int(self.n_slabs) != self.n_slabs or self.n_slabs < 3:
            raise ValueError(f"n_slabs must be an integer >= 3, got {self.n_slabs!r}")
        if not self.margin_m > 0:
            raise ValueError(f"margin_m must be > 0, got {self.margin_m!r}")
        if not self.overlap_slabs >= 0:
            raise ValueError(f"overlap_slabs must be >= 0, got {self.overlap_slabs!r}")
        if not self.window_m > 0:
            raise ValueError(f"window_m must be > 0, got {self.window_m!r}")


ProfileFn = Callable[[np.ndarray], np.ndarray]   # x (n,) -> (4 or 8, n): z_left, z_right, y_left, y_right (m) [, d/dx]


class ModelFactory:
    """Builds the numba model arrays of a segment for one vehicle, track and excitation."""

    def __init__(self, vehicle, track: TrackParameters, profile_fn: ProfileFn, speed_m_s: float,
                 x_front0_m: float, window_m: float, loose: Sequence[LooseFastener] = (),
                 void_mask_fn=None, flat_tables: Optional[np.ndarray] = None,
                 profile_dx_m: float = 0.002):
        self.vehicle = vehicle
        self.track = track
        self.profile_fn = profile_fn
        self.speed = float(speed_m_s)
        self.x_front0 = float(x_front0_m)
        self.window = float(window_m)
        self.loose = list(loose)
        self.slabs = SlabLibrary(track, void_mask_fn)
        self.profile_dx = float(profile_dx_m)
        nw = vehicle.n_wheelsets
        if flat_tables is None:
            self.flat = np.zeros((nw, 2, 1))
            self.flat_on = np.zeros((nw, 2), np.int64)
        else:
            self.flat = np.ascontiguousarray(flat_tables, float)
            self.flat_on = (np.abs(self.flat).max(axis=2) > 0).astype(np.int64)
        f = track.fastener
        r = track.rail
        self.fp = np.array([f.k_vertical, f.c_vertical, f.k_lateral, f.c_lateral, f.k_torsion, f.c_torsion,
                            r.foot_height_m, r.head_height_m, f.clamp_force_n, f.k_clip, f.lateral_residual,
                            0.0])

    @property
    def span_m(self) -> float:
        return float(np.max(self.vehicle.ws_offset_m))

    def build(self, first_slab: int, n_slabs: int) -> tuple[TrackSegment, CoupledModel]:
        seg = build_segment(self.track, first_slab, n_slabs, self.slabs, self.loose)
        v = self.vehicle
        nw = v.n_wheelsets
        x_lo = seg.x0_m - 1.0
        x_hi = seg.x0_m + seg.length_m + 1.0
        n_p = int(np.ceil((x_hi - x_lo) / self.profile_dx)) + 1
        xs = x_lo + np.arange(n_p) * self.profile_dx
        prof = np.asarray(self.profile_fn(xs), float)
        if prof.shape == (4, n_p):         # values only: slopes by central differences
            prof = np.concatenate([prof, np.gradient(prof, self.profile_dx, axis=1)])
        if prof.shape != (8, n_p):
            raise ValueError(f"profile function must return shape (4, {n_p}) or (8, {n_p}), got {prof.shape}")
        prof = np.ascontiguousarray(prof)
        ct = v.contact
        m = CoupledModel(
            nv=v.n_dof, MinvV=np.ascontiguousarray(v.M_inv_diag, float), KV=np.ascontiguousarray(v.K),
            CV=np.ascontiguousarray(v.C), FgV=np.ascontiguousarray(v.gravity_force, float),
            ws_dof=np.ascontiguousarray(v.ws_dof, np.int64), ws_off=np.ascontiguousarray(v.ws_offset_m, float),
            ws_geom=np.ascontiguousarray(v.ws_geom, float), cp=np.ascontiguousarray(ct.cp, float),
            creep_coef=np.ascontiguousarray(ct.creep_coef, float), cprof=np.ascontiguousarray(ct.prof, float),
            cprof_grid=np.ascontiguousarray(ct.prof_grid, float),
            rail_z=np.zeros((nw, 2)), rail_y=np.zeros((nw, 2)), rail_yd=np.zeros((nw, 2)),
            wheel_dr=np.zeros((nw, 2)), cout=np.zeros((nw, 2, N_OUT)), gen=np.zeros(v.n_dof),
            flat=self.flat, flat_on=self.flat_on,
            nm=seg.n_modes, L=seg.length_m, seg_x0=seg.x0_m,
            rail_minv=1.0 / seg.rail_mass, rail_k=seg.rail_stiff, S=seg.fastener_S, D=seg.fastener_D,
            f_x=seg.fastener_x, f_slab=seg.fastener_slab, f_psi=np.ascontiguousarray(seg.fastener_psi),
            slab_K=seg.slab_K, slab_C=seg.slab_C, slab_minv=1.0 / seg.slab_mass,
            loose=np.ascontiguousarray(seg.loose, float), fp=self.fp, window=self.window,
            prof_x0=float(xs[0]), prof_dx=self.profile_dx, prof=prof,
            speed=self.speed, xref0=self.x_front0)
        return seg, m


_map_cache: dict = {}


def rail_map_matrix(old: TrackSegment, new: TrackSegment, points_per_fastener: int = 4) -> np.ndarray:
    """(NM_new, NM_old) minimum-norm least-squares map of rail modal coordinates old -> new segment."""
    key = (round(new.x0_m - old.x0_m, 9), old.n_modes, new.n_modes, round(old.length_m, 9),
           round(new.length_m, 9))
    P = _map_cache.get(key)
    if P is None:
        n_pts = points_per_fastener * new.n_fasteners
        xg = new.x0_m + (np.arange(n_pts) + 0.5) * new.length_m / n_pts
        S_new = sine_shapes(xg - new.x0_m, new.length_m, new.n_modes)
        xo = xg - old.x0_m
        S_old = sine_shapes(xo, old.length_m, old.n_modes)
        S_old[(xo < 0) | (xo > old.length_m)] = 0.0
        P = np.linalg.lstsq(S_new, S_old, rcond=None)[0]
        _map_cache[key] = P
    return P


def map_state(vec: np.ndarray, nv: int, old: TrackSegment, new: TrackSegment) -> np.ndarray:
    """Map one state vector (X, V or A) from segment ``old`` to segment ``new``."""
    out = np.zeros(nv + new.n_dof)
    out[:nv] = vec[:nv]
    P = rail_map_matrix(old, new)
    nmo, nmn = old.n_modes, new.n_modes
    q_old = vec[nv:nv + 6 * nmo].reshape(6, nmo)
    out[nv:nv + 6 * nmn] = (q_old @ P.T).ravel()
    ns = old.n_slab_dof
    so = vec[nv + 6 * nmo:].reshape(old.n_slabs, ns)
    sn = out[nv + 6 * nmn:].reshape(new.n_slabs, ns)
    for j, g in enumerate(new.slab_global):
        i = g - old.slab_global[0]
        if 0 <= i < old.n_slabs:
            sn[j] = so[i]
    return out


@dataclass
class _State:
    X: np.ndarray
    V: np.ndarray
    A: np.ndarray
    Aprev: np.ndarray
    step: int          # global step index of this state (t = step dt)
    first: bool        # no A_{n-1} yet

    def copy(self) -> "_State":
        return _State(self.X.copy(), self.V.copy(), self.A.copy(), self.Aprev.copy(), self.step, self.first)


class SegmentalSolver:
    """Runs the coupled model over ``n_steps`` steps of ``dt`` and yields per-step outputs in chunks.

    Outputs per chunk: (acc_v (n, nw), acc_l (n, nw), N (n, nw, 2), Q (n, nw, 2), acc_r (n, nw)) at steps
    1..n_steps (t = dt, 2 dt, ...). The initial state is the static equilibrium of segment 0.
    """

    def __init__(self, factory: ModelFactory, settings: SegmentSettings, dt: float, n_steps: int,
                 psi: float = 0.5, phi: float = 0.5, convective_start: bool = True):
        self.convective_start = convective_start
        self.f = factory
        self.s = settings
        self.dt = float(dt)
        self.n_steps = int(n_steps)
        self.psi = psi
        self.phi = phi
        self.pitch = factory.track.slab.pitch_m
        self.span = factory.span_m
        self.n_segments_built = 0
        self.static_wheel_loads = None
        v = factory.speed
        x_end_front = factory.x_front0 + v * self.n_steps * self.dt
        rear0 = factory.x_front0 - self.span
        self.first_slab0 = int(np.floor((rear0 - settings.margin_m) / self.pitch))
        if settings.whole_track:
            n = int(np.ceil((x_end_front + settings.margin_m) / self.pitch)) - self.first_slab0
            self.n_slabs = max(n, 3)
        else:
            self.n_slabs = int(settings.n_slabs)
            L = self.n_slabs * self.pitch
            need = self.span + 2 * settings.margin_m + settings.overlap_slabs * self.pitch + self.pitch
            if L < need:
                raise ValueError(f"segment of {self.n_slabs} slabs ({L:.2f} m) is too short for this vehicle: "
                                 f"need n_slabs*pitch >= span + 2 margin + overlap + 1 slab = {need:.2f} m")

    def _front(self, step: int) -> float:
        return self.f.x_front0 + self.f.speed * step * self.dt

    def _step_at(self, x_front: float) -> int:
        """First step index whose front-wheel position is >= x_front."""
        if self.f.speed <= 0:
            return self.n_steps
        return int(np.ceil((x_front - self.f.x_front0) / (self.f.speed * self.dt) - 1e-9))

    def _initial_state(self, seg: TrackSegment, m: CoupledModel, ws: Workspace) -> _State:
        """Static equilibrium at the start position (seed Table 3 step 3) with convective velocities.

        A load moving at speed v carries its static deflection basin with it; starting from rest
        would leave the basin behind and ring the wheel-rail contact. The initial velocities are
        therefore v dX_s/dx, the derivative of the static solution with respect to the vehicle
        position (central difference over +-``delta``), which removes that start-up transient.
        """
        from .vehicle import static_equilibrium as vehicle_static
        nv = m.nv
        n = nv + seg.n_dof
        X = np.zeros(n)
        veh = self.f.vehicle
        try:
            X[:nv] = vehicle_static(veh)
        except RuntimeError:
            # fall back to a guess: every body lowered by the Hertz compression at the mean load
            g = float(veh.contact.g_hertz)
            for i, name in enumerate(veh.dof_names):
                if name.endswith('/z'):
                    X[i] = -g * veh.static_wheel_load_N ** (2.0 / 3.0)
        free = np.ones(n, bool)
        for i, name in enumerate(self.f.vehicle.dof_names):
            body, dof = name.split('/')
            if dof in ('y', 'yaw') or (dof == 'pitch' and i in set(self.f.vehicle.ws_dof[:, 4])):
                free[i] = False
        self.free = free
        # continuation in the rail profile: the perfect-track equilibrium first, then the
        # irregularity and defects ramped in (a wheel can be out of contact at the rigid-track guess)
        X, lu = static_equilibrium(X, m._replace(prof=np.zeros_like(m.prof)), ws, free)
        if np.any(m.prof != 0.0):
            xs = m.prof_x0 + m.prof_dx * np.arange(m.prof.shape[1])      # (node values suffice here)
            xw = m.xref0 - np.asarray(veh.ws_offset_m)
            zl = np.interp(xw, xs, m.prof[0])
            zr = np.interp(xw, xs, m.prof[1])
            steps = (0.25, 0.5, 0.75, 1.0)
            for i, frac in enumerate(steps):
                # wheelsets follow the rail-top change under them (keeps every wheel in contact)
                dfrac = frac - (steps[i - 1] if i else 0.0)
                for w in range(veh.n_wheelsets):
                    X[veh.ws_dof[w, 1]] += dfrac * 0.5 * (zl[w] + zr[w])
                    X[veh.ws_dof[w, 2]] += dfrac * (zl[w] - zr[w]) / (2 * veh.ws_geom[w, 0])
                X, lu = static_equilibrium(X, m._replace(prof=frac * m.prof), ws, free, factor=lu)
        V = np.zeros(n)
        if self.f.speed > 0 and self.convective_start:
            d = 0.005
            Xp, _ = static_equilibrium(X, m._replace(xref0=m.xref0 + d), ws, free, factor=lu)
            Xm, _ = static_equilibrium(X, m._replace(xref0=m.xref0 - d), ws, free, factor=lu)
            V = self.f.speed * (Xp - Xm) / (2 * d)
        A = np.empty(n)
        coupled_accel(X, V, 0.0, m, A, ws.F, ws.Nw, ws.Qw, ws.Svec, ws.active, True)
        self.static_wheel_loads = ws.Nw.copy()
        return _State(X, V, A, A.copy(), 0, True)

    def check_time_step(self, seg: TrackSegment) -> float:
        """Largest omega dt of the track (rail modes on their pads, slab modes on the mortar).

        Raises ValueError when it exceeds 1.6 (Zhai's limit is 2 undamped, lower with damping)."""
        f = self.f.track.fastener
        kf = np.array([f.k_vertical, f.k_lateral, f.k_torsion + f.k_lateral * self.f.track.rail.foot_height_m ** 2])
        om2 = (seg.rail_stiff + kf[:, None] * seg.fastener_D[None, :]) / seg.rail_mass
        om_rail = float(np.sqrt(om2.max()))
        om_slab = max(float(np.sqrt(np.abs(np.linalg.eigvals(seg.slab_K[j] / seg.slab_mass[j][:, None])).max()))
                      for j in range(seg.n_slabs))
        w_dt = max(om_rail, om_slab) * self.dt
        if w_dt > 1.6:
            raise ValueError(f"dt_s = {self.dt:g} s is too large for this track model: the highest track mode "
                             f"({max(om_rail, om_slab) / 2 / np.pi:.0f} Hz) needs dt_s <= {1.6 / max(om_rail, om_slab):.2e} s")
        return w_dt

    def run(self, chunk_steps: int = 1000) -> Iterator[tuple]:
        nw = self.f.vehicle.n_wheelsets
        first = self.first_slab0
        seg, m = self.f.build(first, self.n_slabs)
        self.check_time_step(seg)
        self.n_segments_built = 1
        ws = Workspace(self.f.vehicle.n_dof + seg.n_dof, seg.n_modes, seg.n_fasteners, nw)
        st = self._initial_state(seg, m, ws)
        rec_from = 0                      # outputs of steps > rec_from are yielded from this segment
        buf = [np.empty((chunk_steps, nw)), np.empty((chunk_steps, nw)),
               np.empty((chunk_steps, nw, 2)), np.empty((chunk_steps, nw, 2)), np.empty((chunk_steps, nw))]
        while True:
            L = seg.length_m
            if self.s.whole_track:
                step_h = step_e = self.n_steps
            else:
                x_e = seg.x0_m + L - self.s.margin_m
                x_h = x_e - self.s.overlap_slabs * self.pitch
                step_e = min(self._step_at(x_e), self.n_steps)
                step_h = min(self._step_at(x_h), step_e)
            snapshot = None
            while st.step < step_e:
                if st.step == step_h and snapshot is None:
                    snapshot = st.copy()
                stop = step_e if (snapshot is not None or step_h <= st.step) else step_h
                n = min(chunk_steps, stop - st.step)
                zhai_run(st.X, st.V, st.A, st.Aprev, st.step, self.dt, n, st.first, m, self.psi, self.phi,
                         buf[0], buf[1], buf[4], buf[2], buf[3], ws.F, ws.Nw, ws.Qw, ws.Svec, ws.active)
                if not np.isfinite(st.X[0]):
                    raise FloatingPointError("integration diverged (non-finite state); reduce dt")
                st.first = False
                s0 = st.step
                st.step += n
                lo = max(rec_from - s0, 0)
                if lo < n:
                    yield tuple(b[lo:n].copy() for b in buf)
            if snapshot is None:
                snapshot = st.copy()
            if st.step >= self.n_steps:
                return
            # hand over to the next segment
            rec_from = st.step
            x_h_front = self._front(snapshot.step)
            nxt = int(np.floor((x_h_front - self.span - self.s.margin_m) / self.pitch))
            if nxt <= seg.slab_global[0]:
                raise ValueError("segment too short: the next segment would not advance")
            new_seg, new_m = self.f.build(nxt, self.n_slabs)
            self.n_segments_built += 1
            nv = m.nv
            st = _State(map_state(snapshot.X, nv, seg, new_seg), map_state(snapshot.V, nv, seg, new_seg),
                        map_state(snapshot.A, nv, seg, new_seg), map_state(snapshot.Aprev, nv, seg, new_seg),
                        snapshot.step, snapshot.first)
            if new_seg.n_dof != seg.n_dof:
                ws = Workspace(nv + new_seg.n_dof, new_seg.n_modes, new_seg.n_fasteners, nw)
            seg, m = new_seg, new_m
