# Identified dynamics of the arm's joints (published on /sysid/estimates, answered by services).
std_msgs/Header header
# "per-joint": each joint alone (the whole arm's rigid body: RigidBodyEstimates).
string model
# "ls" (least squares over the motion) or "experiments" (the derivation's three experiments).
string method
JointEstimate[] joints
