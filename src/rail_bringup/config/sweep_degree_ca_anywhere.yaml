# CA voids anywhere in a slab: sweep_degree_ca.yaml with each void's start drawn uniformly over
# one slab pitch (6.5 m: 36.0-42.5 m, i.e. 3.5 m into slab 5 to 3.5 m into slab 6), instead of
# all voids starting 3.5 m into slab 5. A void's response depends on where it lies against the
# slab joint and the fasteners (README_degree, Known limits: 2.925 and 3.25 m look alike there),
# and in service a void lies anywhere. 50 m runs, so that the last wheelset covers a 13 m span
# (+-2.5 m) from the latest start. 3528 runs, like sweep_degree_ca.yaml.
# Generate (about 40 min on 2 free cores):
#   railmon dataset generate --config src/rail_bringup/config/sweep_degree_ca_anywhere.yaml \
#       --out data/degree_ca_anywhere --workers 2 --shard-size 20
name: degree_ca_anywhere
seed: 2035
vehicles: [CRH3, CRH2]
psds: [chinese_hsr]
speeds_kmh: [250, 255, 260, 265, 270, 275, 280, 285, 290, 295, 300, 305, 310, 315, 320, 325, 330, 335, 340, 345, 350]
seeds_per_speed: 4
sampling_hz: 10000
track: {length_m: 50, defect_start_m: {low: 6.0, high: 12.5}}
noise: {white_percent: 0}
healthy_twins: true
defects:
  ca_mortar_disengagement:
    length_m: [0.325, 0.65, 0.975, 1.3, 1.625, 1.95, 2.275, 2.6, 2.925, 3.25, 3.575, 3.9, 4.225, 4.55, 4.875, 5.2, 5.525, 5.85, 6.175, 6.5]
