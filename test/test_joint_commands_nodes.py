"""The ros2_control path across processes: JointState effort commands (as the topic-based
system publishes them) drive simulator_node, and reach the wire through driver_node +
device_emulator (serial pty), when ``io.command_input`` selects them; the other input is then
ignored and counted.  Both directions of the arbitration, for both receivers."""
import time

import numpy as np
import pytest

from hil_rate import HIL_CFG, HIL_PARAMS
from repo_paths import CONFIG
from rotpend_ros.core.config import RigConfig
from rotpend_ros.testing.emulated_rig import EmulatedRig, EmulatedRigSetup, wait_driver_ready
from rotpend_ros.testing.processes import (NodeProcess, executable, installed_config, ros_env,
                                           wait_for)
from rotpend_ros.testing.observer import Recorder

pytestmark = pytest.mark.timeout(150)

CFG = RigConfig.from_file(CONFIG / 'furuta.yaml')
K_T = CFG.values['actuator.k_t']
K_A = CFG.values['actuator.k_a']
NAMES = ['arm', 'pendulum']  # the topic-based system names every joint, effort for the arm


def send(rec, topic, value):
    """One command on ``topic``: volts on motor_command, arm N m on joint_commands."""
    if topic == 'motor_command':
        rec.publish_command(value)
    else:
        rec.publish_joint_command(NAMES, [value])


def other(topic):
    return 'motor_command' if topic == 'joint_commands' else 'joint_commands'


def counter(rec, node, key):
    return int(rec.diagnostics_of(node).get(key, 0))


# --- simulator_node ------------------------------------------------------------------------

#: what each input sends in the simulator test: the same positive arm torque (0.2 N m, above
#: the arm's Coulomb friction) from the active input, a larger negative one from the other
SIM_DRIVE = {'joint_commands': 0.2, 'motor_command': 0.2 / (K_T * K_A)}
SIM_AGAINST = {'joint_commands': -0.5, 'motor_command': -6.0}


@pytest.mark.dds
@pytest.mark.parametrize('active', ['joint_commands', 'motor_command'])
def test_simulator_is_driven_by_the_active_input_only(installed, ros_domain, tmp_path, active):
    sim = NodeProcess([str(executable(installed, 'simulator_node')), '--ros-args',
                       '--params-file', str(installed_config(installed, 'furuta')),
                       '-p', f'io.command_input:={active}'],
                      ros_env(installed, ros_domain), tmp_path / 'simulator_node.log')
    inactive = other(active)
    try:
        with Recorder() as rec:
            rec.wait_for(lambda r: len(r.data.state_t) > 10, 60, 'joint_states')
            start = len(rec.data.state_t)

            def refused(r):
                # The inactive input alone, until discovery matched and diagnostics count it.
                send(r, inactive, SIM_AGAINST[inactive])
                return counter(r, 'simulator_node', 'commands_inactive_input') >= 20

            rec.wait_for(refused, 30, f'{inactive} refused in diagnostics')
            still = np.asarray(rec.data.position[start:])
            diag = rec.diagnostics_of('simulator_node')
            assert diag['command_input'] == active
            assert float(diag['applied_command_v']) == 0.0
            assert "set io.command_input to" in diag['command_input_refusal']

            def driven(r):
                # Both inputs at once, pulling opposite ways: the arm follows the active one.
                send(r, active, SIM_DRIVE[active])
                send(r, inactive, SIM_AGAINST[inactive])
                return r.data.position[-1][0] > 0.3

            rec.wait_for(driven, 30, f'the arm turned by {active}')
            moved = np.asarray(rec.data.position[start + len(still):])
            rec.wait_for(lambda r: float(r.diagnostics_of('simulator_node')
                                         ['applied_command_v']) != 0.0, 5, 'diagnostics')
            diag = rec.diagnostics_of('simulator_node')
    finally:
        assert sim.stop() == 0
    np.testing.assert_allclose(still[:, 0], 0.0)  # nothing moved while only refused input came
    np.testing.assert_allclose(still[:, 1], np.pi)
    assert moved[:, 0].min() >= -1e-3 and moved[-1, 0] > 0.3  # never pulled the other way
    assert float(diag['applied_command_v']) == pytest.approx(0.2 / (K_T * K_A), rel=1e-6)
    assert int(diag['commands_rejected']) == 0
    accepted = int(diag['joint_commands_accepted'])
    assert accepted > 0 if active == 'joint_commands' else accepted == 0


# --- driver_node + device_emulator on a pty ------------------------------------------------

#: below the arm's Coulomb friction (0.049 N m), so the rig stays put while the wire is read
DRIVER_SEND = {'joint_commands': 0.03, 'motor_command': 0.3}
DRIVER_AGAINST = {'joint_commands': -0.04, 'motor_command': -0.4}
#: mA on the wire, from the amplifier model stated here: i = T / K_T, i = K_A V
EXPECTED_MA = {'joint_commands': round(0.03 / K_T * 1000),
               'motor_command': round(0.3 * K_A * 1000)}
#: a command watchdog well above the test's publishing gaps on a loaded machine
WATCHDOG = 0.5
#: the stale-encoder check above it: in CI a stall of the host (385 ms) stopped the device's
#: frames long enough to latch stale_encoder before the watchdog, the subject of this test
STALE = 2 * WATCHDOG


@pytest.mark.hil
@pytest.mark.parametrize('active', ['joint_commands', 'motor_command'])
def test_driver_puts_the_active_input_on_the_wire_and_ignores_the_other(
        tmp_path, ros_domain, active, host_stalls):
    inactive = other(active)
    observer = Recorder(domain_id=ros_domain)
    setup = EmulatedRigSetup(via='serial', controller=False, params={
        **HIL_PARAMS, 'io.command_input': active, 'driver.watchdog_timeout': WATCHDOG,
        'driver.stale_timeout': STALE})
    rig = EmulatedRig(setup, tmp_path, ros_domain).start()
    try:
        ready, cleared = wait_driver_ready(observer, 60.0)
        assert ready, {n: c.output()[-2000:] for n, c in rig.children.items()}
        for reason in cleared:
            print(f'\nstart-up fault cleared: {reason}')

        def taken_while_disarmed():
            send(observer, active, DRIVER_SEND[active])
            return int(observer.driver_diag().get('commands_received', 0)) >= 20

        # Accepted by the core while disarmed, and nothing drives: zero, disabled on the wire.
        assert wait_for(taken_while_disarmed, 20.0, 0.01), observer.driver_diag()
        disarmed = rig.commands()
        assert observer.enable_driver(True).success
        t_enable = wait_for(lambda: next((c.t for c in rig.commands() if c.enable), None), 5.0)
        assert t_enable is not None, 'armed on the wire'

        def on_the_wire():
            send(observer, active, DRIVER_SEND[active])
            send(observer, inactive, DRIVER_AGAINST[inactive])
            return any(c.setpoint == EXPECTED_MA[active] for c in rig.commands()
                       if c.t > t_enable)

        assert wait_for(on_the_wire, 10.0, 0.01), observer.driver_diag()

        def refusals_counted():
            send(observer, active, DRIVER_SEND[active])
            send(observer, inactive, DRIVER_AGAINST[inactive])
            return counter(observer, 'driver_node', 'commands_inactive_input') >= 50

        assert wait_for(refusals_counted, 20.0, 0.01), observer.driver_diag()
        t_stop = time.monotonic()  # just after the last publish (the clock of the wire log)
        # Silence: the same command watchdog as motor_command's zeroes the wire.
        t_zero = wait_for(lambda: next((c.t for c in rig.commands()
                                        if c.t > t_stop and c.setpoint == 0), None), 5.0)
        assert wait_for(lambda: observer.driver_diag().get('state') == 'fault', 5.0)
        diag = observer.driver_diag()
        driven = [c for c in rig.commands() if t_enable < c.t <= t_stop and c.setpoint]
        stalled = host_stalls.within(t_stop, t_zero) if t_zero is not None else 0.0
    finally:
        codes = rig.close()
        observer.close()
    setpoints = sorted({c.setpoint for c in driven})
    assert t_zero is not None, 'no zero on the wire after the inputs stopped'
    print(f'\n{active}: {len(driven)} driven Commands, set-points {setpoints} '
          f'mA; {diag["commands_inactive_input"]} {inactive} refused; zero on the wire '
          f'{(t_zero - t_stop) * 1e3:.1f} ms after the last publish (watchdog {WATCHDOG} s, '
          f'host stalled {stalled * 1e3:.1f} ms in between)')
    assert codes == {'driver': 0, 'emulator': 0}
    assert disarmed and all(c.setpoint == 0 and not c.enable for c in disarmed)
    assert driven and {c.setpoint for c in driven} == {EXPECTED_MA[active]}
    assert all(c.enable for c in driven)
    assert t_zero is not None and 'command_watchdog' in diag['fault_reason']
    # Silence from our last publish to zero on the wire: the watchdog's timeout.
    # (and the time the host itself stalled in between: the conftest's host_stalls)
    assert WATCHDOG - 0.05 <= t_zero - t_stop <= WATCHDOG + 5 * HIL_CFG.dt + stalled
    assert diag['command_input'] == active
    assert int(diag['commands_rejected']) == 0 and int(diag['commands_clamped']) == 0
    accepted = int(diag['joint_commands_accepted'])
    assert accepted > 0 if active == 'joint_commands' else accepted == 0
