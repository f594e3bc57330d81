# The independent check of the side-channel fastener models: as sweep_degree_fastener_sides.yaml
# on other tracks (sweep seed 2040: irregularities no training run has) at 8 of its speeds, one
# irregularity seed each: 736 runs (about 4 min on 2 free cores):
#   railmon dataset generate --config src/rail_bringup/config/sweep_degree_fastener_sides_new.yaml \
#       --out data/degree_fastener_sides_new --workers 2 --shard-size 20
name: degree_fastener_sides_new
seed: 2040
vehicles: [CRH3, CRH2]
psds: [chinese_hsr]
speeds_kmh: [255, 265, 285, 295, 305, 315, 335, 345]
seeds_per_speed: 1
sampling_hz: 10000
track: {length_m: 40, defect_start_m: 6}
noise: {white_percent: 0}
healthy_twins: true
axle_box_sides: true
defects:
  fastener_looseness:
    count: [1, 2, 3, 4, 5, 6, 7, 8, 9, 10, 11, 12, 13, 14, 15]
    rail: [both, left, right]
