cmake_minimum_required(VERSION 3.8)
project(arm_kinematics_interfaces)

find_package(ament_cmake REQUIRED)
find_package(rosidl_default_generators REQUIRED)
find_package(action_msgs REQUIRED)
find_package(geometry_msgs REQUIRED)
find_package(sensor_msgs REQUIRED)
find_package(std_msgs REQUIRED)

rosidl_generate_interfaces(${PROJECT_NAME}
  "srv/SolveIK.srv"
  "srv/SolvePoseIK.srv"
  "srv/ComputeFK.srv"
  "srv/FitDynamics.srv"
  "msg/JointEstimate.msg"
  "msg/DynamicsEstimates.msg"
  "msg/RigidBodyEstimates.msg"
  "msg/TorqueComparison.msg"
  "action/RunExperiments.action"
  "action/MoveTo.action"
  DEPENDENCIES action_msgs geometry_msgs sensor_msgs std_msgs
)

ament_export_dependencies(rosidl_default_runtime)
ament_package()
