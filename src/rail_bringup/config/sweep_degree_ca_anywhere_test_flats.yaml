# sweep_degree_ca_anywhere_test.yaml (the CA models' held-out check: 275 / 325 km/h, new tracks,
# voids anywhere in a slab) with a flat wheel on a seeded half of its defective runs, as in
# sweep_degree_fastener_settled_flats.yaml (30-80 mm, 0.05-0.5 mm deep, any wheelset and side);
# the runs without a flat are the test sweep's. 168 runs (about 3 min on 2 cores). Read with
#   railmon evaluate --report reports --degree-data data/degree_ca_anywhere_test_flats --degree-models \
#       --degree-defects ca_void --degree-start-jitter 2.5 --degree-all-speeds --degree-group-by wheel_flat \
#       --degree-out DIR
name: degree_ca_anywhere_test_flats
seed: 2036
vehicles: [CRH3, CRH2]
psds: [chinese_hsr]
speeds_kmh: [275, 325]
seeds_per_speed: 2
sampling_hz: 10000
track: {length_m: 50, defect_start_m: {low: 6.0, high: 12.5}}
noise: {white_percent: 0}
healthy_twins: true
defects:
  ca_mortar_disengagement:
    length_m: [0.325, 0.65, 0.975, 1.3, 1.625, 1.95, 2.275, 2.6, 2.925, 3.25, 3.575, 3.9, 4.225, 4.55, 4.875, 5.2, 5.525, 5.85, 6.175, 6.5]
wheel_flats:
  fraction: 0.5
  length_mm: {low: 30, high: 80}
  depth_mm: {low: 0.05, high: 0.5}
  wheelsets: [1, 2, 3, 4]
