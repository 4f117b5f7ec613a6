# Identified dynamics of one joint, the derivation's model:
#   tau = I*qdd + B*qd + gc*cos(q) + gs*sin(q) + Fc*sign(qd)
# A parameter the data do not identify (or Coulomb when not fitted) is NaN, and a warning says why.
string joint_name
float64 inertia              # I [kg m^2]
float64 inertia_stderr
float64 damping              # B [N m s/rad]
float64 damping_stderr
float64 gravity_cos          # gc [N m]
float64 gravity_cos_stderr
float64 gravity_sin          # gs [N m]
float64 gravity_sin_stderr
float64 coulomb              # Fc [N m]
float64 coulomb_stderr
float64 r2                   # coefficient of determination of the torque fit
float64 rmse                 # residual RMS [N m]
uint64 samples               # samples used
string[] warnings
