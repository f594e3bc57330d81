# One-rail fastener looseness for training: 2604 runs. As sweep_degree_large.yaml (both vehicles,
# one PSD, 21 speeds 250-350 km/h every 5 km/h, two irregularity seeds per speed, 40 m runs) with
# the 15 loose-fastener counts on the left rail alone and on the right rail alone, on new tracks
# (sweep seed 2033). With data/degree_large (both rails) the fastener models see every count on
# both rails, on the left and on the right: 114 training runs per class and vehicle.
# Generate (about 11 min on 2 free cores):
#   railmon dataset generate --config src/rail_bringup/config/sweep_degree_fastener_one_rail.yaml \
#       --out data/degree_fastener_one_rail --workers 2 --shard-size 20
# and train on both folders: --degree-data data/degree_large data/degree_fastener_one_rail
name: degree_fastener_one_rail
seed: 2033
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
    rail: [left, right]
