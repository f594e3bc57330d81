"""Simulate one run of a sweep with rail_sim's coupled vehicle / slab-track model."""
from __future__ import annotations

import numpy as np

from rail_msgs_py.channels import side_channels, wheelset_channels
from rail_sim.dataset.store import RunData
from rail_sim.dataset.sweep import RUN_START_M, RunSpec


def simulate_run(spec: RunSpec) -> RunData:
    """Run the coupled model for ``spec``; axle-box accelerations of every wheelset.

    Channels are ``wheelset_<i>/vertical`` and ``wheelset_<i>/lateral`` (m/s^2) at
    ``spec.sampling_hz``, then, with ``spec.axle_box_sides``, ``wheelset_<i>/left/vertical`` and
    ``wheelset_<i>/right/vertical`` (the two axle boxes); the reference point is the leading
    wheelset.
    """
    from rail_sim.simulate import SimulationConfig, simulate

    cfg = SimulationConfig(
        vehicle=spec.vehicle, speed_kmh=spec.speed_kmh, length_m=spec.track_length_m,
        start_m=RUN_START_M, psd=spec.psd, irregularity_seed=spec.irregularity_seed,
        defects=tuple(dict(d) for d in spec.simulation_defects()),
        rate_hz=spec.sampling_hz, noise_percent=spec.noise_percent, noise_seed=spec.noise_seed)
    res = simulate(cfg)
    nw = res.n_wheelsets
    accel = np.empty((2 * nw, res.acc_vertical.shape[1]), dtype=np.float32)
    accel[0::2] = res.acc_vertical
    accel[1::2] = res.acc_lateral
    channels = wheelset_channels(nw)
    if spec.axle_box_sides:
        sides = res.acc_axle_box_vertical.reshape(2 * nw, -1).astype(np.float32)
        accel = np.concatenate([accel, sides])
        channels += side_channels(nw, ('vertical',))
    mileage = res.mileage_m
    return RunData(accel=accel, channels=channels, sample_rate_hz=float(res.rate_hz),
                   start_mileage_m=float(mileage[0, 0]), speed_mps=cfg.speed_m_s,
                   wheelset_offsets_m=mileage[0, 0] - mileage[:, 0])
