"""ament_python package definition: every executable lands in lib/rotpend_ros (ros2 run)."""
import os
import subprocess
import sys
from glob import glob

from setuptools import find_packages, setup
from setuptools.command.install import install

PACKAGE = 'rotpend_ros'

EXECUTABLES = {
    'simulator_node': 'rotpend_ros.nodes.simulator_node:main',
    'controller_node': 'rotpend_ros.nodes.controller_node:main',
    'demo': 'rotpend_ros.benchmarks.demo:main',
    'analyze': 'rotpend_ros.tools.analyze:main',
    'montecarlo': 'rotpend_ros.tools.montecarlo:main',
    'reproduce_000': 'rotpend_ros.tools.reproduce_000:main',
    'reproduce_002': 'rotpend_ros.tools.reproduce_002:main',
    'driver_node': 'rotpend_ros.nodes.driver_node:main',
    'device_emulator': 'rotpend_ros.tools.device_emulator:main',
    'wire_echo': 'rotpend_ros.tools.wire_echo:main',
    'pty_bridge': 'rotpend_ros.tools.pty_bridge:main',
    'bench_wire': 'rotpend_ros.benchmarks.bench_wire:main',
    'params': 'rotpend_ros.tools.params:main',
    'urdf': 'rotpend_ros.tools.urdf:main',
    'gym_example': 'rotpend_ros.tools.gym_example:main',
    'record': 'rotpend_ros.tools.record:main',
    'plot': 'rotpend_ros.tools.plot:main',
    'excite': 'rotpend_ros.tools.excite:main',
    'identify': 'rotpend_ros.tools.identify:main',
    'score': 'rotpend_ros.tools.score:main',
    'faults': 'rotpend_ros.campaigns.faults:main',
    'soak': 'rotpend_ros.campaigns.soak:main',
    'stress': 'rotpend_ros.campaigns.stress:main',
    'two_hosts': 'rotpend_ros.campaigns.two_hosts:main',
    'host_latency': 'rotpend_ros.benchmarks.host_latency:main',
    'live': 'rotpend_ros.nodes.live_node:main',
    'rigs_node': 'rotpend_ros.nodes.rigs_node:main',
}


class InstallAndCompile(install):
    """install, then compile the numba kernels into the installed tree's cache, so a user's
    first ``ros2 run`` after ``colcon build`` loads them instead of compiling for seconds
    (numba keys its cache on the source file's path: it must be the installed one)."""

    def run(self):
        super().run()
        env = {**os.environ, 'PYTHONPATH': os.pathsep.join(
            [self.install_lib, os.environ.get('PYTHONPATH', '')])}
        done = subprocess.run(
            [sys.executable, '-P', '-c',
             'from rotpend_ros.core.compiled import kernels; kernels.warm_up()'],
            env=env, cwd=self.install_lib, capture_output=True, text=True)
        if done.returncode != 0:  # not fatal: the kernels then compile at the first start
            print('rotpend_ros: kernels not compiled at install: ' + done.stderr[-500:],
                  file=sys.stderr)


setup(
    name=PACKAGE,
    cmdclass={'install': InstallAndCompile},
    version='0.1.0',
    packages=find_packages(exclude=['test']),
    data_files=[
        ('share/ament_index/resource_index/packages', ['resource/' + PACKAGE]),
        ('share/' + PACKAGE, ['package.xml']),
        ('share/' + PACKAGE + '/config', sorted(glob('config/*.yaml'))),
        ('share/' + PACKAGE + '/config/controllers', sorted(glob('config/controllers/*.yaml'))),
        ('share/' + PACKAGE + '/urdf', sorted(glob('urdf/*.urdf') + glob('urdf/*.rviz'))),
        ('share/' + PACKAGE + '/launch', sorted(glob('launch/*.launch.py'))),
        ('share/' + PACKAGE + '/foxglove', sorted(glob('foxglove/*.json'))),
    ],
    install_requires=['setuptools'],
    zip_safe=True,
    maintainer='rotpend_ros maintainers',
    maintainer_email='maintainers@rotpend.invalid',
    description='Rotary inverted pendulum simulator, driver and controller for ROS 2 Jazzy.',
    license='Apache-2.0',
    tests_require=['pytest'],
    entry_points={
        'console_scripts': [f'{name} = {target}' for name, target in EXECUTABLES.items()],
    },
)
