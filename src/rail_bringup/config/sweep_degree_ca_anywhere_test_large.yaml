# A larger held-out check of the CA models on voids anywhere in a slab: 80 runs per vehicle
# (sweep_degree_ca_anywhere_test.yaml) move by 1.25 points a run, too coarse to tell two models
# apart. Six speeds no degree sweep trains on (the held-out 275 and 325 km/h and four off the
# 5 km/h training grid), four new irregularity seeds each, both vehicles, each void's start drawn
# over one slab pitch as in sweep_degree_ca_anywhere.yaml. 1008 runs (about 12 min on 2 cores),
# 480 voids per vehicle, 24 per class. Read with
#   railmon evaluate --report reports --degree-data data/degree_ca_anywhere_test_large --degree-models \
#       --degree-defects ca_void --degree-start-jitter 2.5 --degree-all-speeds --degree-out DIR
name: degree_ca_anywhere_test_large
seed: 2037
vehicles: [CRH3, CRH2]
psds: [chinese_hsr]
speeds_kmh: [258, 275, 287, 313, 325, 342]
seeds_per_speed: 4
sampling_hz: 10000
track: {length_m: 50, defect_start_m: {low: 6.0, high: 12.5}}
noise: {white_percent: 0}
healthy_twins: true
defects:
  ca_mortar_disengagement:
    length_m: [0.325, 0.65, 0.975, 1.3, 1.625, 1.95, 2.275, 2.6, 2.925, 3.25, 3.575, 3.9, 4.225, 4.55, 4.875, 5.2, 5.525, 5.85, 6.175, 6.5]
