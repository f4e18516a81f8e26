"""Real rig: driver_node (serial or CAN board, wire protocol v1) + controller_node.

    ros2 launch rotpend_ros hardware.launch.py [rig:=furuta_rig] transport:=serial
        port:=/dev/ttyACM0
    ros2 launch rotpend_ros hardware.launch.py transport:=can can_interface:=socketcan
        can_channel:=can0

The driver starts disarmed: arm it with ``ros2 service call /driver_node/enable
std_srvs/srv/SetBool "{data: true}"`` (README, hardware).  ``rig`` names config/<rig>.yaml of the
package; ``config:=`` takes any params file.  Empty arguments leave the file's values.
"""

PACKAGE = 'rotpend_ros'

#: launch argument -> (default, description)
ARGUMENTS = {
    'rig': ('furuta_rig', 'config/<rig>.yaml of the package (plant + driver sections)'),
    'config': ('', 'params file to use instead of config/<rig>.yaml'),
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
    """driver_node and controller_node with the rig's params file and the overrides."""
    from ament_index_python.packages import get_package_share_directory
    from launch import LaunchDescription
    from launch.actions import DeclareLaunchArgument, IncludeLaunchDescription, OpaqueFunction
    from launch.launch_description_sources import PythonLaunchDescriptionSource
    from launch.substitutions import LaunchConfiguration
    from launch_ros.actions import Node

    from rotpend_ros.core.config import RigConfig
    from rotpend_ros.ros.launch_args import parameter_overrides, rig_config

    share = get_package_share_directory(PACKAGE)

    def nodes(context):
        given = {name: LaunchConfiguration(name).perform(context) for name in ARGUMENTS}
        config = rig_config(share, given['rig'], given['config'])
        driver = parameter_overrides(config, given, DRIVER_PARAMETERS)
        controller = parameter_overrides(config, given, CONTROLLER_PARAMETERS)
        RigConfig.from_file(config, {**driver, **controller})  # checked before anything starts
        actions = [
            Node(package=PACKAGE, executable='driver_node', name='driver_node',
                 namespace=given['namespace'], output='screen', parameters=[config, driver]),
            Node(package=PACKAGE, executable='controller_node', name='controller_node',
                 namespace=given['namespace'], output='screen',
                 parameters=[config, controller]),
        ]
        if given['view'].lower() == 'true':
            actions.append(IncludeLaunchDescription(
                PythonLaunchDescriptionSource(f'{share}/launch/view.launch.py'),
                launch_arguments={'config': config, 'namespace': given['namespace']}.items()))
        return actions

    return LaunchDescription(
        [DeclareLaunchArgument(name, default_value=default, description=text)
         for name, (default, text) in ARGUMENTS.items()]
        + [OpaqueFunction(function=nodes)])
