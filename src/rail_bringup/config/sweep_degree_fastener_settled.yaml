# Loose fasteners met by a settled vehicle: sweep_degree_fastener_sides.yaml with the defect 30 m
# into a 64 m run instead of 6 m into 40 m (the stream cases and the demo put it 30 m in; a
# train in service has run for kilometres). Same sweep seed 2039, both vehicles, one PSD, 21
# speeds 250-350 km/h, two irregularity seeds per speed, 15 counts x 3 rails, healthy twins,
# both axle boxes stored: 3864 runs (README_degree, "Fasteners met by a settled vehicle").
# Generate (about 32 min on 2 free cores):
#   railmon dataset generate --config src/rail_bringup/config/sweep_degree_fastener_settled.yaml \
#       --out data/degree_fastener_settled --workers 2 --shard-size 20
name: degree_fastener_settled
seed: 2039
vehicles: [CRH3, CRH2]
psds: [chinese_hsr]
speeds_kmh: [250, 255, 260, 265, 270, 275, 280, 285, 290, 295, 300, 305, 310, 315, 320, 325, 330, 335, 340, 345, 350]
seeds_per_speed: 2
sampling_hz: 10000
track: {length_m: 64, defect_start_m: 30}
noise: {white_percent: 0}
healthy_twins: true
axle_box_sides: true
defects:
  fastener_looseness:
    count: [1, 2, 3, 4, 5, 6, 7, 8, 9, 10, 11, 12, 13, 14, 15]
    rail: [both, left, right]
