"""rclpy helpers shared by the nodes, the CLI and the demo: parameters, QoS, messages, sessions."""
