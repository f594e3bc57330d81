# Loose fasteners met by a settled vehicle, half of the runs on a vehicle with a flat wheel:
# sweep_degree_fastener_settled.yaml (the same seed, grid and tracks: the runs without a flat are
# its runs) with wheel_flats on a seeded half of the defective runs: one flat on a wheelset drawn
# from 1-4, either side, 30-80 mm long and 0.05-0.5 mm deep (smoothed form), at any phase. The
# healthy twins have none: they are the track's normal-condition reference, as the features
# node's reference bag is (README_degree, "A flat wheel on the running vehicle").
# 3864 runs. Generate (about 30 min on 2 free cores):
#   railmon dataset generate --config src/rail_bringup/config/sweep_degree_fastener_settled_flats.yaml \
#       --out data/degree_fastener_settled_flats --workers 2 --shard-size 20
name: degree_fastener_settled_flats
seed: 2039
vehicles: [CRH3, CRH2]
psds: [chinese_hsr]
speeds_kmh: [250, 255, 260, 265, 270, 275, 280, 285, 290, 295, 300, 305, 310, 315, 320, 325, 330, 335, 340, 345, 350]
seeds_per_speed: 2
sampling_hz: 10000
track: {length_m: 64, defect_start_m: 30}
noise: {white_percent: 0}
healthy_twins: true
axle_box_sides: true
defects:
  fastener_looseness:
    count: [1, 2, 3, 4, 5, 6, 7, 8, 9, 10, 11, 12, 13, 14, 15]
    rail: [both, left, right]
wheel_flats:
  fraction: 0.5
  length_mm: {low: 30, high: 80}
  depth_mm: {low: 0.05, high: 0.5}
  wheelsets: [1, 2, 3, 4]
