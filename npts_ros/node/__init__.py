"""
The live ROS 2 side: the estimator node and its message conversions (rclpy glue only).

Everything here imports rclpy and message packages; the numerics live in the ROS-free core.
"""
