# An evaluation sweep for the fastener models with each group's start drawn uniformly over one slab
# pitch (6.0-12.5 m of a 50 m run), as sweep_degree_ca_anywhere_test.yaml does for CA voids, instead
# of every group starting at 6 m (one place against the slab joints, as in all training sweeps).
# 360 defective runs (+ 8 healthy ones, one per track): both vehicles, the held-out speeds 275 and
# 325 km/h, two new irregularity seeds per speed (sweep seed 2042), counts 1-15 on both rails, on the
# left and on the right rail. No training reads it:
#   railmon dataset generate --config src/rail_bringup/config/sweep_degree_fastener_anywhere_test.yaml \
#       --out data/degree_fastener_anywhere_test --workers 2 --shard-size 20
#   railmon evaluate --report reports --degree-out DIR --degree-data data/degree_fastener_anywhere_test \
#       --degree-models --degree-defects fastener_looseness --degree-group-by rail --degree-all-speeds \
#       --degree-start-jitter 2.5
name: degree_fastener_anywhere_test
seed: 2042
vehicles: [CRH3, CRH2]
psds: [chinese_hsr]
speeds_kmh: [275, 325]
seeds_per_speed: 2
sampling_hz: 10000
track: {length_m: 50, defect_start_m: {low: 6.0, high: 12.5}}
noise: {white_percent: 0}
healthy_twins: true
defects:
  fastener_looseness:
    count: [1, 2, 3, 4, 5, 6, 7, 8, 9, 10, 11, 12, 13, 14, 15]
    rail: [both, left, right]
