# Measured beside predicted joint torque over the latest fitted stretch, decimated for display
# (published on /sysid/torque after each fit of the live window).
std_msgs/Header header
string model                 # "per-joint" or "rigid-body"
string[] joint_names
float64[] times              # sample times [s], increasing (N)
float64[] measured           # [N m], N x J row-major (sample by sample, joints in order)
float64[] predicted          # [N m], N x J row-major; NaN where no prediction
