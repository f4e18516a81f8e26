"""JointState commands (ros2_control's topic-based system) into amplifier volts, and the
arbitration between them and motor_command (core/command/inputs.py), without ROS."""
import math
import xml.etree.ElementTree as ET

import numpy as np
import pytest

from repo_paths import CONFIG
from rotpend_ros.core.command.inputs import (JointCommandConverter, JointCommandError,
                                             WARN_PERIOD_S)
from rotpend_ros.core.config import RigConfig
from rotpend_ros.core.model.integrate import integrate
from rotpend_ros.core.schema import ConfigError
from rotpend_ros.core.sim.lockstep import SimulatorLoop
from rotpend_ros.core.model.urdf import TOPIC_SYSTEM_PLUGIN
from rotpend_ros.tools.urdf import main as urdf_tool

pytestmark = pytest.mark.unit

FURUTA = RigConfig.from_file(CONFIG / 'furuta.yaml')
PARALLEL = RigConfig.from_file(CONFIG / 'double_parallel_strong.yaml')
SERIAL = RigConfig.from_file(CONFIG / 'double_serial.yaml')


def topic_based_system_message(joints):
    """What joint_state_topic_hardware_interface's write() publishes, re-stated from its
    source: ``name`` lists every joint of the <ros2_control> block; each command array holds
    one entry per joint that has that command interface, in joint order.

    ``joints`` is a list of (name, {interface: command value}).
    """
    msg = {'name': [], 'position': [], 'velocity': [], 'effort': []}
    for name, commands in joints:
        msg['name'].append(name)
        for interface, value in commands.items():
            msg[interface].append(value)
    return msg


def inputs_of(cfg, command_input):
    return cfg.with_values(io__command_input=command_input).command_inputs()


def test_topic_based_system_message_is_accepted_and_converted_through_the_actuator():
    # The URDF block of the README: the arm has an effort command interface, the pendulum none.
    msg = topic_based_system_message([('arm', {'effort': 0.2}), ('pendulum', {})])
    assert msg['effort'] == [0.2] and msg['name'] == ['arm', 'pendulum']
    inputs = inputs_of(FURUTA, 'joint_commands')
    volts = inputs.joint_command(msg['name'], msg['effort'], msg['position'], msg['velocity'])
    # Furuta: current amplifier, T = K_T K_A V, stated independently of the converter.
    p = FURUTA.actuator().params
    assert volts == pytest.approx(0.2 / (p.k_t * p.k_a), rel=1e-12)
    assert inputs.counters.joint_commands_accepted == 1


@pytest.mark.parametrize('tau', [-0.6, -0.05, 0.0, 0.013, 0.4])
def test_one_simulated_sample_with_the_converted_volts_is_the_sample_under_that_torque(tau):
    rig = FURUTA.rig()
    converter = JointCommandConverter(rig.plant.joint_names, rig.actuator)
    x = np.array([0.3, 2.9, -1.5, 4.0])
    volts = converter.to_volts(['arm', 'pendulum'], [tau], arm_rate=float(x[2]))
    assert abs(volts) <= rig.voltage_limit
    # The simulator's step in volts against the plant stepped with the torque itself.
    by_volts = rig.step(x, volts, FURUTA.dt, 4)
    by_torque = integrate(lambda s: rig.plant.derivative(s, tau), x, FURUTA.dt, 4)
    np.testing.assert_allclose(by_volts, by_torque, rtol=0, atol=1e-12)


@pytest.mark.parametrize('arm_rate', [-8.0, 0.0, 3.0])
def test_dc_motor_conversion_includes_the_back_emf_at_the_measured_arm_rate(arm_rate):
    rig = PARALLEL.rig()  # voltage-driven DC motor: torque depends on the arm rate
    converter = JointCommandConverter(rig.plant.joint_names, rig.actuator)
    tau = 0.4 * rig.actuator.torque(rig.voltage_limit, 0.0)
    volts = converter.to_volts(['arm', 'pendulum1', 'pendulum2'], [tau, 0.0, 0.0],
                               arm_rate=arm_rate)
    x = np.array([0.0, 0.1, math.pi, arm_rate, 0.0, 0.0])
    assert rig.torque(x, volts) == pytest.approx(tau, rel=1e-12)
    if arm_rate:
        assert volts != pytest.approx(converter.to_volts(['arm'], [tau], arm_rate=0.0))


def test_full_and_packed_forms_in_any_order_give_the_same_volts():
    converter = JointCommandConverter(SERIAL.plant().joint_names, SERIAL.actuator())
    packed = converter.to_volts(['arm', 'pendulum1', 'pendulum2'], [0.1])
    assert converter.to_volts(['pendulum2', 'arm', 'pendulum1'], [math.nan, 0.1, 0.0]) == packed
    assert converter.to_volts(['arm'], [0.1]) == packed
    assert converter.to_volts(['pendulum1', 'arm'], [0.1]) == packed  # packed: the arm's


@pytest.mark.parametrize('fields, reason', [
    ({'names': ['pendulum1'], 'effort': [0.1]}, "no 'arm' in name"),
    ({'names': ['pendulum1', 'pendulum2'], 'effort': [0.1, 0.0]}, "no 'arm' in name"),
    ({'names': [], 'effort': []}, "no 'arm' in name"),
    ({'names': ['arm', 'elbow'], 'effort': [0.1]}, "unknown joint 'elbow'"),
    ({'names': ['arm', 'arm'], 'effort': [0.1, 0.1]}, 'named twice'),
    ({'names': ['arm', 'pendulum1', 'pendulum2'], 'effort': [0.1, 0.0]},
     '2 efforts for 3 names'),
    ({'names': ['arm', 'pendulum1'], 'effort': []}, 'no effort'),
    ({'names': ['arm', 'pendulum1', 'pendulum2'], 'effort': [0.1, 0.3, 0.0]},
     "effort 0.3 N m for 'pendulum1'"),
    ({'names': ['arm'], 'effort': [0.1], 'position': [1.0]}, 'position (1)'),
    ({'names': ['arm'], 'effort': [0.1], 'velocity': [2.0]}, 'velocity (1)'),
])
def test_malformed_commands_are_refused_with_a_reason_counted_and_have_no_effect(
        fields, reason):
    converter = JointCommandConverter(SERIAL.plant().joint_names, SERIAL.actuator())
    with pytest.raises(JointCommandError, match=reason.replace('(', r'\(').replace(')', r'\)')):
        converter.to_volts(**fields)
    inputs = inputs_of(SERIAL, 'joint_commands')
    loop = SimulatorLoop(SERIAL.plant_simulator(), lockstep=True, timeout=1.0)
    loop.start(0.0)
    assert inputs.joint_command(fields['names'], fields['effort'], fields.get('position', ()),
                                fields.get('velocity', ())) is None
    assert inputs.counters.joint_commands_malformed == 1
    assert inputs.counters.joint_commands_accepted == 0
    assert reason in inputs.last_refusal and "'joint_commands'" in inputs.last_refusal
    assert loop.commands_received == 0 and loop.command == 0.0  # nothing reached the plant
    [warning] = inputs.take_warnings(0.0)
    assert reason in warning


def test_non_finite_effort_is_refused_downstream_like_a_nan_motor_command():
    inputs = inputs_of(FURUTA, 'joint_commands')
    sim = FURUTA.plant_simulator()
    core = FURUTA.driver_core()
    for i, bad in enumerate((math.nan, math.inf, -math.inf)):
        volts = inputs.joint_command(['arm', 'pendulum'], [bad])
        assert math.isnan(volts)
        assert sim.accept(volts) == 0.0 and sim.commands_rejected == i + 1
        assert core.on_command(volts, 1.0) == 0.0 and core.counters.commands_rejected == i + 1
        assert core.last_command_t is None  # does not feed the driver's watchdog
    # NaN for a pendulum is "no command" (what a controller leaves in unused interfaces).
    assert inputs.joint_command(['arm', 'pendulum'], [0.1, math.nan]) == pytest.approx(
        inputs.joint_command(['arm'], [0.1]))


def test_effort_beyond_the_limit_is_clamped_and_counted_by_the_receivers():
    inputs = inputs_of(FURUTA, 'joint_commands')
    limit = FURUTA.values['actuator.voltage_limit']
    sim = FURUTA.plant_simulator()
    core = FURUTA.driver_core()
    for tau, sign in ((5.0, 1.0), (-1e308, -1.0), (1e308, 1.0)):
        volts = inputs.joint_command(['arm', 'pendulum'], [tau])
        assert math.isfinite(volts)
        assert sim.accept(volts) == sign * limit
        assert core.on_command(volts, 1.0) == sign * limit
    assert sim.commands_clamped == 3 and core.counters.commands_clamped == 3
    assert sim.commands_rejected == 0 and core.counters.commands_rejected == 0


@pytest.mark.parametrize('active, other', [('motor_command', 'joint_commands'),
                                           ('joint_commands', 'motor_command')])
def test_exactly_one_input_is_active_the_other_is_refused_with_a_throttled_warning(
        active, other):
    inputs = inputs_of(FURUTA, active)
    assert inputs.report()['command_input'] == active

    def send(topic):
        if topic == 'motor_command':
            return inputs.motor_command(1.5)
        return inputs.joint_command(['arm', 'pendulum'], [0.1])

    assert send(active) is not None and inputs.take_warnings(0.0) == []
    assert all(send(other) is None for _ in range(3))
    assert inputs.counters.commands_inactive_input == 3
    [first] = inputs.take_warnings(1.0)
    assert first.startswith(f'{other} ignored') and 'io.command_input' in first
    assert f"io.command_input is {active!r}" in first and repr(other) in first
    send(other)
    assert inputs.take_warnings(1.0 + WARN_PERIOD_S / 2) == []  # throttled
    send(other)
    [second] = inputs.take_warnings(1.0 + WARN_PERIOD_S)
    assert '(2 refused since the last warning)' in second
    assert inputs.take_warnings(100.0) == []  # nothing new: nothing to say
    assert send(active) is not None  # the active input still works
    assert inputs.counters.commands_inactive_input == 5


def test_joint_commands_drive_the_core_simulation_through_the_loop():
    inputs = inputs_of(FURUTA, 'joint_commands')
    loop = SimulatorLoop(FURUTA.plant_simulator(), lockstep=True, timeout=1.0)
    loop.start(0.0)
    assert loop.arm_rate == 0.0
    for k in range(100):
        volts = inputs.joint_command(['arm', 'pendulum'], [0.2], arm_rate=loop.arm_rate)
        loop.on_command(volts, 0.001 * k)
    assert loop.sim.x[2] > 0.5  # a positive arm torque turns the arm counter-clockwise
    assert loop.arm_rate == pytest.approx(loop.sim.x[2], rel=0.1)


@pytest.mark.parametrize('key, value, named', [
    ('io__command_input', 'ros2_control', "'io.command_input'"),
    ('io__joint_commands_topic', 'joint commands', "'io.joint_commands_topic'"),
    ('io__joint_commands_topic', '', "'io.joint_commands_topic'"),
    ('io__joint_commands_topic', '/rig1/9cmd', "'io.joint_commands_topic'"),
])
def test_bad_io_keys_are_refused_by_name(key, value, named):
    with pytest.raises(ConfigError, match=named):
        FURUTA.with_values(**{key: value}).command_inputs()


@pytest.mark.parametrize('topic', ['joint_commands', '/rig1/joint_commands', '~/commands',
                                   'robot_joint_commands'])
def test_topic_names_as_ros_writes_them_are_accepted(topic):
    assert FURUTA.with_values(io__joint_commands_topic=topic).command_inputs().params \
        .joint_commands_topic == topic


@pytest.mark.parametrize('rig_name', ['furuta', 'double_parallel_strong', 'double_serial'])
def test_the_generated_ros2_control_block_sends_commands_the_rig_accepts(rig_name, capsys):
    cfg = RigConfig.from_file(CONFIG / f'{rig_name}.yaml')
    assert urdf_tool(['--config', str(CONFIG / f'{rig_name}.yaml'), '--ros2-control']) == 0
    robot = ET.fromstring(capsys.readouterr().out)
    [block] = robot.findall('ros2_control')
    hardware = block.find('hardware')
    assert hardware.find('plugin').text == TOPIC_SYSTEM_PLUGIN
    params = {p.get('name'): p.text for p in hardware.findall('param')}
    assert params['joint_states_topic'] == 'joint_states'
    assert params['joint_commands_topic'] == cfg.values['io.joint_commands_topic']
    assert float(params['trigger_joint_command_threshold']) < 0  # publish every cycle
    rig = cfg.rig()
    joints = block.findall('joint')
    assert tuple(j.get('name') for j in joints) == rig.plant.joint_names
    for j in joints:
        assert {'position', 'velocity'} <= {s.get('name') for s in j.findall('state_interface')}
    # Only the arm is commanded, in effort, within what the actuator gives at its limit.
    commands = [[c for c in j.findall('command_interface')] for j in joints]
    assert [c.get('name') for c in commands[0]] == ['effort'] and not any(commands[1:])
    limits = {p.get('name'): float(p.text) for p in commands[0][0].findall('param')}
    at_limit = rig.actuator.torque(rig.voltage_limit, 0.0)
    assert limits == {'min': pytest.approx(-at_limit), 'max': pytest.approx(at_limit)}
    # What the component writes for this block, with half the limit on the arm.
    tau = 0.5 * at_limit
    msg = topic_based_system_message(
        [(j.get('name'), {c.get('name'): tau for c in cs}) for j, cs in zip(joints, commands)])
    volts = inputs_of(cfg, 'joint_commands').joint_command(msg['name'], msg['effort'],
                                                           msg['position'], msg['velocity'])
    x = cfg.initial_state()
    assert rig.torque(x, volts) == pytest.approx(tau, rel=1e-12)


def packed_command_cdr(names, effort):
    """A sensor_msgs/JointState as the topic-based system packs it (efforts only), as CDR."""
    import struct
    body = bytearray(struct.pack('<iI', 0, 0))

    def u32(value):
        body.extend(b'\x00' * (-len(body) % 4))
        body.extend(struct.pack('<I', value))
    u32(1)
    body.append(0)  # frame_id ''
    u32(len(names))
    for name in names:
        u32(len(name) + 1)
        body.extend(name.encode() + b'\x00')
    for values in ([], [], effort):
        u32(len(values))
        if values:
            body.extend(b'\x00' * (-len(body) % 8))
            body.extend(struct.pack(f'<{len(values)}d', *values))
    return b'\x00\x01\x00\x00' + bytes(body)


def test_a_serialised_command_is_decoded_and_undecodable_bytes_are_refused_and_counted():
    inputs = inputs_of(FURUTA, 'joint_commands')
    volts = inputs.serialised_joint_command(packed_command_cdr(['arm', 'pendulum'], [0.1]))
    assert volts is not None and volts == inputs.joint_command(['arm', 'pendulum'], [0.1])
    assert inputs.serialised_joint_command(b'\x00\x01\x00\x00\x10\x00') is None
    c = inputs.counters
    assert c.joint_commands_received == 3 and c.joint_commands_malformed == 1
    assert c.joint_commands_accepted == 2
    assert any('refused' in text for text in inputs.take_warnings(0.0))
