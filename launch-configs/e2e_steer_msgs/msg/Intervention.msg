# One intervention: an autonomous -> manual transition of PACMod while the
# e2e_steer node was engaged (the safety driver took over), published once per
# event.

# Causes (field `cause`).
uint8 CAUSE_UNKNOWN=0
# Torque on the steering wheel (STEERING_RPT OVERRIDE_ACTIVE).
uint8 CAUSE_STEERING=1
# Brake pedal (BRAKE_RPT OVERRIDE_ACTIVE).
uint8 CAUSE_BRAKE=2
# Accelerator pedal (ACCEL_RPT OVERRIDE_ACTIVE).
uint8 CAUSE_ACCEL=3
# GLOBAL_RPT SYSTEM_OVERRIDE_ACTIVE without a subsystem naming it.
uint8 CAUSE_SYSTEM=4

# stamp: when the node saw the override (receive time of the PACMod report);
# frame_id: the frame of x_m / y_m (the pose's frame, e.g. "map").
std_msgs/Header header

uint8 cause

# STEERING_AUX_RPT RAW_TORQUE at the intervention (unitless, DBC scale 0.001);
# NaN if the report was missing or flagged invalid.
float64 raw_torque

# Last commanded and last measured (STEERING_RPT) steering-wheel angle, rad,
# positive = left.
float64 commanded_angle_rad
float64 measured_angle_rad

# Vehicle speed, m/s (PACMod VEHICLE_SPEED_RPT); NaN if unknown.
float64 speed_m_s

# Vehicle position from the last pose (/current_pose), metres in
# header.frame_id; NaN if no pose was received.
float64 x_m
float64 y_m
