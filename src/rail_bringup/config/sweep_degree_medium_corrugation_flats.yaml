# The corrugation part of sweep_degree_medium.yaml (the same seed, speeds, seeds per speed and 6 m corrugations at
# 0.12 and 0.15 m) with wheel_flats on a seeded half of the defective runs: one flat on a wheelset drawn from 1-4,
# either side, 30-80 mm long and 0.05-0.5 mm deep (smoothed form), at any phase; the twins have none. 756 runs and
# their twins. With sweep_degree_corrugation_flats.yaml and sweep_degree_corrugation_short_flats.yaml the training
# data of the second flat-trained corrugation candidate (README_degree, "Flat-trained corrugation models"; not shipped): the first
# candidate lacked these 6 m corrugations and missed them on the stream.
# Generate (about 6 min on 2 free cores):
#   railmon dataset generate --config src/rail_bringup/config/sweep_degree_medium_corrugation_flats.yaml \
#       --out data/degree_medium_corrugation_flats --workers 2 --shard-size 20
name: degree_medium_corrugation_flats
seed: 2028
vehicles: [CRH3, CRH2]
psds: [chinese_hsr]
speeds_kmh: [250, 260, 275, 290, 300, 310, 325, 340, 350]
seeds_per_speed: 3
sampling_hz: 10000
track: {length_m: 40, defect_start_m: 6}
noise: {white_percent: 0}
healthy_twins: true
defects:
  rail_corrugation:
    depth_mm: [0.04, 0.05, 0.06, 0.07, 0.08, 0.09, 0.10]
    wavelength_m: [0.12, 0.15]
    length_m: 6
    rail: both
wheel_flats:
  fraction: 0.5
  length_mm: {low: 30, high: 80}
  depth_mm: {low: 0.05, high: 0.5}
  wheelsets: [1, 2, 3, 4]
