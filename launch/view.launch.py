"""The rig in RViz: robot_state_publisher (URDF of the rig config) + rviz2, from joint_states.

    ros2 launch rotpend_ros view.launch.py [rig:=furuta] [namespace:=rig1]
        [frame_prefix:=rig1/] [rviz:=false]

The URDF is generated from the rig's params file (what ``ros2 run rotpend_ros urdf --config F``
prints; share/rotpend_ros/urdf/ holds the three rigs' copies), so it always matches the model.
robot_state_publisher runs in the rig's namespace and reads its joint_states; TF is global, so
give several rigs different ``frame_prefix`` values.  A static transform places
``<frame_prefix>base_link`` in ``world``, RViz's fixed frame.
"""

PACKAGE = 'rotpend_ros'

#: launch argument -> (default, description)
ARGUMENTS = {
    'rig': ('furuta', 'config/<rig>.yaml of the package'),
    'config': ('', 'params file to use instead of config/<rig>.yaml'),
    'namespace': ('', 'namespace of the rig (where its joint_states are)'),
    'frame_prefix': ('', 'prefix of the rig\'s TF frames (e.g. rig1/)'),
    'rviz': ('true', 'false: robot_state_publisher only'),
    'rviz_config': ('', 'RViz config (default share/rotpend_ros/urdf/rotpend.rviz)'),
    'use_sim_time': ('false', 'true: follow /clock (a lockstep simulator stamps simulated time)'),
}

RVIZ_CONFIG = 'rotpend.rviz'


def generate_launch_description():
    """robot_state_publisher, a static world transform and RViz for one rig."""
    from ament_index_python.packages import get_package_share_directory
    from launch import LaunchDescription
    from launch.actions import DeclareLaunchArgument, OpaqueFunction
    from launch_ros.actions import Node
    from launch.substitutions import LaunchConfiguration

    from rotpend_ros.core.config import RigConfig, urdf_for
    from rotpend_ros.ros.launch_args import rig_config

    share = get_package_share_directory(PACKAGE)

    def nodes(context):
        given = {name: LaunchConfiguration(name).perform(context) for name in ARGUMENTS}
        config = rig_config(share, given['rig'], given['config'])
        description = urdf_for(RigConfig.from_file(config), config)
        namespace, prefix = given['namespace'].strip('/'), given['frame_prefix']
        sim_time = given['use_sim_time'].lower() == 'true'
        actions = [
            Node(package='robot_state_publisher', executable='robot_state_publisher',
                 namespace=namespace, output='screen',
                 parameters=[{'robot_description': description, 'frame_prefix': prefix,
                              'use_sim_time': sim_time}]),
            Node(package='tf2_ros', executable='static_transform_publisher',
                 namespace=namespace, output='screen',
                 arguments=['--frame-id', 'world', '--child-frame-id', f'{prefix}base_link']),
        ]
        if given['rviz'].lower() == 'true':
            topic = f'/{namespace}/robot_description' if namespace else '/robot_description'
            actions.append(Node(
                package='rviz2', executable='rviz2', output='screen',
                arguments=['-d', given['rviz_config'] or f'{share}/urdf/{RVIZ_CONFIG}'],
                parameters=[{'use_sim_time': sim_time}],
                remappings=[('/robot_description', topic)]))
        return actions

    return LaunchDescription(
        [DeclareLaunchArgument(name, default_value=default, description=text)
         for name, (default, text) in ARGUMENTS.items()]
        + [OpaqueFunction(function=nodes)])
