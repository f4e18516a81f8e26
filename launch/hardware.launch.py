"""Real rig: driver_node (serial or CAN board, wire protocol v1) + controller_node.

    ros2 launch rotpend_ros hardware.launch.py [rig:=furuta] transport:=serial
        port:=/dev/ttyACM0
    ros2 launch rotpend_ros hardware.launch.py transport:=can can_interface:=socketcan
        can_channel:=can0

The driver starts disarmed: arm it with ``ros2 service call /driver_node/enable
std_srvs/srv/SetBool "{data: true}"`` (README, hardware).  Both nodes get two params files in
order, as ``--params-file RIG --params-file HARDWARE`` (later keys win), then the arguments:
``rig`` names config/<rig>.yaml of the package (the rig: plant, actuator, controller; or
``config:=`` any params file instead), ``hardware`` the file of what the real rig adds (its
driver section; default config/<rig>_rig.yaml).  Empty arguments leave the files' values.
"""

PACKAGE = 'rotpend_ros'

#: launch argument -> (default, description)
ARGUMENTS = {
    'rig': ('furuta', 'config/<rig>.yaml of the package (the rig: plant, actuator, controller)'),
    'config': ('', 'params file to use instead of config/<rig>.yaml'),
    'hardware': ('', 'params file of what the hardware adds (the driver section), layered '
                     'on the rig\'s (default config/<rig>_rig.yaml)'),
    'namespace': ('', 'namespace of the rig (e.g. rig1)'),
    'transport': ('', 'serial or can (driver.transport)'),
    'port': ('', 'serial port or pyserial URL, e.g. /dev/ttyACM0 (driver.port)'),
    'baud': ('', 'serial line rate (driver.baud)'),
    'can_interface': ('', 'python-can interface: socketcan, slcan, pcan, ... '
                          '(driver.can_interface)'),
    'can_channel': ('', 'CAN channel, e.g. can0 or /dev/ttyACM0 (driver.can_channel)'),
    'can_bitrate': ('', 'CAN bit rate (driver.can_bitrate)'),
    'driver_autostart': ('', 'configure and activate the driver at start (driver.autostart)'),
    'autostart': ('', 'controller enabled at start (controller.autostart)'),
    'view': ('false', 'true: also robot_state_publisher and RViz (view.launch.py)'),
    'live': ('false', 'true: also the live view for Foxglove (live_node, ws://127.0.0.1:8765)'),
}

#: launch argument -> schema key, driver_node only
DRIVER_PARAMETERS = {
    'transport': 'driver.transport',
    'port': 'driver.port',
    'baud': 'driver.baud',
    'can_interface': 'driver.can_interface',
    'can_channel': 'driver.can_channel',
    'can_bitrate': 'driver.can_bitrate',
    'driver_autostart': 'driver.autostart',
}

#: launch argument -> schema key, controller_node only
CONTROLLER_PARAMETERS = {
    'autostart': 'controller.autostart',
}


def generate_launch_description():
    """driver_node and controller_node with the rig's and the hardware's params files (in
    that order) and the overrides."""
    from ament_index_python.packages import get_package_share_directory
    from launch import LaunchDescription
    from launch.actions import DeclareLaunchArgument, IncludeLaunchDescription, OpaqueFunction
    from launch.launch_description_sources import PythonLaunchDescriptionSource
    from launch.substitutions import LaunchConfiguration
    from launch_ros.actions import Node

    from rotpend_ros.core.config import RigConfig
    from rotpend_ros.ros.launch_args import (hardware_config, parameter_overrides,
                                             require_packages, required_node_exit,
                                             rig_config, VIEW_PACKAGES)

    share = get_package_share_directory(PACKAGE)

    def nodes(context):
        given = {name: LaunchConfiguration(name).perform(context) for name in ARGUMENTS}
        config = rig_config(share, given['rig'], given['config'])
        hardware = hardware_config(share, given['rig'], given['hardware'])
        files = [config, hardware]  # in order: the hardware's keys win, as ROS applies them
        driver = parameter_overrides(files, given, DRIVER_PARAMETERS)
        controller = parameter_overrides(files, given, CONTROLLER_PARAMETERS)
        RigConfig.from_files(files, {**driver, **controller})  # the layered set, before any node
        view = given['view'].lower() == 'true'
        if view:
            require_packages(VIEW_PACKAGES, 'view')
        # Every check above passed before any action exists; either node exiting stops the
        # launch (non-zero if it failed): a rig is never left half running.
        actions = [
            Node(package=PACKAGE, executable='driver_node', name='driver_node',
                 namespace=given['namespace'], output='screen',
                 parameters=[config, hardware, driver],
                 on_exit=required_node_exit('driver_node')),
            Node(package=PACKAGE, executable='controller_node', name='controller_node',
                 namespace=given['namespace'], output='screen',
                 parameters=[config, hardware, controller],
                 on_exit=required_node_exit('controller_node')),
        ]
        if view:  # the URDF is the rig's: its file is enough
            actions.append(IncludeLaunchDescription(
                PythonLaunchDescriptionSource(f'{share}/launch/view.launch.py'),
                launch_arguments={'config': config, 'namespace': given['namespace']}.items()))
        if given['live'].lower() == 'true':  # the live view for Foxglove (visualisation page)
            actions.append(Node(package=PACKAGE, executable='live', name='live_node',
                                namespace=given['namespace'], output='screen',
                                parameters=[config, hardware]))
        return actions

    return LaunchDescription(
        [DeclareLaunchArgument(name, default_value=default, description=text)
         for name, (default, text) in ARGUMENTS.items()]
        + [OpaqueFunction(function=nodes)])
