# The corrugation degree sweep: 1508 runs. Both vehicles, one PSD, 40 m runs, corrugation only, with
# the paper's four wavelengths (120-150 mm, seed 000 Sect. 3) and seven depths, and corrugations
# 20 m long: longer than the 12 m degree span, so the span reads the steady response, as it does on
# a real corrugated stretch (the medium sweep's 6 m corrugations filled half of the span and read
# 7-9 % low behind their entry transient). 13 speeds, 250-350 km/h every 10 km/h plus the held-out
# 275 and 325 km/h, two irregularity seeds per speed. Evaluation holds out 275 and 325 km/h with
# their seeds: training sees 11 speeds and 88 runs per depth class and vehicle (the medium sweep:
# 7 speeds, 42), 112 runs per vehicle are held out.
# Generate (about 10 min on 2 free cores; copy data/degree_medium/corrugation_gain_*.json into the
# new folder to reuse the simulated vehicle gains):
#   railmon dataset generate --config src/rail_bringup/config/sweep_degree_corrugation.yaml \
#       --out data/degree_corrugation --workers 2 --shard-size 20
name: degree_corrugation
seed: 2031
vehicles: [CRH3, CRH2]
psds: [chinese_hsr]
speeds_kmh: [250, 260, 270, 275, 280, 290, 300, 310, 320, 325, 330, 340, 350]
seeds_per_speed: 2
sampling_hz: 10000
track: {length_m: 40, defect_start_m: 6}
noise: {white_percent: 0}
healthy_twins: true
defects:
  rail_corrugation:
    depth_mm: [0.04, 0.05, 0.06, 0.07, 0.08, 0.09, 0.10]
    wavelength_m: [0.12, 0.13, 0.14, 0.15]
    length_m: 20
    rail: both
