# The CA-void degree sweep: 3528 runs. As sweep_degree_large.yaml (both vehicles, one PSD, 21 speeds
# 250-350 km/h every 5 km/h, 40 m runs) for CA mortar voids only, with four irregularity seeds per
# speed instead of two. A short void inside one slab changes the axle-box response through the
# dynamic wheel-rail force, which the irregularity drives, so a void length is read against many
# more track realisations than a fastener count needs. Evaluation holds out 275 and 325 km/h with
# their seeds: training sees 19 speeds and 76 runs per class and vehicle (the large sweep: 38).
# Generate (about 30 min on 2 free cores):
#   railmon dataset generate --config src/rail_bringup/config/sweep_degree_ca.yaml \
#       --out data/degree_ca --workers 2 --shard-size 20
name: degree_ca
seed: 2030
vehicles: [CRH3, CRH2]
psds: [chinese_hsr]
speeds_kmh: [250, 255, 260, 265, 270, 275, 280, 285, 290, 295, 300, 305, 310, 315, 320, 325, 330, 335, 340, 345, 350]
seeds_per_speed: 4
sampling_hz: 10000
track: {length_m: 40, defect_start_m: 6}
noise: {white_percent: 0}
healthy_twins: true
defects:
  ca_mortar_disengagement:
    length_m: [0.325, 0.65, 0.975, 1.3, 1.625, 1.95, 2.275, 2.6, 2.925, 3.25, 3.575, 3.9, 4.225, 4.55, 4.875, 5.2, 5.525, 5.85, 6.175, 6.5]
