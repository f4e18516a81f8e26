"""ROS messages as bytes and MCAP, without rclpy: CDR (cdr.py), message definitions as MCAP
ros2msg schemas (msgdef.py), recorded runs written and read (bag.py)."""
