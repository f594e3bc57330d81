# Eight consecutive loose fasteners on the left rail, met by a vehicle with a 0.25 mm deep flat on
# the right wheel of wheelset 3: the detector judges the wheelset flat, and the fastener degree is
# read with the models trained with wheel flats (README_degree, "Flat-trained fastener models").
name: fastener_looseness_wheel_flat
vehicle: CRH3
speed_kmh: 300
sampling_hz: 10000
seed: 1
track: {type: crts2_slab, length_m: 500, start_mileage_m: 123400, irregularity: {psd: chinese_hsr, seed: 7}}
noise: {white_percent: 3}
defects:
  - {type: fastener_looseness, start_m: 250, count: 8, rail: left}
  - {type: wheel_flat, wheelset: 3, side: right, length_mm: 50, depth_mm: 0.25}
