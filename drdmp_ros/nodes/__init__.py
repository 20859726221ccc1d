"""rclpy node executables of drdmp_ros (one module per node)."""
