"""
The browser view (``arm-kinematics view``): a viser page of the live arm.

``scene`` and ``state`` are plain Python (no ROS, no viser): the arm's geometry from its
URDF, the fixed camera, the tool's path of a planned trajectory, freshness, decimation, the
one-call-in-flight gate and the one-goal-at-a-time rule of ``move_to``.
``ros_side`` is the page's one rclpy node, spun in a thread of its own; ``app`` builds the
viser scene and controls and draws at the display rate.
"""
