"""The ``arm-kinematics`` command line."""
