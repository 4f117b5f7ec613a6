"""System identification: models fitted to torque/state logs, and experiments. No ROS import."""
