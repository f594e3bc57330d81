# Loose fasteners anywhere in a slab, for training: 3780 defective runs (+ 84 healthy ones, one per
# track). The fastener runs of sweep_degree_large.yaml (both rails) and
# sweep_degree_fastener_one_rail.yaml (left, right) in one sweep, each group's start drawn uniformly
# over one slab pitch (6.0-12.5 m of a 50 m run) instead of every group starting at 6 m (track
# coordinate 36.0 m, 3.5 m past a slab joint, with the sixth fastener of that slab), where a model
# sees one place of the group against the joints; in service (and on the stream cases) a group lies
# anywhere. Both vehicles, 21 speeds 250-350 km/h every 5 km/h, two new irregularity seeds per speed
# (sweep seed 2043); 1890 runs per vehicle, 1710 of them for training (275 and 325 km/h are held
# out), as the shipped models had.
# Generate (about 20 min on 2 free cores):
#   railmon dataset generate --config src/rail_bringup/config/sweep_degree_fastener_anywhere.yaml \
#       --out data/degree_fastener_anywhere --workers 2 --shard-size 20
name: degree_fastener_anywhere
seed: 2043
vehicles: [CRH3, CRH2]
psds: [chinese_hsr]
speeds_kmh: [250, 255, 260, 265, 270, 275, 280, 285, 290, 295, 300, 305, 310, 315, 320, 325, 330, 335, 340, 345, 350]
seeds_per_speed: 2
sampling_hz: 10000
track: {length_m: 50, defect_start_m: {low: 6.0, high: 12.5}}
noise: {white_percent: 0}
healthy_twins: true
defects:
  fastener_looseness:
    count: [1, 2, 3, 4, 5, 6, 7, 8, 9, 10, 11, 12, 13, 14, 15]
    rail: [both, left, right]
