# An evaluation sweep for the fastener models: 368 runs. Both vehicles, one PSD, 40 m runs, the
# held-out speeds 275 and 325 km/h only, two new irregularity seeds per speed (sweep seed 2032),
# every loose-fastener count 1-15 on both rails (the training case) and on the left or the right
# rail alone (outside the training sweeps), on the same tracks. No training reads it:
#   railmon dataset generate --config src/rail_bringup/config/sweep_degree_fastener_rails.yaml \
#       --out data/degree_fastener_rails --workers 2 --shard-size 20
#   railmon evaluate --report reports --degree-out reports/fastener_rails \
#       --degree-data data/degree_fastener_rails --degree-models
name: degree_fastener_rails
seed: 2032
vehicles: [CRH3, CRH2]
psds: [chinese_hsr]
speeds_kmh: [275, 325]
seeds_per_speed: 2
sampling_hz: 10000
track: {length_m: 40, defect_start_m: 6}
noise: {white_percent: 0}
healthy_twins: true
defects:
  fastener_looseness:
    count: [1, 2, 3, 4, 5, 6, 7, 8, 9, 10, 11, 12, 13, 14, 15]
    rail: [both, left, right]
