# A small sweep (260 runs; the shipped stage-1 models use sweep_stage1_medium.yaml, 520 runs)
# (seed 000's sweep has 75600). One vehicle (CRH3) and one irregularity PSD (Chinese
# high-speed), five speeds and two irregularity seeds per speed, so that evaluation can hold out
# whole speeds with their seeds (`railmon train stage1 --test-speeds 325`).
# Corrugation covers 40 m so that at least one 20 m corrugation window of every wheelset lies
# wholly inside it; its depths span the three levels of seed 000 §5.1 (level 0: every other run).
# Generate (about 20 min on 2 cores):
#   railmon dataset generate --config src/rail_bringup/config/sweep_stage1_small.yaml \
#       --out data/stage1_small --workers 2 --shard-size 8
name: stage1_small
seed: 2026
vehicles: [CRH3]
psds: [chinese_hsr]
speeds_kmh: [250, 275, 300, 325, 350]
seeds_per_speed: 2
sampling_hz: 10000
track: {length_m: 100, defect_start_m: 40}
noise: {white_percent: 0}
healthy_twins: true
defects:
  rail_corrugation:
    depth_mm: [0.04, 0.05, 0.06, 0.07, 0.08, 0.09, 0.10]
    wavelength_m: [0.12, 0.14]
    length_m: 40
    rail: both
  fastener_looseness:
    count: [1, 3, 6, 10, 15]
    rail: both
  ca_mortar_disengagement:
    length_m: [0.65, 1.3, 2.6, 3.9, 5.2, 6.5]
