"""Zhai's explicit integration against scipy's solve_ivp on the same coupled model (short case).

    python benchmarks/sim_vs_solve_ivp.py [--duration-s 0.03]

CRH3 at 300 km/h on CRTS II with a dipped joint (seed 003 geometry) under the leading wheelset, from
the same static-equilibrium state. The reference is DOP853 with tight tolerances on the first-order
form y = (X, V), y' = (V, A(X, V, t)), A from the same compiled right-hand side as the Zhai kernel
(``rail_sim.solver.coupled_accel``). Prints the wheel-rail force error of Zhai at dt = 1e-4 s and
5e-5 s and of RK45 against the reference, and the wall-time ratios.
"""
import argparse
import time

import numpy as np
from scipy.integrate import solve_ivp

from rail_sim.defects import DippedJoint
from rail_sim.simulate import SimulationConfig, _setup
from rail_sim.solver import Workspace, coupled_accel, zhai_run


def main():
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument('--duration-s', type=float, default=0.03)
    ap.add_argument('--case', choices=('joint', 'irregularity'), default='joint',
                    help='dipped joint under the leading wheelset, or Chinese HSR irregularity only')
    args = ap.parse_args()
    if args.case == 'joint':
        cfg = SimulationConfig(vehicle='CRH3', speed_kmh=300.0, length_m=10.0, start_m=30.0, psd='none', run_in_s=0.0,
                               defects=(DippedJoint(start_m=30.3, length_m=0.6, angle_rad=0.004),))
    else:
        cfg = SimulationConfig(vehicle='CRH3', speed_kmh=300.0, length_m=10.0, start_m=30.0, run_in_s=0.0,
                               psd='chinese_hsr', irregularity_seed=1)
    veh, sol = _setup(cfg)
    seg, m = sol.f.build(sol.first_slab0, sol.n_slabs)
    nw = veh.n_wheelsets
    ws = Workspace(veh.n_dof + seg.n_dof, seg.n_modes, seg.n_fasteners, nw)
    st0 = sol._initial_state(seg, m, ws)
    n = st0.X.size
    T = args.duration_s
    k_out = int(round(T / 1e-4))
    t_out = np.arange(1, k_out + 1) * 1e-4
    T = t_out[-1]

    def zhai(dt):
        st = st0.copy()
        k = int(round(T / dt))
        b = [np.empty((k, nw)), np.empty((k, nw)), np.empty((k, nw)), np.empty((k, nw, 2)), np.empty((k, nw, 2))]
        t0 = time.perf_counter()
        zhai_run(st.X, st.V, st.A, st.Aprev, 0, dt, k, True, m, 0.5, 0.5, *b, ws.F, ws.Nw, ws.Qw, ws.Svec,
                 ws.active)
        wall = time.perf_counter() - t0
        stride = int(round(1e-4 / dt))
        return b[3][stride - 1::stride, 0, :], wall

    zhai(1e-4)   # warm-up (numba cache)
    A = np.empty(n)
    nfev = [0]

    def rhs(t, y):
        nfev[0] += 1
        coupled_accel(y[:n], y[n:], t, m, A, ws.F, ws.Nw, ws.Qw, ws.Svec, ws.active, True)
        return np.concatenate([y[n:], A])

    def ivp(method, rtol, atol):
        nfev[0] = 0
        y0 = np.concatenate([st0.X, st0.V])
        t0 = time.perf_counter()
        r = solve_ivp(rhs, (0.0, T), y0, method=method, t_eval=t_out, rtol=rtol, atol=atol)
        wall = time.perf_counter() - t0
        N = np.empty((t_out.size, 2))
        for i, t in enumerate(t_out):
            coupled_accel(r.y[:n, i], r.y[n:, i], t, m, A, ws.F, ws.Nw, ws.Qw, ws.Svec, ws.active, True)
            N[i] = ws.Nw[0]
        return N, wall, nfev[0]

    ref, w_ref, f_ref = ivp('DOP853', 1e-10, 1e-13)
    N4, w4 = zhai(1e-4)
    N5, w5 = zhai(5e-5)
    Nrk, wrk, frk = ivp('RK45', 1e-6, 1e-10)
    scale = np.std(ref)
    what = 'leading wheelset over a dipped joint' if args.case == 'joint' else 'Chinese HSR irregularity'
    print(f'{T * 1e3:.0f} ms, {what}; wheel-rail force range '
          f'{ref.min() / 1e3:.1f}..{ref.max() / 1e3:.1f} kN (std {scale / 1e3:.2f} kN); '
          f'{n} DOF')
    print(f'  reference DOP853 rtol 1e-10: {w_ref:.2f} s wall, {f_ref} evaluations')
    for name, N, w in (('Zhai dt = 1e-4 s', N4, w4), ('Zhai dt = 5e-5 s', N5, w5), ('RK45 rtol 1e-6', Nrk, wrk)):
        err = N - ref
        print(f'  {name:17s}: RMSE {np.sqrt(np.mean(err ** 2)):8.2f} N ({np.sqrt(np.mean(err ** 2)) / scale:.2%} of std), '
              f'max {np.abs(err).max():8.2f} N, wall {w:.3f} s, speed ratio vs DOP853 {w_ref / w:7.1f}x')
    e4 = np.sqrt(np.mean((N4 - ref) ** 2))
    e5 = np.sqrt(np.mean((N5 - ref) ** 2))
    print(f'  Zhai dt = 1e-4 s vs RK45: speed ratio {wrk / w4:.0f}x')
    print(f'  Zhai convergence: error ratio dt 1e-4 / 5e-5 = {e4 / e5:.2f} (2nd order -> 4)')


if __name__ == '__main__':
    main()
