# Parameters of the railmon monitoring graph (ros2 --params-file format).
# Read by `railmon demo` and by launch/monitor.launch.py.
/**:
  ros__parameters:
    use_sim_time: true

simulator:
  ros__parameters:
    rate: 1.0          # 1.0 = real time, 0 = as fast as possible
    chunk_s: 0.1       # duration of one AxleBoxAcceleration block (s)

features:
  ros__parameters:
    window_length_m: 5.0               # support windows: fea2, VDI/LDI, RMS, peak-to-peak (m of track)
    hop_m: 0.0                         # 0 = window_length_m (no overlap)
    corrugation_window_length_m: 20.0  # fea1, DCI, wavelength (m of track)
    corrugation_hop_m: 0.0             # 0 = corrugation_window_length_m
    feature_sets: [fea1, fea2, indices, wheel]
    reference_bag: ''                  # bag of a normal-condition run on the same line; '' = none
    reference_topic: /rail/axlebox/acceleration
    wheel_radius_m: 0.0                # rolling radius for the nominal period check; 0 = unknown
    revolution_record_m: 100.0         # track per WheelRevolutionFeatures record (m)
    unsided_axle_box_side: ''          # side of axle boxes whose channel names carry none ('' unknown)
    eemd_trials: 4                     # 0 with eemd_noise_std 0.0 = automatic selection (slow)
    eemd_noise_std: 0.2
    seed: 0
    queue_size: 50                     # blocks waiting for the worker; the oldest is dropped when full
    flush_min_fraction: 0.9            # at shutdown, publish a partial window covering >= 90 %

detector:
  ros__parameters:
    model_path: ''                     # stage-1 model directory; '' = rail_detect's shipped models
    n_wheelsets: 4
    window_length_m: 5.0               # must equal the features node's grid (checked against the models)
    hop_m: 0.0
    corrugation_window_length_m: 20.0
    corrugation_hop_m: 0.0
    min_confidence: 0.6                # fused vote fraction a defect cell needs (3 of 4 wheelsets)
    max_gap_cells: 1                   # normal windows tolerated inside one defect span
    min_cells: 1                       # defect windows before a span is reported
    wheel_wait_m: 250.0                # support windows wait for the wheel-flat rule (m; 0 = no wait)
    vehicle_background_cells: 20       # a wheelset voting one support defect in >= 60 % of its last 20 cells
    vehicle_background_fraction: 0.6   # ... where the others vote normal reads its vehicle: counted normal (0 = off)
    degree_model_path: ''              # stage-2/3 degree models; '' = shipped; 'none' = no degrees
    reference_bag: ''                  # normal-condition bag of the line (as features'); '' = none
    degree_stage2_vehicles: ''         # e.g. 'CRH3': other vehicles use their stage-3 (MFMM) model
    degree_start_shifts_m: ''          # e.g. '-0.5,0,0.5': start shifts (m) averaged by uncertain-start models; '' = default (one read)
    degree_flat_stand_in: false        # true: read a wheelset judged flat from a healthy one in the degree inputs
    degree_flat_models: true           # a vehicle with a wheelset judged flat: read with the models trained with wheel flats
    degree_transfer_choices: true      # a stage-3 model that chose 'not transfer' (DEV, no target labels): read by its source
    input_queue_depth: 200             # input subscription history; holes in the window grid -> /diagnostics
