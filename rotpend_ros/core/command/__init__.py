"""The amplifier's command inputs: JointState commands (ros2_control) to volts, and the choice
of the input that drives the amplifier (inputs.py)."""
