"""Run a scenario as a stream of axle-box acceleration blocks, with its ground truth.

This is the library half of the simulator node: it turns a :class:`~rail_sim.scenario.Scenario`
into a :class:`~rail_sim.simulate.SimulationConfig`, runs the segmental solver block by block
(:func:`rail_sim.simulate.iter_blocks`) and yields :class:`rail_msgs_py.codecs.AccelerationBlock`
records with track mileage, so the node only publishes. Memory stays flat for any track length.

Mileage: the scenario's track runs from ``start_mileage_m`` (track coordinate 0) for
``length_m``. The vehicle reference point is the leading wheelset; it starts at track coordinate
:data:`RUN_START_M` so that the trailing wheelsets start on the track too, and the run ends when
it reaches the end of the track.

Channels: ``wheelset_<i>/vertical`` and ``wheelset_<i>/lateral`` per wheelset, or, for a scenario
with ``axle_box_sides``, one sensor per axle box: ``wheelset_<i>/left/vertical``,
``wheelset_<i>/left/lateral``, ``wheelset_<i>/right/vertical``, ``wheelset_<i>/right/lateral``
(:attr:`rail_sim.simulate.SimulationResult.acc_axle_box_vertical` and ``acc_axle_box_lateral``).
"""
from __future__ import annotations

from dataclasses import dataclass
from typing import Iterator

import numpy as np

from rail_msgs_py.channels import stream_channels
from rail_msgs_py.codecs import AccelerationBlock, DefectTruth, ScenarioTruth
from rail_sim.dataset.sweep import RUN_START_M
from rail_sim.scenario import Scenario


def simulation_config(scenario: Scenario, progress: bool = False):
    """The :class:`~rail_sim.simulate.SimulationConfig` of a scenario.

    Raises
    ------
    ValueError
        If the track is too short for the vehicle to start on it.
    """
    from rail_sim.simulate import SimulationConfig

    run_length = scenario.length_m - RUN_START_M
    if run_length <= 0:
        raise ValueError(f'track.length_m: {scenario.length_m} m is too short; the leading '
                         f'wheelset starts {RUN_START_M} m into the track')
    band = scenario.irregularity.wavelength_band_m
    kwargs = {} if band is None else {'wavelength_band_m': band}
    return SimulationConfig(
        vehicle=scenario.vehicle, speed_kmh=scenario.speed_kmh, length_m=run_length,
        start_m=RUN_START_M, psd=scenario.irregularity.psd,
        irregularity_seed=scenario.irregularity.seed, defects=tuple(scenario.defects),
        rate_hz=scenario.sampling_hz, noise_percent=scenario.noise_white_percent,
        noise_seed=scenario.seed, progress=progress, **kwargs)


def ground_truth(scenario: Scenario) -> ScenarioTruth:
    """What the scenario really contains, with absolute mileages (m)."""
    defects = []
    for d in scenario.defects:
        params = {k: float(v) for k, v in d.to_params().items()
                  if isinstance(v, (int, float)) and not isinstance(v, bool)
                  and k not in ('start_m', 'wheelset')}
        span = d.span_m()
        if span is None:  # a wheel defect
            defects.append(DefectTruth(d.type_name, 0.0, 0.0, params,
                                       side=getattr(d, 'side', ''),
                                       wheelset=int(getattr(d, 'wheelset', -1))))
        else:
            defects.append(DefectTruth(d.type_name, scenario.start_mileage_m + span[0],
                                       scenario.start_mileage_m + span[1], params,
                                       side=getattr(d, 'rail', '') or ''))
    return ScenarioTruth(
        scenario=scenario.name, vehicle_type=scenario.vehicle, vehicle_id=scenario.vehicle_id,
        track_start_mileage_m=scenario.start_mileage_m,
        track_end_mileage_m=scenario.start_mileage_m + scenario.length_m,
        speed_mps=scenario.speed_mps, defects=tuple(defects),
        irregularity_psd=scenario.irregularity.psd,
        irregularity_seed=scenario.irregularity.seed)


@dataclass(frozen=True)
class StreamedBlock:
    """One block of the stream: the acceleration record and the simulated time span (s)."""

    block: AccelerationBlock
    t_start_s: float
    t_end_s: float


def stream_scenario(scenario: Scenario, chunk_s: float = 0.1, stamp_origin_ns: int = 0,
                    frame_id: str = 'base_link') -> Iterator[StreamedBlock]:
    """Yield the scenario's accelerations block by block (about ``chunk_s`` s each).

    ``stamp_ns`` of a block is ``stamp_origin_ns`` plus the simulated time of its first sample.
    """
    from rail_sim.simulate import iter_blocks

    if not chunk_s > 0:
        raise ValueError(f'chunk_s: must be > 0 s, got {chunk_s}')
    cfg = simulation_config(scenario)
    dt_out = 1.0 / cfg.rate_hz
    n_chunk = max(1, int(round(chunk_s * cfg.rate_hz)))
    # The solver's blocks vary in length (the anti-alias filter's lag), so re-chunk the output
    # into blocks of exactly n_chunk samples; only the last block may be shorter.
    pending: list = []
    n_pending = 0
    seq = 0

    def make(acc: np.ndarray, mileage: np.ndarray, time_s: np.ndarray) -> StreamedBlock:
        nw = mileage.shape[0]
        channels = stream_channels(nw, scenario.axle_box_sides)
        t0 = float(time_s[0])
        return StreamedBlock(
            AccelerationBlock(
                data=acc, channels=channels, sample_rate_hz=cfg.rate_hz,
                mileage_m=scenario.start_mileage_m + float(mileage[0, 0]),
                speed_mps=scenario.speed_mps, wheelset_offsets_m=mileage[0, 0] - mileage[:, 0],
                sequence=seq, stamp_ns=stamp_origin_ns + int(round(t0 * 1e9)),
                frame_id=frame_id, vehicle_id=scenario.vehicle_id,
                vehicle_type=scenario.vehicle),
            t_start_s=t0, t_end_s=float(time_s[-1]) + dt_out)

    def take(n: int) -> StreamedBlock:
        nonlocal pending, n_pending, seq
        acc = np.concatenate([p[0] for p in pending], axis=1)
        mil = np.concatenate([p[1] for p in pending], axis=1)
        tim = np.concatenate([p[2] for p in pending])
        out = make(np.ascontiguousarray(acc[:, :n]), mil[:, :n], tim[:n])
        pending = [(acc[:, n:], mil[:, n:], tim[n:])] if tim.size > n else []
        n_pending = tim.size - n
        seq += 1
        return out

    for b in iter_blocks(cfg, block_s=chunk_s):
        nw, n = b.acc_vertical.shape
        if scenario.axle_box_sides:   # rows per wheelset: left v, left lat, right v, right lat
            acc = np.stack([b.acc_axle_box_vertical, b.acc_axle_box_lateral], axis=2).reshape(4 * nw, n)
            acc = acc.astype(np.float32)
        else:
            acc = np.empty((2 * nw, n), dtype=np.float32)
            acc[0::2] = b.acc_vertical
            acc[1::2] = b.acc_lateral
        pending.append((acc, b.mileage_m, b.time_s))
        n_pending += n
        while n_pending >= n_chunk:
            yield take(n_chunk)
    if n_pending:
        yield take(n_pending)
