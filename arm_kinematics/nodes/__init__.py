"""The rclpy nodes, one per module: thin glue that parses, calls the core and publishes."""
