# Loose fasteners on both rails, on the left rail and on the right rail, with each axle box's own
# vertical acceleration stored (axle_box_sides): the data of the side-channel fastener models
# (README_degree, "Left and right axle boxes"). 3864 runs: both vehicles, one PSD, 21 speeds
# 250-350 km/h every 5 km/h, two irregularity seeds per speed, 40 m runs, 15 counts x 3 rails,
# healthy twins; sweep seed 2039 (new tracks). Generate (about 20 min on 2 free cores):
#   railmon dataset generate --config src/rail_bringup/config/sweep_degree_fastener_sides.yaml \
#       --out data/degree_fastener_sides --workers 2 --shard-size 20
name: degree_fastener_sides
seed: 2039
vehicles: [CRH3, CRH2]
psds: [chinese_hsr]
speeds_kmh: [250, 255, 260, 265, 270, 275, 280, 285, 290, 295, 300, 305, 310, 315, 320, 325, 330, 335, 340, 345, 350]
seeds_per_speed: 2
sampling_hz: 10000
track: {length_m: 40, defect_start_m: 6}
noise: {white_percent: 0}
healthy_twins: true
axle_box_sides: true
defects:
  fastener_looseness:
    count: [1, 2, 3, 4, 5, 6, 7, 8, 9, 10, 11, 12, 13, 14, 15]
    rail: [both, left, right]
