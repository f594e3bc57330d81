# Held-out check of the corrugation models with a flat wheel on a seeded half of the runs: the
# corrugation degree sweep (sweep_degree_corrugation.yaml: 20 m corrugations, seven depths, four
# wavelengths) at its held-out speeds 275 and 325 km/h only, on new tracks (seed 2041, two
# irregularity seeds per speed), with the flats of sweep_degree_fastener_settled_flats.yaml
# (30-80 mm, 0.05-0.5 mm deep, any wheelset and side). 232 runs (about 5 min on 2 cores). Read with
#   railmon evaluate --report reports --degree-data data/degree_corrugation_test_flats --degree-models \
#       --degree-defects corrugation --degree-all-speeds --degree-group-by wheel_flat --degree-out DIR
name: degree_corrugation_test_flats
seed: 2041
vehicles: [CRH3, CRH2]
psds: [chinese_hsr]
speeds_kmh: [275, 325]
seeds_per_speed: 2
sampling_hz: 10000
track: {length_m: 40, defect_start_m: 6}
noise: {white_percent: 0}
healthy_twins: true
defects:
  rail_corrugation:
    depth_mm: [0.04, 0.05, 0.06, 0.07, 0.08, 0.09, 0.10]
    wavelength_m: [0.12, 0.13, 0.14, 0.15]
    length_m: 20
    rail: both
wheel_flats:
  fraction: 0.5
  length_mm: {low: 30, high: 80}
  depth_mm: {low: 0.05, high: 0.5}
  wheelsets: [1, 2, 3, 4]
