# One block of axle-box accelerations from one vehicle, all channels sampled together.
# Samples are stored channel-major: data[c * samples + k] is sample k of channel c.

# stamp: time of the first sample of the block; frame_id: the vehicle body frame (REP-105),
# e.g. "base_link" of the car carrying the sensors.
std_msgs/Header header

# Identifier of the train / car that carries the sensors (fleet number).
string vehicle_id
# Vehicle type name as in the vehicle data files, e.g. "CRH3", "CRH2".
string vehicle_type

# Sampling rate of every channel (Hz).
float64 sample_rate_hz
# Number of samples per channel in this block.
uint32 samples
# Channel names, one per channel, in data order: "wheelset_<i>/vertical", "wheelset_<i>/lateral" (one
# sensor per wheelset), or "wheelset_<i>/<left|right>/<vertical|lateral>" (one sensor per axle box).
string[] channels
# Accelerations (m/s^2, REP-103 axes: vertical positive up, lateral positive left), channel-major,
# len(data) == len(channels) * samples. NaN marks a sample the sensor did not deliver.
float32[] data

# Track mileage of the vehicle reference point at the first sample (m).
float64 mileage_m
# Vehicle speed along the track during the block (m/s).
float64 speed_mps
# Distance of each wheelset behind the vehicle reference point (m), wheelset 1 first.
# A wheelset's mileage is mileage_m - wheelset_offsets_m[i].
float64[] wheelset_offsets_m

# Block counter, incremented by one per block from the same source, so a subscriber sees drops.
uint64 sequence
