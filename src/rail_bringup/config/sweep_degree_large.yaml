# The degree sweep for loose fasteners and CA voids: 3024 runs. As sweep_degree_medium.yaml (both
# vehicles, one PSD, every degree class, 40 m runs), with 21 speeds, 250-350 km/h every 5 km/h, and
# two irregularity seeds per speed. Evaluation holds out 275 and 325 km/h with their seeds, so
# training sees 19 speeds and 38 runs per class and vehicle (the medium sweep: 7 speeds, 21 runs).
# Corrugation is left out: its model reads gain-normalised inputs and is trained on the medium sweep.
# Generate (about 20 min on 2 free cores):
#   railmon dataset generate --config src/rail_bringup/config/sweep_degree_large.yaml \
#       --out data/degree_large --workers 2 --shard-size 20
name: degree_large
seed: 2029
vehicles: [CRH3, CRH2]
psds: [chinese_hsr]
speeds_kmh: [250, 255, 260, 265, 270, 275, 280, 285, 290, 295, 300, 305, 310, 315, 320, 325, 330, 335, 340, 345, 350]
seeds_per_speed: 2
sampling_hz: 10000
track: {length_m: 40, defect_start_m: 6}
noise: {white_percent: 0}
healthy_twins: true
defects:
  fastener_looseness:
    count: [1, 2, 3, 4, 5, 6, 7, 8, 9, 10, 11, 12, 13, 14, 15]
    rail: both
  ca_mortar_disengagement:
    length_m: [0.325, 0.65, 0.975, 1.3, 1.625, 1.95, 2.275, 2.6, 2.925, 3.25, 3.575, 3.9, 4.225, 4.55, 4.875, 5.2, 5.525, 5.85, 6.175, 6.5]
