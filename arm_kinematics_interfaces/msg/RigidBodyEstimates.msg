# The whole arm identified as a rigid body (published on /sysid/rigid_body_estimates).
#   tau = Y(q, qd, qdd) * base, Y the base regressor of the arm's kinematics (Pinocchio)
# Each base parameter is a fixed combination of the standard ones (link inertial parameters,
# armature, viscous and Coulomb friction; SI units), named by its leading one.
std_msgs/Header header
string model                 # "rigid-body"
string method                # "wls" (weighted least squares)
string[] joint_names
string[] parameter_names     # the leading standard parameter of each, e.g. "shoulder_link.mx"
string[] combinations        # what each combines, e.g. "shoulder_link.mx + 0.2 elbow_link.m"
float64[] values
float64[] stderr
float64[] rmse               # per joint: residual RMS of the filtered torque [N m]
float64[] r2                 # per joint
float64 condition            # of the unit-scaled weighted regressor
uint64 samples
string[] warnings
