"""driver.control in_loop over the hardware path: the emulated board on a pty (serial) and
driver_node with the rig process running the controller's law at the rig's 500 Hz, no
controller_node (1 kHz: make demo VIA=serial DEMO_ARGS="--in-loop --rate 1000").
The law swings the pendulum up and balances it once the controller's enable (served by
driver_node) and the driver's enable are called; driver_node publishes the law's motor_command
and controller/mode as telemetry, refuses another publisher's commands (counted), forwards a
valid gain change and refuses an invalid one with its reason. A default-QoS subscriber (reliable,
``create_subscription(JointState, 'joint_states', cb, 10)`` as RViz and robot_state_publisher
make) receives driver_node's joint_states in the process mode."""
import time

import pytest
from rcl_interfaces.msg import Parameter as ParameterMsg, ParameterType, ParameterValue
from rcl_interfaces.srv import SetParameters
from sensor_msgs.msg import JointState

from rotpend_ros.testing.emulated_rig import (EmulatedRig, EmulatedRigSetup, wait_balanced,
                                              wait_driver_ready)
from rotpend_ros.testing.processes import wait_for
from test_driver_hil import domain, observer  # noqa: F401 (fixtures)

pytestmark = pytest.mark.timeout(120)
# the configured rate: at 1 kHz a starved driver_node missed its 50 ms heartbeat in CI
RATE_HZ = 500
IN_LOOP = {'driver.io': 'process', 'driver.control': 'in_loop',
           'timing.sample_rate_hz': RATE_HZ}


def set_parameter(observer, name, value):  # noqa: F811
    """driver_node's set_parameters for one double: the result."""
    param = ParameterMsg(name=name, value=ParameterValue(type=ParameterType.PARAMETER_DOUBLE,
                                                         double_value=value))
    return observer.call(SetParameters, 'driver_node/set_parameters',
                         SetParameters.Request(parameters=[param])).results[0]


@pytest.mark.hil
def test_in_loop_law_swings_up_and_balances_over_serial(
        tmp_path, domain, observer, host_stalls):  # noqa: F811
    setup = EmulatedRigSetup(via='serial', params=IN_LOOP, controller=False)
    default_qos = []
    observer.node.create_subscription(JointState, 'joint_states',
                                      lambda msg: default_qos.append(msg.name), 10)
    rig = EmulatedRig(setup, tmp_path, domain).start()
    try:
        ready, cleared = wait_driver_ready(observer, 60.0, commands=20)
        assert ready, (observer.driver_diag(), rig.children['driver'].output()[-3000:])
        assert not cleared, f'a start-up fault with the law in the loop: {cleared}'
        assert wait_for(lambda: observer.mode == 'swing_up', 5.0), observer.mode  # autostart
        diag = observer.driver_diag()
        assert diag['io'] == 'process' and diag['commander'].startswith('in-loop law')
        assert observer.enable_controller(True).success  # driver_node's, for the law
        t_enable = time.monotonic()
        assert observer.enable_driver(True).success
        began = wait_balanced(observer, 2.0, 15.0, until_fault=True)
        diag = observer.driver_diag()
        assert began is not None, f'no balance: {diag}'
        assert observer.mode == 'balance' and diag['law_mode'] == 'balance', diag
        print(f'\nin-loop law at {RATE_HZ} Hz: balanced {began - t_enable:.1f} s after enable')

        # others' commands are refused and counted; a gain change reaches the law; a value
        # the design refuses is refused with its reason; the balance holds through all three
        for _ in range(20):
            observer.publish_command(6.0)
            time.sleep(0.01)
        assert set_parameter(observer, 'controller.arm_return_rate', 0.05).successful
        bad = set_parameter(observer, 'controller.fall_deg', 1.0)
        assert not bad.successful and 'catch_deg' in bad.reason, bad.reason
        t_set = time.monotonic()  # the rig's counters reach the 1 Hz diagnostics at 5 Hz
        assert wait_for(lambda: observer.driver_diag_after(t_set).get('law_retunes') == '1',
                        3.5), observer.driver_diag()
        diag = observer.driver_diag()
        assert int(diag['commands_from_other_publishers']) >= 1, diag
        # still balancing: the law in balance, armed, and the pendulum within 2 deg (a
        # momentary excursion of the observer's latest sample is given 2 s)
        assert wait_for(lambda: observer.balanced_since(2.0) is not None, 2.0), \
            (observer.pendulum_wrapped_deg(time.monotonic() - 1.0)[-5:], observer.driver_diag())
        assert observer.mode == 'balance' and diag['state'] == 'armed', diag

        with observer.lock:
            volts = [v for t, v in zip(observer.data.command_rx, observer.data.command)
                     if t > began]
            states = sum(1 for t in observer.data.state_rx if t > began)
        assert volts and max(abs(v) for v in volts) > 0.0 and len(volts) > 0.5 * states
        diag = observer.driver_diag()
        on_time = int(diag['feedback_received'])
        print(f'in-loop: {diag["law_samples"]} samples through the law, rig round trip p50 '
              f'{diag["round_trip_p50_ms"]} ms p99 {diag["round_trip_p99_ms"]} ms, overruns '
              f'{diag["overruns"]} of {diag["cycles"]} cycles, feedback {on_time}, host '
              f'stalled {host_stalls.within(began, time.monotonic()) * 1e3:.1f} ms')

        assert len(default_qos) > 100 and default_qos[-1] == ['arm', 'pendulum'], \
            len(default_qos)

        # the driver disarmed: the law goes idle until its own enable (controller_node's rule)
        assert observer.enable_driver(False).success
        assert wait_for(lambda: observer.mode == 'idle', 3.0), observer.mode
    finally:
        codes = rig.close()
    assert codes['driver'] == 0 and codes['emulator'] == 0
