# What the real Furuta rig (paper 001) adds behind driver_node: how to reach its
# encoder/amplifier board (wire protocol v1, README).  The rig itself (plant, actuator,
# controller, swing-up) has one home, furuta.yaml; this file only adds the driver section, so it
# is used beside it, the rig's file first (ROS applies params files in order; later keys win):
#   ros2 run rotpend_ros driver_node --ros-args --params-file furuta.yaml \
#       --params-file furuta_rig.yaml
#   ros2 launch rotpend_ros hardware.launch.py   # rig:=furuta, hardware: config/furuta_rig.yaml
# Only what this hardware needs; every other driver key takes its schema default.
# All keys with description, unit, range, default and resolved value:
#   ros2 run rotpend_ros params --config furuta.yaml --config <this file>
/**:
  ros__parameters:
    driver:
      transport: serial         # serial | can
      port: /dev/ttyUSB0        # serial: device path or pyserial URL
      can_interface: slcan      # can: any python-can interface (socketcan, pcan, kvaser, ...)
      can_channel: /dev/ttyACM0
      counter_bits: 16          # hardware counter width; wrap-around is unwrapped
      setpoint_mode: current    # current (mA from actuator.k_a) or duty
