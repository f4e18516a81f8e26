"""The one rig starter (rotpend_ros/testing/emulated_rig.EmulatedRig): what it starts for each
link, from the source tree or an install tree, with the processes replaced by stand-ins that
record their command lines (no process starts)."""
import signal
from pathlib import Path

import pytest

from rotpend_ros.testing import emulated_rig
from rotpend_ros.testing.emulated_rig import EmulatedRig, EmulatedRigSetup

pytestmark = pytest.mark.unit


class FakeProcess:
    """A NodeProcess stand-in: the command, the environment, the log; stop gives 0."""

    def __init__(self, command, env, log_path, stdin=False):
        self.command, self.env, self.log_path = list(command), dict(env), log_path
        self.stdin = stdin
        self.stopped_with = None

    def stop(self, first=signal.SIGINT, timeout=10.0):
        self.stopped_with = first
        return 0

    def output(self):
        return '{"samples": 7, "commands": 3, "watchdog_trips": 0}\n'


class FakeBridge:
    paths = ('/tmp/pty-host', '/tmp/pty-device')
    closed = False

    def __init__(self, env, rt_priority=0):
        self.rt_priority = rt_priority

    def close(self):
        FakeBridge.closed = True


@pytest.fixture
def fakes(monkeypatch, tmp_path):
    monkeypatch.setattr(emulated_rig, 'NodeProcess', FakeProcess)
    monkeypatch.setattr(emulated_rig, 'BridgeProcess', FakeBridge)
    FakeBridge.closed = False
    install = tmp_path / 'install'
    bin_dir = install / 'rotpend_ros' / 'lib' / 'rotpend_ros'
    bin_dir.mkdir(parents=True)
    for name in emulated_rig.MODULES:
        (bin_dir / name).write_text('#!/bin/sh\n')
    return install


def test_a_simulated_rig_from_the_install_tree_is_what_ros2_run_starts(fakes, tmp_path):
    setup = EmulatedRigSetup(via='sim', config='/cfg/furuta.yaml', install=str(fakes),
                             namespace='/rig3', params={'controller.autostart': False,
                                                        'timing.sample_rate_hz': 1000.0})
    rig = EmulatedRig(setup, tmp_path / 'rig', 7).start()
    assert set(rig.children) == {'simulator', 'controller'} and rig.bridge is None
    tail = ['--ros-args', '-r', '__ns:=/rig3', '--params-file', '/cfg/furuta.yaml',
            '-p', 'controller.autostart:=false', '-p', 'timing.sample_rate_hz:=1000.0']
    bin_dir = fakes / 'rotpend_ros' / 'lib' / 'rotpend_ros'
    assert rig.children['simulator'].command == [str(bin_dir / 'simulator_node'), *tail]
    assert rig.children['controller'].command == [str(bin_dir / 'controller_node'), *tail]
    env = rig.children['simulator'].env
    assert env['ROS_DOMAIN_ID'] == '7' and env['AMENT_PREFIX_PATH'].startswith(str(fakes))
    assert rig.close() == {'controller': 0, 'simulator': 0}
    assert rig.children['controller'].stopped_with == signal.SIGTERM


def test_a_serial_rig_from_the_source_tree_keeps_its_priorities_and_driver_params(fakes,
                                                                                  tmp_path):
    setup = EmulatedRigSetup(via='serial', config='/cfg/furuta.yaml', rt_priority=40,
                             params={'driver.watchdog_s': 0.5, 'controller.autostart': False})
    rig = EmulatedRig(setup, tmp_path, 1).start()
    emulator, driver, controller = (rig.children[k]
                                    for k in ('emulator', 'driver', 'controller'))
    assert emulator.command[1:3] == ['-m', 'rotpend_ros.tools.device_emulator']
    at = emulator.command.index('--port')
    assert emulator.command[at:at + 2] == ['--port', '/tmp/pty-device'] and emulator.stdin
    assert emulator.command[emulator.command.index('--rt-priority') + 1] == '40'
    assert '--param=driver.watchdog_s=0.5' in emulator.command
    assert driver.command[1:3] == ['-m', 'rotpend_ros.nodes.driver_node']
    for p in ('driver.transport:=serial', 'driver.port:=/tmp/pty-host', 'driver.rt_priority:=40',
              'driver.watchdog_s:=0.5', 'controller.autostart:=false'):
        assert p in driver.command
    assert 'driver.watchdog_s:=0.5' not in controller.command, 'the driver keys: the driver'
    assert rig.close() == {'controller': 0, 'driver': 0, 'emulator': 0} and FakeBridge.closed
    assert emulated_rig.hil_summary({}, rig)['emulator']['samples'] == 7


def test_the_firmware_rig_builds_the_firmware_and_serves_it_on_the_device_end(
        fakes, tmp_path, monkeypatch):
    from rotpend_ros.testing import firmware_sim
    built = []
    monkeypatch.setattr(firmware_sim, 'build', lambda out, **defines: built.append(defines))
    rig = EmulatedRig(EmulatedRigSetup(via='firmware', install=str(fakes)), tmp_path, 1).start()
    firmware = rig.children['firmware']
    assert built and 'emulator' not in rig.children
    assert firmware.command[1:5] == ['-m', 'rotpend_ros.testing.firmware_sim', '--serve',
                                     '/tmp/pty-device']
    assert firmware.env['PYTHONPATH'].split(':')[0] == str(emulated_rig.SOURCE_ROOT)
    assert 'driver.transport:=serial' in rig.children['driver'].command
    assert rig.close() == {'controller': 0, 'driver': 0, 'firmware': 0}


def test_a_failed_start_leaves_nothing_running_and_a_bad_link_is_named(fakes, tmp_path,
                                                                       monkeypatch):
    from rotpend_ros.testing import firmware_sim

    def broken(out, **defines):
        raise firmware_sim.FirmwareSimError('avr-gcc not found')
    monkeypatch.setattr(firmware_sim, 'build', broken)
    rig = EmulatedRig(EmulatedRigSetup(via='firmware'), tmp_path, 1)
    with pytest.raises(firmware_sim.FirmwareSimError, match='avr-gcc'):
        rig.start()
    assert FakeBridge.closed and rig.bridge is None
    with pytest.raises(ValueError, match="via 'usb'; use one of sim, serial"):
        EmulatedRigSetup(via='usb')
    with pytest.raises(FileNotFoundError, match='make build'):
        EmulatedRig(EmulatedRigSetup(via='sim', install=str(tmp_path / 'none')), tmp_path,
                    1).start()


def test_the_demo_takes_its_p_options_as_the_rigs_params(tmp_path):
    from rotpend_ros.benchmarks.demo import DemoOptions, rig_setup
    opts = DemoOptions(install=Path('/ws/install'), config=Path('/cfg/furuta.yaml'), via='sim',
                       lockstep=True, rate_hz=250.0, settle_hold_s=1.0, timeout_s=5.0,
                       plot=None, log_dir=tmp_path, extra=['controller.executor:=events'])
    setup = rig_setup(opts)
    assert setup.params == {'controller.executor': 'events', 'simulator.lockstep': True,
                            'timing.sample_rate_hz': 250.0, 'controller.autostart': False}
    assert (setup.via, setup.install) == ('sim', '/ws/install')
    assert setup.config == '/cfg/furuta.yaml'
    opts.via = 'can'
    assert 'simulator.lockstep' not in rig_setup(opts).params, 'the simulator\'s options'
