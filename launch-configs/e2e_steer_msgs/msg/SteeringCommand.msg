# One steering command of the e2e_steer node: published for every model
# inference that reached the control path (also while not engaged, so that a
# recording shows what the model would have done).
# Angles are steering-wheel angles in radians, positive = left
# (counter-clockwise, ROS REP 103).

# stamp: the header stamp of the source camera image (not the publish time);
# frame_id: the camera image's frame_id.
std_msgs/Header header

# The angle latched for PACMod: after sign/offset, optional output smoothing
# and the safety gate (clamp and rate limit).
float64 commanded_angle_rad

# The model's raw decoded output, before sign/offset, smoothing and the gate.
float64 model_angle_rad

# True if PACMod steering was enabled (autonomous) when the command was latched.
bool engaged

# True if the safety gate changed the value (clamp or rate limit active).
bool limited

# Age of the source frame when the command was latched: latch time minus the
# image header stamp, seconds.
float64 frame_age_s

# Inference counter of the node (increments by one per inference).
uint64 sequence
