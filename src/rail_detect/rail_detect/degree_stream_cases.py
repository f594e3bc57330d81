"""Read defect degrees from simulated streams the way the detector node does (no rclpy).

Held-out tables read spans cut from the dataset factory's runs. This check goes through the node's
own path instead: a short slab track (no sweep has it) is simulated with one defect, the stream
and its healthy twin's reference go through :class:`~rail_detect.degree_attacher.DegreeAttacher`,
and a stage-1 report asks for the degree, as the detector would send it. A support defect
(fasteners, CA void) starts ``offset`` metres into a stage-1 support window and the report starts
at that window boundary, so the true start is anywhere in the window, which is what the shipped
models are trained for. A corrugation report starts where the corrugation starts (stage 1
locates it to the centimetre); its cases (:func:`corrugation_cases`, ``--defects
rail_corrugation``) vary depth, wavelength and corrugated length.

``python -m rail_detect.degree_stream_cases --out DIR`` writes ``stream_cases.json`` and
``stream_cases.md``; ``--models DIR`` reads other models than the shipped ones; ``--speed-kmh`` and
``--seed`` take several values, and every case is then read on each speed and track realisation.
``--wheel-flat-depth-mm D`` puts a flat wheel on the running vehicle of every case (not on the
healthy twin) and tells the attacher that its wheelset is flat before the report comes, as the
detector's wheel-flat rule does (the node's support windows wait for it); ``--no-flat-models``
reads such cases without the models trained with wheel flats.
"""
from __future__ import annotations

import argparse
import json
import math
from dataclasses import asdict, dataclass
from pathlib import Path
from typing import Any, Iterable, Sequence

__all__ = ["StreamCase", "corrugation_cases", "default_cases", "read_stream_cases", "summarise", "main"]

#: Start of the stage-1 support window the defects start in, m (track mileage).
WINDOW_START_M = 60.0


@dataclass(frozen=True)
class StreamCase:
    """One defect on the stream.

    ``degree``: loose fasteners (count), CA void length (m) or corrugation depth (mm); ``rail``:
    ``both``, ``left`` or ``right`` (fasteners only); ``offset_m``: where the defect starts after
    the report's start, m; ``wavelength_m`` and ``length_m``: the corrugation's wavelength and
    corrugated length, m (corrugation only).
    """

    defect_type: str
    degree: float
    offset_m: float
    rail: str = "both"
    wavelength_m: float = 0.0
    length_m: float = 0.0


def default_cases() -> list[StreamCase]:
    """3, 6, 10 loose fasteners on both rails and on the left rail; CA voids of 1.3, 3.25 and
    5.2 m; each starting 0, 1, 2.5, 3.2 and 4.5 m into the window."""
    offsets = (0.0, 1.0, 2.5, 3.2, 4.5)
    cases = [StreamCase("fastener_looseness", n, o, rail) for rail in ("both", "left")
             for n in (3, 6, 10) for o in offsets]
    cases += [StreamCase("ca_mortar_disengagement", length, o) for length in (1.3, 3.25, 5.2) for o in offsets]
    return cases


def corrugation_cases() -> list[StreamCase]:
    """Corrugations 0.04, 0.07 and 0.10 mm deep at the paper's four wavelengths (0.12-0.15 m),
    6 m and 20 m long, on both rails; the report starts at the corrugation's start."""
    return [StreamCase("rail_corrugation", depth, 0.0, wavelength_m=lam, length_m=length)
            for depth in (0.04, 0.07, 0.10) for lam in (0.12, 0.13, 0.14, 0.15) for length in (6.0, 20.0)]


def _scenario(case: StreamCase, vehicle: str, speed_kmh: float, seed: int,
              noise_percent: float = 1.0, axle_box_sides: bool = False) -> dict[str, Any]:
    defect: dict[str, Any] = {"type": case.defect_type, "start_m": WINDOW_START_M + case.offset_m}
    if case.defect_type == "fastener_looseness":
        defect.update(count=int(case.degree), rail=case.rail)
    elif case.defect_type == "ca_mortar_disengagement":
        defect.update(length_m=float(case.degree))
    elif case.defect_type == "rail_corrugation":
        defect.update(depth_mm=float(case.degree), wavelength_m=float(case.wavelength_m),
                      length_m=float(case.length_m), rail="both")
    else:
        raise ValueError(f"defect_type must be 'fastener_looseness', 'ca_mortar_disengagement' or "
                         f"'rail_corrugation'; got {case.defect_type!r}")
    return {"name": "stream_case", "vehicle": vehicle, "speed_kmh": speed_kmh, "sampling_hz": 10000,
            "seed": seed, "track": {"type": "crts2_slab", "length_m": 110, "start_mileage_m": 0,
                                    "irregularity": {"psd": "chinese_hsr", "seed": seed + 1}},
            "noise": {"white_percent": float(noise_percent)}, "defects": [defect],
            **({"axle_box_sides": True} if axle_box_sides else {})}


def read_stream_cases(cases: Iterable[StreamCase], models_dir: str | Path | None = None,
                      vehicle: str = "CRH3", speed_kmh: float = 300.0, seed: int = 6,
                      window_length_m: float = 5.0, progress: bool = True,
                      noise_percent: float = 1.0, start_shifts_m: Sequence[float] | None = None,
                      axle_box_sides: bool = False, wheel_flat: dict[str, Any] | None = None,
                      flat_models: bool = True) -> list[dict[str, Any]]:
    """Simulate each case and read its degree through the node's path.

    ``noise_percent``: white measurement noise, % of RMS, on the stream and on the healthy
    twin that gives the reference (each with its own noise seed). ``start_shifts_m``: as
    ``DegreeEstimator`` (default the node's: one read). ``axle_box_sides``: the stream and the
    reference have one sensor per axle box (a side-channel model is then used where there is one).
    Returns one row per case: the case, the degree read, the stage and model, and the error.
    All cases share one track, irregularity and reference (the healthy twin of the first).
    ``wheel_flat``: a scenario ``wheel_flat`` defect mapping (``wheelset``, ``side``,
    ``length_mm``, ``depth_mm``) added to every case's run, its wheelset given to the attacher as
    judged flat; ``flat_models``: as ``DegreeEstimator``.
    """
    from rail_features.reference import TrackReference, healthy_twin
    from rail_msgs_py.codecs import Defect
    from rail_sim.scenario import parse_scenario
    from rail_sim.streaming import stream_scenario
    from tqdm import tqdm

    from rail_detect.degree_attacher import DegreeAttacher
    from rail_detect.degree_estimator import DegreeEstimator

    cases = list(cases)
    if not cases:
        raise ValueError("cases: at least one StreamCase is needed")
    estimator = DegreeEstimator.from_directory(models_dir, start_shifts_m=start_shifts_m, flat_models=flat_models)
    flat = None if wheel_flat is None else {"type": "wheel_flat", **dict(wheel_flat)}
    twin = healthy_twin(parse_scenario(_scenario(cases[0], vehicle, speed_kmh, seed, noise_percent, axle_box_sides)))
    reference = TrackReference.from_blocks(b.block for b in stream_scenario(twin, 0.1))
    rows = []
    for i, case in enumerate(tqdm(cases, desc="stream cases", disable=not progress)):
        spec = _scenario(case, vehicle, speed_kmh, seed, noise_percent, axle_box_sides)
        if flat is not None:
            spec["defects"] = spec["defects"] + [flat]
        scen = parse_scenario(spec)
        att = DegreeAttacher(estimator, reference, window_length_m=window_length_m)
        if flat is not None:
            att.set_flat_wheelsets({int(flat["wheelset"])})
        for b in stream_scenario(scen, 0.1):
            att.on_block(b.block)
        end = WINDOW_START_M + (case.length_m if case.defect_type == "rail_corrugation" else 2 * window_length_m)
        report = Defect(defect_type=case.defect_type, severity_level=1, mileage_start_m=WINDOW_START_M,
                        mileage_end_m=end, confidence=1.0, stage="svm", defect_id=f"case-{i}", vehicle_type=vehicle)
        d = att.on_report(report)
        read = float(d.degree) if att.failures == 0 and math.isfinite(d.degree) else math.nan
        rows.append({**asdict(case), "speed_kmh": float(speed_kmh), "seed": int(seed),
                     "noise_percent": float(noise_percent), "read": read,
                     "error": read - case.degree, "unit": d.degree_unit,
                     "wheel_flat": dict(wheel_flat) if wheel_flat is not None else None,
                     "flat_model": bool(d.evidence.get("degree_flat_model", 0.0)),
                     "stage": d.stage, "model": d.model_version, "failure": att.last_error or ""})
    return rows


def _step(defect_type: str) -> float:
    """Spacing of the degree classes of a defect type (1 fastener, 0.325 m of void, 0.01 mm of depth)."""
    from rail_detect.degree_classes import degree_classes
    from rail_detect.degree_estimator import DegreeEstimator

    v = degree_classes(DegreeEstimator.defect_key(defect_type)).values
    return float(v[1] - v[0])


def summarise(rows: Sequence[dict[str, Any]]) -> dict[str, dict[str, Any]]:
    """Per defect type and rail: cases, read exactly, within one class, within two classes."""
    out: dict[str, dict[str, Any]] = {}
    for r in rows:
        key = r["defect_type"] if r["defect_type"] != "fastener_looseness" else f"fastener_looseness/{r['rail']}"
        s = out.setdefault(key, {"cases": 0, "exact": 0, "within_one": 0, "within_two": 0})
        k = abs(r["error"]) / _step(r["defect_type"])
        s["cases"] += 1
        s["exact"] += int(k < 0.5)
        s["within_one"] += int(k < 1.5)
        s["within_two"] += int(k < 2.5)
    return out


def _markdown(rows: Sequence[dict[str, Any]], vehicle: str, speeds_kmh: Sequence[float],
              seeds: Sequence[int], noise_percent: float = 1.0) -> str:
    speeds = ", ".join(f"{v:g}" for v in speeds_kmh)
    lines = [f"# Degrees read from simulated streams ({vehicle}, {speeds} km/h, 110 m slab track)", "",
             f"Each defect starts `offset` m after the report's start, {WINDOW_START_M:g} m: a support "
             "defect into the stage-1 window that starts there (the report gives the window start, as the "
             "detector does), a corrugation (rail: wavelength x length) at it. Track seeds: "
             + ", ".join(str(s) for s in seeds) + f"; white noise {noise_percent:g} % of RMS.", "",
             "| defect | rail | true | offset (m) | speed (km/h) | seed | read | stage | model |",
             "|---|---|---|---|---|---|---|---|---|"]
    for r in rows:
        rail = (f"{r['rail']}, {r['wavelength_m']:g} m x {r['length_m']:g} m" if r.get("length_m") else r['rail'])
        lines.append(f"| {r['defect_type']} | {rail} | {r['degree']:g} | {r['offset_m']:g} | "
                     f"{r['speed_kmh']:g} | {r['seed']} | {r['read']:.4g} | {r['stage']} | {r['model']} |")
    lines += ["", "| defect / rail | cases | exact | within one class | within two classes |",
              "|---|---|---|---|---|"]
    for k, s in summarise(rows).items():
        lines.append(f"| {k} | {s['cases']} | {s['exact']} | {s['within_one']} | {s['within_two']} |")
    return "\n".join(lines) + "\n"


def main(argv: Sequence[str] | None = None) -> int:
    p = argparse.ArgumentParser(prog="python -m rail_detect.degree_stream_cases", description=__doc__.split("\n")[0])
    p.add_argument("--out", required=True, help="output directory (stream_cases.json, stream_cases.md)")
    p.add_argument("--models", default=None, help="degree model directory (default: the shipped models)")
    p.add_argument("--vehicle", default="CRH3")
    p.add_argument("--speed-kmh", type=float, nargs="+", default=[300.0],
                   help="train speeds, km/h; every case is read at each")
    p.add_argument("--seed", type=int, nargs="+", default=[6],
                   help="scenario seeds (the irregularity draws seed + 1); every case is read on each")
    p.add_argument("--noise-percent", type=float, default=1.0,
                   help="white measurement noise on the stream and its reference, %% of RMS")
    p.add_argument("--start-shifts", type=float, nargs="+", default=None, metavar="M",
                   help="start shifts (m) averaged by models trained for an uncertain start (default: the node's, one read)")
    p.add_argument("--axle-box-sides", action="store_true",
                   help="one sensor per axle box on the stream and its reference (default: one per wheelset)")
    p.add_argument("--defects", nargs="+", choices=("fastener_looseness", "ca_mortar_disengagement", "rail_corrugation"),
                   default=("fastener_looseness", "ca_mortar_disengagement"),
                   help="defect types to read (default: the support defects; rail_corrugation: corrugation_cases)")
    p.add_argument("--wheel-flat-depth-mm", type=float, default=None, metavar="D",
                   help="a flat wheel of this depth (mm, smoothed form) on the running vehicle of every case, "
                        "judged flat before the report (default: none)")
    p.add_argument("--wheel-flat-length-mm", type=float, default=50.0, help="its length, mm (default 50)")
    p.add_argument("--wheel-flat-wheelset", type=int, default=2, help="its wheelset, 1-based (default 2)")
    p.add_argument("--wheel-flat-side", choices=("left", "right"), default="left", help="its side (default left)")
    p.add_argument("--no-flat-models", action="store_true",
                   help="never read with the models trained with wheel flats (DegreeEstimator flat_models=False)")
    a = p.parse_args(argv)
    flat = None if a.wheel_flat_depth_mm is None else {
        "wheelset": a.wheel_flat_wheelset, "side": a.wheel_flat_side,
        "length_mm": a.wheel_flat_length_mm, "depth_mm": a.wheel_flat_depth_mm}
    cases = [c for c in default_cases() + corrugation_cases() if c.defect_type in a.defects]
    rows = [r for v in a.speed_kmh for seed in a.seed
            for r in read_stream_cases(cases, a.models, a.vehicle, v, seed, noise_percent=a.noise_percent,
                                       start_shifts_m=a.start_shifts, axle_box_sides=a.axle_box_sides,
                                       wheel_flat=flat, flat_models=not a.no_flat_models)]
    out = Path(a.out)
    out.mkdir(parents=True, exist_ok=True)
    (out / "stream_cases.json").write_text(json.dumps({"vehicle": a.vehicle, "speed_kmh": a.speed_kmh,
                                                       "seed": a.seed, "noise_percent": a.noise_percent,
                                                       "wheel_flat": flat, "flat_models": not a.no_flat_models, "rows": rows,
                                                       "summary": summarise(rows)}, indent=1))
    md = _markdown(rows, a.vehicle, a.speed_kmh, a.seed, a.noise_percent)
    (out / "stream_cases.md").write_text(md)
    print(md)
    return 0


if __name__ == "__main__":  # pragma: no cover
    raise SystemExit(main())
