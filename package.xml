<?xml version="1.0"?>
<?xml-model href="http://download.ros.org/schema/package_format3.xsd" schematypens="http://www.w3.org/2001/XMLSchema"?>
<package format="3">
  <name>arm_kinematics</name>
  <version>0.1.0</version>
  <description>
    Forward and inverse kinematics, system identification and a simulated mock arm for a
    5-joint robot arm (base yaw, shoulder, elbow, wrist pitch, wrist roll), as rclpy nodes.
  </description>
  <maintainer email="maintainers@arm-kinematics.dev">arm_kinematics maintainers</maintainer>
  <license>Apache-2.0</license>

  <exec_depend>rclpy</exec_depend>
  <exec_depend>rcl_interfaces</exec_depend>
  <exec_depend>builtin_interfaces</exec_depend>
  <exec_depend>ament_index_python</exec_depend>
  <exec_depend>diagnostic_msgs</exec_depend>
  <exec_depend>rosgraph_msgs</exec_depend>
  <exec_depend>sensor_msgs</exec_depend>
  <exec_depend>geometry_msgs</exec_depend>
  <exec_depend>std_msgs</exec_depend>
  <exec_depend>trajectory_msgs</exec_depend>
  <!-- GoalStatus: arm-kinematics sysid run, the client of sysid_node's action -->
  <exec_depend>action_msgs</exec_depend>
  <exec_depend>arm_kinematics_interfaces</exec_depend>
  <exec_depend>launch</exec_depend>
  <exec_depend>launch_ros</exec_depend>
  <exec_depend>python3-numpy</exec_depend>
  <exec_depend>python3-yaml</exec_depend>
  <exec_depend>python3-tqdm</exec_depend>
  <exec_depend>python3-matplotlib</exec_depend>
  <!-- rosbags: a pip key only (rosdep installs it with pip) -->
  <exec_depend>python3-rosbags-pip</exec_depend>
  <!-- Pinocchio, the rigid-body dynamics of the arm (ros-jazzy-pinocchio) -->
  <exec_depend>pinocchio</exec_depend>
  <exec_depend>python3-scipy</exec_depend>
  <!-- cvxpy: the physically consistent fit (a pip key only) -->
  <exec_depend>python3-cvxpy-pip</exec_depend>

  <!-- Every import of test/ that the package does not need itself (test_dependencies.py) -->
  <test_depend>ament_flake8</test_depend>
  <test_depend>ament_pep257</test_depend>
  <test_depend>python3-pytest</test_depend>
  <test_depend>python3-hypothesis</test_depend>
  <!-- Pillow and websockets: the browser view's test (screenshots, the viser socket) -->
  <test_depend>python3-pil</test_depend>
  <test_depend>python3-websockets</test_depend>
  <test_depend>std_srvs</test_depend>
  <!-- yourdfpy: an independent URDF reader in the tests (a pip key only) -->
  <test_depend>python3-yourdfpy-pip</test_depend>

  <export>
    <build_type>ament_python</build_type>
  </export>
</package>
