# sweep_degree_corrugation.yaml (the same seed, grid and tracks: its runs without a flat are that sweep's runs) with
# wheel_flats on a seeded half of the defective runs: one flat on a wheelset drawn from 1-4, either side, 30-80 mm
# long and 0.05-0.5 mm deep (smoothed form), at any phase; the twins have none. Training data of the
# corrugation candidate for a vehicle judged to have a flat wheel (README_degree, "Flat-trained corrugation models"; not shipped).
# Generate (about 10 min on 2 free cores):
#   railmon dataset generate --config src/rail_bringup/config/sweep_degree_corrugation_flats.yaml \
#       --out data/degree_corrugation_flats --workers 2 --shard-size 20
name: degree_corrugation_flats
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
wheel_flats:
  fraction: 0.5
  length_mm: {low: 30, high: 80}
  depth_mm: {low: 0.05, high: 0.5}
  wheelsets: [1, 2, 3, 4]
