# A named feature vector computed over one window of track for one wheelset.
# names/values carry FEA1 ([speed_mps, wavelength_m, H1..H9, amplitude_mps2]), FEA2 ([speed_mps, EIV, T1V..T12V,
# EIL, T1L..T12L]) and indices (DCI, VDI, LDI, ...) without a new message type per feature.

# stamp: time of the first sample of the window.
std_msgs/Header header

string vehicle_id
string vehicle_type
# Wheelset number (1-based, in passage order) whose signals produced the features.
int32 wheelset

# Track span covered by the window (m), start < end.
float64 mileage_start_m
float64 mileage_end_m
# Mean vehicle speed over the window (m/s).
float64 speed_mps

# Which feature set this is, e.g. "fea1", "fea2", "indices".
string feature_set
# Feature names, len(names) == len(values). Units are in the names' suffixes where they have one.
string[] names
float64[] values
