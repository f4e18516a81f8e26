"""Simulated rig: simulator_node + controller_node on one rig config, in one namespace.

    ros2 launch rotpend_ros sim.launch.py [rig:=furuta] [namespace:=rig1] [rate:=1000.0]
        [lockstep:=true] [view:=true] [rigs:=4 [one_process:=true]]

``rig`` names config/<rig>.yaml of the installed package; ``config:=/path/to/rig.yaml`` takes
any params file instead.  Empty arguments leave the file's values.  ``view:=true`` adds
view.launch.py (robot_state_publisher + RViz) for the same rig, on simulated time in
lockstep (its stamps are simulated time, /clock published).  ``rigs:=N`` (N > 1) starts N rigs
in the namespaces ``<namespace>/rig0`` ... ``rig<N-1>``, each a process per node, or with
``one_process:=true`` all of them in one rigs_node process (one executor, one DDS participant).
"""

PACKAGE = 'rotpend_ros'

#: launch argument -> (default, description)
ARGUMENTS = {
    'rig': ('furuta', 'config/<rig>.yaml of the package: furuta, double_parallel, '
                      'double_parallel_strong, double_serial'),
    'config': ('', 'params file to use instead of config/<rig>.yaml'),
    'namespace': ('', 'namespace of the rig (e.g. rig1)'),
    'rate': ('', 'sample rate, Hz (timing.sample_rate_hz)'),
    'lockstep': ('', 'true: one simulated sample per command, /clock published'),
    'lockstep_timeout': ('', 'lockstep: wall time to wait for a command, s'),
    'autostart': ('', 'controller enabled at start (else call its enable service)'),
    'view': ('false', 'true: also robot_state_publisher and RViz (view.launch.py)'),
    'live': ('false', 'true: also the live view for Foxglove (live_node, ws://127.0.0.1:8765)'),
    'rigs': ('1', 'number of rigs; N > 1: namespaces <namespace>/rig0 ... rig<N-1>'),
    'one_process': ('false', 'true: every rig in one rigs_node process (one executor, one '
                             'DDS participant)'),
}

#: launch argument -> schema key, for both nodes
PARAMETERS = {
    'rate': 'timing.sample_rate_hz',
    'lockstep': 'simulator.lockstep',
    'lockstep_timeout': 'simulator.lockstep_timeout',
    'autostart': 'controller.autostart',
}

EXECUTABLES = ('simulator_node', 'controller_node')
#: the rigs in one process (one_process:=true)
ONE_PROCESS = 'rigs_node'


def generate_launch_description():
    """simulator_node and controller_node with the rig's params file and the overrides."""
    from ament_index_python.packages import get_package_share_directory
    from launch import LaunchDescription
    from launch.actions import DeclareLaunchArgument, IncludeLaunchDescription, OpaqueFunction
    from launch.launch_description_sources import PythonLaunchDescriptionSource
    from launch.substitutions import LaunchConfiguration
    from launch_ros.actions import Node

    from rotpend_ros.core.config import RigConfig
    from rotpend_ros.core.schema import ConfigError
    from rotpend_ros.ros.launch_args import (parameter_overrides, require_packages,
                                             required_node_exit, rig_config, rig_namespaces,
                                             VIEW_PACKAGES)

    share = get_package_share_directory(PACKAGE)

    def nodes(context):
        given = {name: LaunchConfiguration(name).perform(context) for name in ARGUMENTS}
        config = rig_config(share, given['rig'], given['config'])
        overrides = parameter_overrides(config, given, PARAMETERS)
        # The whole rig checked before anything starts; lockstep stamps are simulated time.
        lockstep = RigConfig.from_file(config, overrides).values['simulator.lockstep']
        view = given['view'].lower() == 'true'
        live = given['live'].lower() == 'true'
        namespaces = rig_namespaces(given['namespace'], given['rigs'])
        for argument, wanted in (('view', view), ('live', live)):
            if wanted and len(namespaces) > 1:
                raise ConfigError(f'launch argument {argument!r} takes one rig (rigs:=1); '
                                  f'rigs:={given["rigs"]} given')
        if view:
            require_packages(VIEW_PACKAGES, 'view')
        # Every check above passed before any action exists; any node exiting stops the
        # launch (non-zero if it failed): a rig is never left half running.
        if given['one_process'].lower() == 'true':
            # no name or namespace: a remapping would give every rig's nodes the same one
            actions = [Node(package=PACKAGE, executable=ONE_PROCESS,
                            arguments=[ns or '/' for ns in namespaces], output='screen',
                            parameters=[config, overrides],
                            on_exit=required_node_exit(ONE_PROCESS))]
        else:
            actions = [Node(package=PACKAGE, executable=name, name=name, namespace=ns,
                            output='screen', parameters=[config, overrides],
                            on_exit=required_node_exit(name))
                       for ns in namespaces for name in EXECUTABLES]
        if view:
            actions.append(IncludeLaunchDescription(
                PythonLaunchDescriptionSource(f'{share}/launch/view.launch.py'),
                launch_arguments={'config': config, 'namespace': given['namespace'],
                                  'use_sim_time': str(lockstep).lower()}.items()))
        if live:  # the live view for Foxglove (visualisation page)
            actions.append(Node(package=PACKAGE, executable='live', name='live_node',
                                namespace=given['namespace'], output='screen',
                                parameters=[config, overrides]))
        return actions

    return LaunchDescription(
        [DeclareLaunchArgument(name, default_value=default, description=text)
         for name, (default, text) in ARGUMENTS.items()]
        + [OpaqueFunction(function=nodes)])
