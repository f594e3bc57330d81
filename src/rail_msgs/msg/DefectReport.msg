# A defect found along the track or on a wheel, with its mileage span, severity and evidence.
# One physical defect is one report; a later report with the same defect_id updates it.

# Severity levels.
uint8 LEVEL_NONE=0
uint8 LEVEL_1=1
uint8 LEVEL_2=2
uint8 LEVEL_3=3

# defect_type values.
string RAIL_CORRUGATION=rail_corrugation
string FASTENER_LOOSENESS=fastener_looseness
string CA_MORTAR_DISENGAGEMENT=ca_mortar_disengagement
string DIPPED_JOINT=dipped_joint
string WHEEL_FLAT=wheel_flat

# stage values: which detector produced the report.
string STAGE_SVM=svm
string STAGE_RESNET=resnet
string STAGE_TRANSFER=transfer
string STAGE_RULE=rule

# stamp: time of the evidence that produced (or last updated) the report.
std_msgs/Header header

# Stable identifier of this defect within the run; updates reuse it.
string defect_id
# One of the defect_type values above.
string defect_type
# One of the LEVEL_* constants.
uint8 severity_level
# Estimated degree of the defect in degree_unit: depth (mm), count of loose fasteners (count),
# void length (m), dip angle (rad). NaN when not estimated.
float64 degree
# Unit of degree: "mm", "count", "m" or "rad".
string degree_unit
# Confidence of the classification in [0, 1].
float64 confidence

# Track span of the defect (m). For a wheel defect, the span over which it was observed.
float64 mileage_start_m
float64 mileage_end_m

string vehicle_id
string vehicle_type
# Wheelset number (1-based) for wheel defects; -1 for track defects.
int32 wheelset
# "left", "right", "both" or "" when not known.
string side

# One of the STAGE_* values. model_version names the model that produced the latest stage:
# stage 1 "stage1-<training manifest sha256[:8]>-<training date>"; a degree (stage 2 or 3)
# "<model file stem>@<training manifest sha256[:12]>.<model file sha256[:8]>".
string stage
string model_version

# Evidence: feature names and values that support the report.
string[] evidence_names
float64[] evidence_values
