# Short corrugations at the middle wavelengths: 780 runs. As sweep_degree_corrugation.yaml (both
# vehicles, one PSD, 40 m runs, 13 speeds 250-350 km/h with the held-out 275 and 325, two seeds per
# speed, sweep seed 2034) with 6 m corrugations at 0.13 and 0.14 m, the two wavelengths the 6 m
# corrugations of sweep_degree_medium.yaml lack. At 0.13 m and 300 km/h the trailing wheelsets sit at
# a bogie-phase gain minimum, where a short corrugation's entry and exit transients outweigh its
# steady response (README_degree, "Known limits"). With data/degree_medium and data/degree_corrugation
# the corrugation models see every wavelength at both lengths.
# Generate (about 3 min on 2 free cores):
#   railmon dataset generate --config src/rail_bringup/config/sweep_degree_corrugation_short.yaml \
#       --out data/degree_corrugation_short --workers 2 --shard-size 20
name: degree_corrugation_short
seed: 2034
vehicles: [CRH3, CRH2]
psds: [chinese_hsr]
speeds_kmh: [250, 260, 270, 275, 280, 290, 300, 310, 320, 325, 330, 340, 350]
seeds_per_speed: 2
sampling_hz: 10000
track: {length_m: 40, defect_start_m: 6}
noise: {white_percent: 0}
healthy_twins: true
defects:
  rail_corrugation:
    depth_mm: [0.04, 0.05, 0.06, 0.07, 0.08, 0.09, 0.10]
    wavelength_m: [0.13, 0.14]
    length_m: 6
    rail: both
