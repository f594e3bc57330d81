# A larger degree sweep: 2700 runs (seed 000's sweep has 75600). As sweep_degree_small.yaml
# (both vehicles, one PSD, every degree class of the three defect types, short 40 m runs), with
# nine speeds and three irregularity seeds per speed. Evaluation holds out 275 and 325 km/h with
# their seeds, so training sees seven speeds (250-350 km/h, 10-15 km/h apart) and 21 runs per
# class and vehicle (the small sweep: 3 speeds, 6 runs).
# Generate (about 10 min on 2 free cores):
#   railmon dataset generate --config src/rail_bringup/config/sweep_degree_medium.yaml \
#       --out data/degree_medium --workers 2 --shard-size 20
name: degree_medium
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
  fastener_looseness:
    count: [1, 2, 3, 4, 5, 6, 7, 8, 9, 10, 11, 12, 13, 14, 15]
    rail: both
  ca_mortar_disengagement:
    length_m: [0.325, 0.65, 0.975, 1.3, 1.625, 1.95, 2.275, 2.6, 2.925, 3.25, 3.575, 3.9, 4.225, 4.55, 4.875, 5.2, 5.525, 5.85, 6.175, 6.5]
