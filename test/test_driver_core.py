"""Driver core, device emulator and driver I/O loop without ROS: conversions, calibration,
the safety state machine, the emulator's encoders/amplifier/watchdog, fault injection, and
swing-up + balance through emulator + driver + controller over python-can's virtual bus."""
import ast
import math
import os
import subprocess
import sys
import threading
import time
import uuid

import numpy as np
import pytest

from repo_paths import REPO as REPO_ROOT
from rotpend_ros.core.model.actuators import DcMotor, DcMotorParams
from rotpend_ros.core.config import RigConfig
from rotpend_ros.core.host.driver import DriverCore
from rotpend_ros.core.host.faults import Fault
from rotpend_ros.core.host.params import DriverParams
from rotpend_ros.core.host.driver_loop import DriverLoop
from rotpend_ros.core.device.emulator import FaultInjection
from rotpend_ros.core.device.runner import EmulatorRunner
from rotpend_ros.core.device.wire_log import WireLog
from rotpend_ros.core.measure.encoder import EncoderChannel
from rotpend_ros.core.link.spec import LinkSpec
from rotpend_ros.core.link.ptybridge import PtyBridge
from rotpend_ros.core.schema import ConfigError
from rotpend_ros.core.link.transport import CanTransport
from rotpend_ros.core.wire import Command, Feedback, Heartbeat, seq_delta, SetpointMode, Status
from rotpend_ros.core.wire.setpoint import SetpointConverter
from rotpend_ros.core.wrapping import wrap_deg
from rotpend_ros.testing.processes import wait_for

pytestmark = pytest.mark.timeout(60)
REPO = str(REPO_ROOT)
FURUTA = os.path.join(REPO, 'config', 'furuta.yaml')
DT = 0.002


def enable_live(drv: DriverCore, now: float) -> tuple[bool, str]:
    """enable as a receiver sees it with a commander running: its last command again."""
    drv.on_command(drv.volts, now)
    return drv.enable(True, now)


def enable_live_loop(loop: DriverLoop) -> tuple[bool, str]:
    """enable of an I/O loop whose commander sent 0 V just before."""
    loop.command(0.0)
    return loop.enable(True)


def config(**overrides):
    '''The Furuta rig; calibration on the first frame unless a test sets the rest window.'''
    overrides.setdefault('driver__calibration_rest_s', 0.0)
    return RigConfig.from_file(FURUTA, {k.replace('__', '.'): v for k, v in overrides.items()})


def core(**overrides):
    return config(**overrides).driver_core()


def feedback(seq, counts, t_us=None, status=Status(0)):
    return Feedback(seq, tuple(counts), status, None, seq * 2000 if t_us is None else t_us)


def armed_core(**overrides):
    drv = core(**overrides)
    drv.on_feedback(feedback(0, (0, 0)), 0.0)
    assert enable_live(drv, 0.0) == (True, 'armed')
    drv.on_command(1.0, 0.0)
    return drv


def wrapped_deg(angle):
    return float(wrap_deg(angle))


# --- conversions and calibration --------------------------------------------------------------

@pytest.mark.unit
def test_setpoint_conversion_current_and_duty():
    amp = SetpointConverter(SetpointMode.CURRENT_MA, amps_per_volt=0.5, current_limit_a=3.0)
    assert amp.to_setpoint(2.0) == 1000 and amp.to_setpoint(-100.0) == -3000
    assert amp.to_volts(1000) == pytest.approx(2.0)
    duty = SetpointConverter(SetpointMode.DUTY_Q15, supply_voltage=12.0)
    assert duty.to_setpoint(12.0) == 32767 and duty.to_setpoint(-50.0) == -32767
    assert duty.to_volts(duty.to_setpoint(3.0)) == pytest.approx(3.0, abs=1e-3)


@pytest.mark.unit
def test_driver_reuses_actuator_gain_for_volts_to_milliamps():
    drv = core(actuator__k_a=2.0, actuator__current_limit=5.0)
    assert drv.converter.to_setpoint(1.0) == 2000 and drv.converter.limit == 5000


@pytest.mark.unit
def test_calibration_arm_zero_pendulum_pi_and_counter_wrap():
    drv = core(driver__counter_bits=12)
    drv.on_feedback(feedback(0, (4090, 4095)), 0.0)  # power-up registers near the wrap
    assert drv.last_sample.position.tolist() == [0.0, pytest.approx(math.pi)]
    step = 2 * math.pi / 2048
    s = drv.on_feedback(feedback(1, (5, 3)), DT)  # both wrapped past 4095
    assert s.position[0] == pytest.approx(11 * step) and s.position[1] == pytest.approx(
        math.pi + 4 * step)
    s = drv.on_feedback(feedback(2, (4000, 100), t_us=20000), 0.02)  # 101 counts in 18 ms
    assert s.position[0] == pytest.approx(-90 * step)


@pytest.mark.unit
def test_signs_and_offsets_per_channel():
    drv = core(driver__signs=[-1.0, 1.0], driver__offsets=[0.5, 0.0])
    drv.on_feedback(feedback(0, (100, 200)), 0.0)
    s = drv.on_feedback(feedback(1, (90, 210)), DT)
    step = 2 * math.pi / 2048
    assert s.position[0] == pytest.approx(0.5 + 10 * step)
    assert s.position[1] == pytest.approx(math.pi + 10 * step)
    with pytest.raises(ConfigError, match='driver.signs'):
        core(driver__signs=[0.5, 1.0])
    with pytest.raises(ConfigError, match='driver.offsets'):
        core(driver__offsets=[0.0])


@pytest.mark.unit
def test_velocity_uses_device_clock_and_effort_is_arm_torque():
    drv = armed_core()
    for k in range(1, 200):
        s = drv.on_feedback(Feedback(k, (k, 0), Status.ENABLED, 500, k * 2000), k * DT)
    assert s.velocity[0] == pytest.approx(2 * math.pi / 2048 / DT, rel=1e-3)
    assert s.effort.tolist() == [pytest.approx(0.0833 * 0.5), 0.0]  # k_t * measured current


@pytest.mark.unit
def test_duty_mode_needs_no_current_amplifier_and_current_mode_does():
    drv = core(driver__setpoint_mode='duty', driver__supply_voltage=24.0)
    assert drv.converter.mode is SetpointMode.DUTY_Q15
    with pytest.raises(ConfigError, match='setpoint_mode'):
        DriverCore(DriverParams(), ('arm', 'pendulum'), DcMotor(DcMotorParams()), 10.0)
    duty = DriverCore(DriverParams(setpoint_mode='duty', calibration_rest_s=0.0),
                      ('arm', 'pendulum'), DcMotor(DcMotorParams()), 10.0)
    duty.on_feedback(feedback(0, (0, 0)), 0.0)
    enable_live(duty, 0.0)
    duty.on_command(6.0, 0.0)
    assert duty.next_command() == Command(1, True, 16384, SetpointMode.DUTY_Q15)


# --- the safety state machine ----------------------------------------------------------------

@pytest.mark.unit
def test_disarmed_at_start_and_enable_refused_before_calibration():
    drv = core()
    assert drv.state == 'disarmed' and drv.setpoint == 0
    assert enable_live(drv, 0.0)[0] is False
    drv.on_feedback(feedback(0, (0, 0)), 0.0)
    drv.on_command(2.0, 0.0)
    assert drv.setpoint == 0 and drv.next_command().enable is False
    assert enable_live(drv, 0.0)[0]
    assert drv.setpoint == 2000 and drv.next_command() == Command(2, True, 2000)


@pytest.mark.unit
def test_nan_inf_refused_and_out_of_range_clamped_and_counted():
    drv = armed_core()
    for bad in (math.nan, math.inf, -math.inf):
        assert drv.on_command(bad, 0.001) == 0.0
    assert drv.setpoint == 0 and drv.counters.commands_rejected == 3
    assert drv.on_command(50.0, 0.001) == 10.0 and drv.setpoint == 10000
    assert drv.on_command(-50.0, 0.001) == -10.0 and drv.counters.commands_clamped == 2


@pytest.mark.unit
def test_command_watchdog_faults_and_needs_clear_then_enable():
    drv = armed_core(driver__stale_timeout=10.0)
    assert drv.next_expiry() == pytest.approx(0.05)
    drv.check(0.049)
    assert drv.driving
    drv.check(0.051)
    assert drv.faults == {Fault.COMMAND_WATCHDOG} and drv.setpoint == 0
    drv.on_command(1.0, 0.06)
    assert drv.setpoint == 0, 'a fresh command does not re-arm'
    assert enable_live(drv, 0.06)[0] is False and drv.counters.enables_refused == 1
    ok, text = drv.clear_fault(0.07)
    assert ok and 'command_watchdog' in text and drv.state == 'disarmed'
    assert enable_live(drv, 0.07)[0] and drv.setpoint == 1000
    assert drv.counters.watchdog_faults == 1 and drv.counters.clears == 1


@pytest.mark.unit
def test_each_newly_latched_fault_is_queued_once_with_its_reason_for_the_log():
    drv = armed_core(driver__stale_timeout=10.0)
    drv.check(0.051)
    drv.check(0.06)  # still latched: not queued again
    assert [(k, r[:22]) for k, r in drv.fault_events] == [
        (Fault.COMMAND_WATCHDOG, 'no motor_command for 0')]
    logged = []
    loop = DriverLoop(drv, lambda: None, DT, error=logged.append)
    loop._report_faults()  # noqa: SLF001 (what the I/O thread calls after the zero is sent)
    assert logged == [f'fault command_watchdog: {drv.fault_reason.split(": ", 1)[1]}; output '
                      'zero, disarmed (clear_fault, then enable)'] and not drv.fault_events
    # what driver_node's warnings tell apart: the volts the loop accepted for a command
    assert [loop.command(v) for v in (math.nan, 50.0, -3.0)] == [0.0, 10.0, -3.0]


@pytest.mark.unit
def test_watchdog_inactive_while_disarmed_and_counts_from_enable():
    drv = core(driver__stale_timeout=10.0)
    drv.on_feedback(feedback(0, (0, 0)), 0.0)
    drv.check(5.0)
    assert not drv.faults
    drv = core()
    drv.on_feedback(feedback(0, (0, 0)), 0.0)
    drv.on_command(1.0, 0.0)
    drv.on_feedback(feedback(1, (0, 0)), 1.0)
    enable_live(drv, 1.0)
    drv.check(1.019)
    assert drv.driving


@pytest.mark.unit
def test_stale_encoder_faults_with_zero_output():
    drv = armed_core(driver__stale_timeout=0.02)
    assert drv.next_expiry() == pytest.approx(0.02)
    drv.on_command(1.0, 0.015)
    drv.check(0.019)
    assert drv.driving
    drv.check(0.021)
    assert Fault.STALE_ENCODER in drv.faults and drv.setpoint == 0
    assert 'no device frame' in drv.fault_reason


@pytest.mark.unit
def test_arm_limit_is_latched():
    drv = armed_core(driver__arm_limit=1.0)
    beyond = int(1.1 / (2 * math.pi / 2048))
    t = 0.05  # 1.1 rad in 50 ms: a plausible arm speed
    drv.on_feedback(feedback(1, (beyond, 0), t_us=int(t * 1e6)), t)
    assert drv.faults == {Fault.ARM_LIMIT} and drv.setpoint == 0
    drv.on_feedback(feedback(2, (0, 0), t_us=int(2 * t * 1e6)), 2 * t)
    assert drv.faults == {Fault.ARM_LIMIT}, 'latched after the arm came back'
    assert drv.clear_fault(2 * t)[0] and enable_live(drv, 2 * t)[0]


def _drive(drv, volts, counts_of, t0, seconds):
    """Feed ``seconds`` of 500 Hz Feedback with the arm at ``counts_of(t)``, commanding
    ``volts`` each sample; returns the time of the first fault (None if none)."""
    n0 = round(t0 / DT)
    for i in range(round(seconds / DT)):
        t = t0 + i * DT
        drv.on_command(volts, t)
        drv.on_feedback(feedback(n0 + i, (counts_of(t), 0), t_us=int(t * 1e6)), t)
        if drv.faults:
            return t
    return None


@pytest.mark.unit
def test_stall_protection_faults_a_large_command_on_a_still_arm_counter():
    drv = armed_core()  # 10 V limit: the stall check counts commands of 5 V and more
    t = _drive(drv, 6.0, lambda t: 7, 0.0, 1.0)         # a frozen (or blocked) arm
    assert drv.faults == {Fault.ARM_STALL} and drv.setpoint == 0
    assert t == pytest.approx(0.3, abs=2 * DT) and 'encoder frozen' in drv.fault_reason
    assert drv.counters.stall_faults == 1 and drv.report()['stall_faults'] == 1


@pytest.mark.unit
def test_stall_protection_leaves_a_moving_arm_and_small_commands_alone():
    drv = armed_core()
    assert _drive(drv, 9.0, lambda t: int(400 * t), 0.0, 2.0) is None  # swing-up: it moves
    assert _drive(drv, 4.0, lambda t: 800, 2.0, 2.0) is None            # balance: small volts
    dither = lambda t: 801 + round(t / DT) % 3 - 1  # noqa: E731  800, 801, 802: a 2-count span
    assert _drive(drv, -6.0, dither, 4.0, 2.0) is not None, 'a 2-count dither is no motion'
    off = armed_core(driver__stall_command=0.0)
    assert _drive(off, 9.0, lambda t: 0, 0.0, 2.0) is None, 'stall_command 0 turns it off'


@pytest.mark.unit
def test_device_faults_and_device_watchdog_while_armed():
    drv = armed_core()
    drv.on_feedback(feedback(1, (0, 0), status=Status.OVER_CURRENT), DT)
    assert drv.faults == {Fault.DEVICE_FAULT}
    drv = armed_core()
    drv.on_feedback(feedback(1, (0, 0), status=Status.WATCHDOG), DT)
    assert drv.faults == {Fault.DEVICE_WATCHDOG}
    drv = core()
    drv.on_feedback(feedback(0, (0, 0), status=Status.WATCHDOG), 0.0)
    drv.on_feedback(feedback(1, (0, 0), status=Status.WATCHDOG), DT)
    assert not drv.faults, 'a device watchdog while disarmed is no fault'


@pytest.mark.unit
def test_link_lost_fault_refuses_clear_until_restored():
    drv = armed_core()
    drv.on_link_lost('EIO')
    assert drv.faults == {Fault.LINK_LOST} and drv.setpoint == 0
    assert drv.clear_fault(1.0)[0] is False
    drv.on_link_restored(1.0)
    assert drv.clear_fault(1.0)[0] and drv.state == 'disarmed'


@pytest.mark.unit
def test_duplicate_and_late_feedback_are_not_published():
    drv = core()
    drv.on_feedback(feedback(5, (0, 0)), 0.0)
    assert drv.on_feedback(feedback(6, (1, 0)), DT) is not None
    assert drv.on_feedback(feedback(6, (1, 0)), DT) is None
    assert drv.on_feedback(feedback(4, (1, 0)), DT) is None
    assert drv.counters.feedback_stale_seq == 2 and drv.report()['seq_duplicates'] == 1


@pytest.mark.unit
def test_report_has_every_counter():
    report = armed_core().report()
    for key in ('state', 'commands_rejected', 'commands_clamped', 'watchdog_faults',
                'stale_faults', 'arm_limit_faults', 'device_faults', 'link_faults',
                'seq_dropped', 'max_count_step', 'arm_rad', 'pendulum_rad'):
        assert key in report


# --- the emulator ------------------------------------------------------------------------------

def emulator(faults=None, **overrides):
    return config(**overrides).device_emulator(faults)


@pytest.mark.unit
def test_emulator_encoders_quantise_and_wrap_at_counter_width():
    emu = emulator(driver__counter_bits=10, emulator__counter_offsets=[1020.0, 0.0])
    fb = emu.tick(0.0)
    assert fb.counts == ((1020) % 1024, 1024 % 1024)  # pendulum at pi is half a turn
    emu.sim.x[0] = 10 * 2 * math.pi / 2048 + 1e-9
    assert emu.tick(DT).counts[0] == (1020 + 10) % 1024


@pytest.mark.unit
def test_emulator_clock_wraps_u32_and_driver_unwraps_it():
    emu = emulator(emulator__clock_start_us=2**32 - 3000)
    drv = core()
    stamps = []
    for k in range(4):
        fb = emu.tick(k * DT)
        stamps.append(fb.timestamp_us)
        drv.on_feedback(fb, k * DT)
    assert stamps[2] < stamps[1]
    assert drv.last_sample.device_t == pytest.approx((2**32 - 3000) * 1e-6 + 3 * DT)


@pytest.mark.unit
def test_emulator_current_limit_and_watchdog():
    emu = emulator(actuator__current_limit=2.0, emulator__watchdog_timeout=0.01)
    emu.receive(Command(1, True, 5000), 0.0)
    emu.tick(0.0)
    fb = emu.tick(DT)
    assert fb.status & Status.OVER_CURRENT and fb.status & Status.ENABLED
    assert fb.current_ma == 2000
    emu.tick(0.011)
    fb = emu.tick(0.012)
    assert emu.applied_setpoint == 0 and fb.current_ma == 0
    assert fb.status & Status.WATCHDOG and not fb.status & Status.ENABLED
    emu.receive(Heartbeat(2), 0.013)
    assert not emu.tick(0.013).status & Status.WATCHDOG
    assert emu.applied_setpoint == 0, 'drives again only on a Command with ENABLE'
    assert emu.counters.watchdog_trips == 1


@pytest.mark.unit
def test_emulator_refuses_a_command_in_the_wrong_mode():
    emu = emulator()
    emu.receive(Command(1, True, 1000, SetpointMode.DUTY_Q15), 0.0)
    emu.tick(0.0)
    assert emu.applied_setpoint == 0 and emu.counters.mode_errors == 1


@pytest.mark.unit
def test_emulator_frozen_encoder_and_amp_fault():
    faults = FaultInjection(frozen={0})
    emu = emulator(faults)
    first = emu.tick(0.0).counts[0]
    emu.sim.x[0] = 1.0
    assert emu.tick(DT).counts[0] == first
    faults.frozen.clear()
    assert emu.tick(2 * DT).counts[0] != first
    faults.amp_fault = True
    emu.receive(Command(1, True, 1000), 0.0)
    fb = emu.tick(3 * DT)
    assert fb.status & Status.AMP_FAULT and emu.applied_setpoint == 0
    assert not fb.status & Status.ENABLED, 'ENABLED means the output stage drives'
    faults.amp_fault = False
    emu.receive(Heartbeat(2), 4 * DT)
    emu.tick(4 * DT)
    assert emu.applied_setpoint == 0 and not emu.tick(5 * DT).status & Status.ENABLED
    emu.receive(Command(3, True, 1000), 5 * DT)  # re-armed only by a new ENABLE
    emu.tick(6 * DT)
    assert emu.applied_setpoint == 1000


# --- closed loop in-process over python-can's virtual bus ------------------------------------

@pytest.mark.hil
def test_swing_up_and_balance_over_virtual_can_bus(no_leaks):
    cfg = config(emulator__counter_offsets=[65000.0, 123.0], driver__signs=[1.0, -1.0])
    emu = cfg.device_emulator()
    drv = cfg.driver_core(seq_bits=8)
    ctl = cfg.controller_core()
    ctl.enable(True)
    spec = LinkSpec.from_params(cfg.section(DriverParams, 'driver'), 2)
    channel = f'rotpend-{uuid.uuid4().hex}'
    spec = LinkSpec('can', interface='virtual', channel=channel, ids=spec.ids, wire=spec.wire)
    errors = []
    with spec.open() as device, spec.open() as host:
        pend = []
        for k in range(int(9.0 / DT)):
            t = k * DT
            sampled = emu.x.copy()
            device.send(emu.tick(t))
            msgs = host.poll(1.0)
            assert len(msgs) == 1 and isinstance(msgs[0], Feedback)
            s = drv.on_feedback(msgs[0], t)
            if k == 0:
                enable_live(drv, t)
            volts = ctl.update(np.concatenate([s.position, s.velocity]), DT)
            drv.on_command(volts, t)
            drv.check(t)
            host.send(drv.next_command())
            for msg in device.poll(1.0):
                emu.receive(msg, t)
            pend.append(wrapped_deg(float(emu.x[1])))
            errors.append(float(np.max(np.abs(s.position - sampled[:2]))))
        assert host.decode_stats.errors == device.decode_stats.errors == 0
    assert drv.state == 'armed' and drv.counters.faults == 0
    last = np.abs(np.array(pend[-int(3.0 / DT):]))
    assert last.max() < 2.0, f'pendulum not balanced: max {last.max():.2f} deg in the last 3 s'
    assert max(errors) < 2 * 2 * math.pi / 2048, 'driver angle = true angle within 2 counts'


# --- runner and driver loop over a pty bridge, real time ------------------------------------

class Rig:
    """Emulator runner thread + driver loop on the two ends of a pty bridge."""

    def __init__(self, bridge, cfg, faults=None):
        self.bridge = bridge
        self.emu = cfg.device_emulator(faults)
        self.drv = cfg.driver_core()
        spec = LinkSpec.from_params(cfg.section(DriverParams, 'driver'), 2)
        self.runner = EmulatorRunner(self.emu, spec.with_endpoint(port=bridge.paths[1]).open,
                                     WireLog(None))
        self.loop = DriverLoop(self.drv, spec.with_endpoint(port=bridge.paths[0]).open, DT)
        self.thread = threading.Thread(target=self.runner.run)

    def __enter__(self):
        self.thread.start()
        self.loop.connect(5.0)
        self.loop.start()
        return self

    def __exit__(self, *exc):
        self.loop.close()
        self.runner.stop_event.set()
        self.thread.join()

    def commands_after(self, t):
        return [c for c in self.runner.log.commands if c.t > t]


@pytest.mark.hil
def test_driver_loop_watchdog_zero_on_the_wire(no_leaks, host_stalls):
    cfg = config()
    with PtyBridge() as bridge, Rig(bridge, cfg) as rig:
        assert enable_live_loop(rig.loop)[0]
        # fed while waiting, so a host stall in the wait cannot trip the watchdog before t_last
        assert wait_for(lambda: rig.loop.command(1.0) is not None
                        and any(c.setpoint == 1000 for c in rig.runner.log.commands))
        t_last = time.monotonic()
        rig.loop.command(1.0)
        assert wait_for(lambda: rig.drv.faults)
        assert wait_for(lambda: any(c.setpoint == 0 for c in rig.commands_after(t_last)))
        zero = next(c for c in rig.commands_after(t_last) if c.setpoint == 0)
        delay = zero.t - t_last
        # The I/O thread checks on its 2 ms grid and writes at the next cycle, and a loaded
        # host wakes it late by a few ms: three samples of slack, as in test_driver_hil, on top
        # of any time the host itself stalled in between (88.6 ms once in a full run).
        stalled = host_stalls.within(t_last, zero.t)
        assert 0.05 <= delay <= 0.05 + 3 * DT + stalled, \
            f'zero on the wire after {delay * 1e3:.1f} ms (host stalled {stalled * 1e3:.1f} ms)'
        assert rig.drv.faults == {Fault.COMMAND_WATCHDOG}
        later = rig.commands_after(zero.t)
        assert all(c.setpoint == 0 and not c.enable for c in later)


@pytest.mark.process
def test_realtime_requests_report_success_or_why():
    # In a child: mlockall(MCL_FUTURE) in the test process would slow every later test.
    # The child reports what it asked for and what the kernel then says it has: each report
    # must be true ('' exactly when the thread is SCHED_FIFO / memory is locked).
    code = ('import os, re\n'
            'from rotpend_ros.core.host.driver_loop import lock_memory, set_realtime\n'
            'rt, mlock = set_realtime(1), lock_memory()\n'
            "status = open('/proc/self/status').read()\n"
            "locked_kb = int(re.search(r'VmLck:\\s+(\\d+)', status).group(1))\n"
            'print(repr((rt, mlock, os.sched_getscheduler(0) == os.SCHED_FIFO, locked_kb)))\n')
    done = subprocess.run([sys.executable, '-c', code], capture_output=True, text=True,
                          cwd=REPO, env={**os.environ, 'PYTHONPATH': REPO}, timeout=30)
    assert done.returncode == 0, done.stderr
    rt, mlock, is_fifo, locked_kb = ast.literal_eval(done.stdout.strip())
    assert (rt == '') == is_fifo, (rt, is_fifo)
    assert rt == '' or rt.startswith('SCHED_FIFO 1 not permitted')
    assert (mlock == '') == (locked_kb > 0), (mlock, locked_kb)
    assert mlock == '' or mlock.startswith('mlockall not permitted')


@pytest.mark.hil
def test_driver_loop_reconnects_and_drives_only_after_clear_and_enable(no_leaks):
    cfg = config(driver__reconnect_period=0.05)
    with PtyBridge() as bridge, Rig(bridge, cfg) as rig:
        enable_live_loop(rig.loop)
        bridge.disconnect(0)
        assert wait_for(lambda: Fault.LINK_LOST in rig.drv.faults)
        assert rig.drv.setpoint == 0 and not rig.drv.link_up
        bridge.reconnect(0)
        assert wait_for(lambda: rig.drv.link_up and rig.loop.stats.reconnects == 1)
        t_back = time.monotonic()
        n0 = rig.drv.counters.feedback_received
        assert wait_for(lambda: rig.drv.counters.feedback_received > n0 + 10)
        rig.loop.command(2.0)
        assert not rig.drv.driving and enable_live_loop(rig.loop)[0] is False
        assert rig.loop.clear_fault()[0]
        rig.loop.command(2.0)
        assert not rig.drv.driving, 'clear_fault leaves the driver disarmed'
        assert enable_live_loop(rig.loop)[0]
        rig.loop.command(2.0)
        assert wait_for(lambda: any(c.setpoint == 2000 for c in rig.commands_after(t_back)))


@pytest.mark.hil
def test_runner_fault_injection_is_counted_by_the_host_decoder(no_leaks):
    cfg = config()
    faults = FaultInjection(drop_rate=0.1, corrupt_rate=0.1, bus_error_rate=0.1, seed=3)
    with PtyBridge() as bridge:
        spec = LinkSpec.from_params(cfg.section(DriverParams, 'driver'), 2)
        runner = EmulatorRunner(cfg.device_emulator(faults),
                                spec.with_endpoint(port=bridge.paths[1]).open)
        with spec.with_endpoint(port=bridge.paths[0]).open() as host:
            thread = threading.Thread(target=runner.run, args=(0.6,))
            thread.start()
            got = []
            while thread.is_alive() or got == []:
                got += host.poll(0.05)
            thread.join()
            got += host.poll(0.05)
        c = runner.emu.counters
        assert c.feedback_dropped > 0 and c.feedback_corrupted > 0 and c.noise_injected > 0
        assert len(got) == c.feedback_sent
        assert host.decode_stats.crc_errors >= c.feedback_corrupted


@pytest.mark.hil
def test_runner_can_corruption_is_refused_by_dlc(no_leaks):
    cfg = config()
    channel = f'rotpend-{uuid.uuid4().hex}'
    with CanTransport('virtual', channel) as host:
        runner = EmulatorRunner(cfg.device_emulator(FaultInjection(
            corrupt_rate=0.3, bus_error_rate=0.3, seed=1)), lambda: CanTransport(
            'virtual', channel))
        thread = threading.Thread(target=runner.run, args=(0.3,))
        thread.start()
        thread.join()
        got = []
        while msgs := host.poll(0.01):
            got += msgs
    assert len(got) == runner.emu.counters.feedback_sent
    assert host.decode_stats.dlc_errors > 0 and host.decode_stats.unknown_id > 0


# --- the wire's own safety: lost disables, keep-alive in every state, untrustworthy unwrap ----

@pytest.mark.unit
def test_a_device_still_enabled_after_the_grace_gets_the_disable_again_then_a_fault():
    drv = armed_core()
    assert drv.next_command().enable
    drv.enable(False, 0.0)
    assert not drv.next_command().enable
    for k in range(1, 1 + 3):  # frames sampled before the device got the disable
        drv.on_feedback(feedback(k, (0, 0), status=Status.ENABLED), k * DT)
    assert not drv.resend_disable and drv.counters.lost_disables == 0
    drv.on_feedback(feedback(4, (0, 0), status=Status.ENABLED), 4 * DT)
    assert drv.resend_disable and drv.counters.lost_disables == 1
    assert drv.next_command().enable is False and not drv.resend_disable
    drv.on_feedback(feedback(5, (0, 0)), 5 * DT)  # the resend arrived
    assert not drv.faults and drv.counters.disable_resends == 1
    drv.on_feedback(feedback(6, (0, 0), status=Status.ENABLED), 6 * DT)
    assert drv.counters.lost_disables == 2, 'a new episode after the device obeyed'
    stale = drv.params.stale_timeout
    for k in range(7, 7 + int(stale / DT) + 2):  # a device that ignores every disable
        drv.on_feedback(feedback(k, (0, 0), status=Status.ENABLED), k * DT)
    assert drv.faults == {Fault.DEVICE_FAULT} and 'still reports ENABLED' in drv.fault_reason


@pytest.mark.unit
def test_enabled_status_while_driving_is_no_lost_disable():
    drv = armed_core()
    drv.next_command()
    for k in range(1, 20):
        drv.on_feedback(feedback(k, (0, 0), status=Status.ENABLED), k * DT)
    assert not drv.resend_disable and drv.counters.lost_disables == 0 and not drv.faults


@pytest.mark.unit
def test_a_gap_that_breaks_the_unwrap_needs_a_recalibration():
    drv = core(driver__counter_bits=8, driver__max_joint_speed=50.0)
    # 127 counts at 50 rad/s with 2048 counts per revolution: 7.8 ms.
    assert drv.unwrap_max_gap == pytest.approx(127 * 2 * math.pi / 2048 / 50.0)
    drv.on_feedback(feedback(0, (0, 0)), 0.0)
    assert drv.on_feedback(feedback(1, (10, 0)), DT) is not None  # 2 ms: trusted
    assert drv.on_feedback(feedback(6, (20, 0)), 6 * DT) is None  # 10 ms gap, host and device
    assert drv.faults == {Fault.UNWRAP_LOST} and not drv.calibrated
    assert drv.clear_fault(6 * DT)[0]
    ok, why = enable_live(drv, 6 * DT)
    assert not ok and 'calibrate' in why
    assert drv.on_feedback(feedback(7, (30, 0)), 7 * DT) is None, 'nothing published'
    assert drv.request_calibration()[0]
    s = drv.on_feedback(feedback(8, (40, 100)), 8 * DT)
    assert s.position.tolist() == [0.0, pytest.approx(math.pi)]
    assert enable_live(drv, 8 * DT)[0] and drv.counters.calibrations == 2
    assert drv.request_calibration() == (False, 'armed: disable first')


@pytest.mark.unit
def test_a_w8_gap_with_the_arm_moving_is_caught_not_unwrapped_wrongly():
    cfg = config(driver__counter_bits=8)
    emu = cfg.device_emulator()
    drv = cfg.driver_core()
    drv.on_feedback(emu.tick(0.0), 0.0)
    emu.sim.x[2] = 20.0  # the arm turns at 20 rad/s: 6.5 counts per 2 ms sample
    for k in range(1, 5):
        assert drv.on_feedback(emu.tick(k * DT), k * DT) is not None
    for k in range(5, 25):  # 40 ms without Feedback: the arm moves about 0.8 rad = 260 counts
        emu.tick(k * DT)
    fb = emu.tick(25 * DT)
    moved = EncoderChannel(2048, 16).angle_to_count(float(emu.x[0])) - drv.unwrappers[0].count
    assert abs(moved) > 128, 'the test moves the counter more than half its range'
    assert drv.on_feedback(fb, 25 * DT) is None
    assert Fault.UNWRAP_LOST in drv.faults and not drv.calibrated


@pytest.mark.hil
def test_a_disable_the_board_missed_is_repeated_within_the_grace(no_leaks, host_stalls):
    # Not a test of the stale-encoder check: a host stall must not fault it first.
    cfg = config(driver__watchdog_timeout=1.0, driver__stale_timeout=0.5)
    with PtyBridge() as bridge, Rig(bridge, cfg) as rig:
        assert enable_live_loop(rig.loop)[0]
        for _ in range(10):
            rig.loop.command(1.0)
        assert wait_for(lambda: rig.emu.applied_setpoint == 1000)
        rig.emu.faults.lose_disables = 1  # the board misses the next disable
        t_off = time.monotonic()
        rig.loop.enable(False)
        assert wait_for(lambda: rig.emu.applied_setpoint == 0 and not rig.emu.enabled)
        # The resend is the first disable after the lost one's sequence number: after a
        # stall of the emulator's thread both arrive in one read, with one arrival time.
        lost_seq = next(int(detail.split()[1]) for _, name, detail in rig.runner.log.events
                        if name == 'lost_disable')
        heard = next(c for c in rig.runner.log.commands
                     if seq_delta(c.seq, lost_seq, 16) > 0 and not c.enable)
        delay = heard.t - t_off
        # Resent after 3 Feedbacks (6 ms), else the keep-alive (20 ms); before, never.
        stalled = host_stalls.within(t_off, heard.t)
        assert delay < rig.drv.params.heartbeat_period + 0.015 + stalled, \
            f'disable heard after {delay} s (host stalled {stalled} s)'
        assert rig.drv.counters.lost_disables >= 1 and rig.drv.counters.disable_resends >= 1
        assert not rig.drv.faults


def host_silences(log, t0, t1, host_stalls):
    """Gaps between host messages the device received in [t0, t1], less the time the host
    itself stalled inside each, s."""
    times = sorted([c.t for c in log.commands] + log.heartbeats)
    times = [t for t in times if t0 <= t <= t1]
    return np.array([b - a - host_stalls.within(a, b) for a, b in zip(times, times[1:])])


@pytest.mark.hil
def test_keep_alive_holds_through_configure_inactive_active_and_deactivate(
        no_leaks, host_stalls):
    cfg = config(driver__heartbeat_period=0.01)
    with PtyBridge() as bridge:
        rig = Rig(bridge, cfg)
        rig.thread.start()
        try:
            t0 = time.monotonic()
            rig.loop.connect(5.0)  # configure: calibrate, then the thread keeps the line alive
            rig.loop.start()
            time.sleep(0.2)  # configured, not yet active
            assert enable_live_loop(rig.loop)[0]  # activate + enable
            for _ in range(50):
                rig.loop.command(0.5)
                time.sleep(DT)  # a controller's command rate
            t_off = time.monotonic()
            rig.loop.zero()  # deactivate
            time.sleep(0.2)  # deactivated
            t1 = time.monotonic()
        finally:
            rig.loop.close()
            rig.runner.stop_event.set()
            rig.thread.join()
    commands = [c for c in rig.runner.log.commands if t0 <= c.t <= t1]
    assert commands[0].enable is False and rig.runner.log.heartbeats == []
    gaps = host_silences(rig.runner.log, commands[0].t, t1, host_stalls)
    # The promise is 10 ms here; 25 ms of slack for a loaded shared machine (and the host's own
    # stalls taken out) still tells it from the 50 ms keep-alive while connecting and the
    # 200 ms silence while inactive of before.
    assert len(gaps) > 30 and gaps.max() <= 0.01 + 0.025, \
        f'longest silence toward the device {gaps.max() * 1e3:.1f} ms'
    # once the first disabled Command after zero() is on the wire, nothing enables again (one
    # sent just before zero() may arrive after t_off on a loaded host)
    off = next(c.t for c in commands if c.t >= t_off and not c.enable)
    assert not any(c.enable for c in commands if c.t > off)


# --- where the pendulum is: calibration at rest, device restarts, the device clock ----------

@pytest.mark.unit
def test_calibration_waits_for_rest_and_says_what_moves():
    drv = core(driver__calibration_rest_s=0.2)
    for k in range(0, 60):  # the pendulum swings: 1 count every 2 ms
        assert drv.on_feedback(feedback(k, (0, k)), k * DT) is None
    assert not drv.calibrated and enable_live(drv, 60 * DT)[0] is False
    problem = drv.calibration_problem()
    assert 'not at rest' in problem and 'pendulum moved 2 counts' in problem
    for k in range(60, 60 + 110):  # now still for more than 0.2 s
        s = drv.on_feedback(feedback(k, (0, 60)), k * DT)
    assert drv.calibrated and s.position.tolist() == [0.0, pytest.approx(math.pi)]
    assert drv.counters.calibrations == 1


@pytest.mark.unit
def test_a_device_restart_is_detected_and_needs_a_recalibration():
    cfg = config(emulator__counter_offsets=[1000.0, 2000.0])
    emu = cfg.device_emulator()
    drv = cfg.driver_core()
    for k in range(50):
        assert drv.on_feedback(emu.tick(k * DT), k * DT) is not None
    emu.sim.x[0] = 0.7  # the arm was moved while the link was down
    emu.power_cycle()
    fb = emu.tick(50 * DT)
    assert fb.counts == (1000, 2000) and fb.timestamp_us == 0
    assert drv.on_feedback(fb, 0.3) is None
    assert drv.faults == {Fault.DEVICE_RESET} and 'device restarted' in drv.fault_reason
    assert drv.clear_fault(0.3)[0] and enable_live(drv, 0.3)[0] is False
    assert drv.request_calibration()[0]
    s = drv.on_feedback(emu.tick(51 * DT), 0.302)
    assert s is not None and s.position[0] == 0.0, 'the new zero is where the arm is now'


@pytest.mark.unit
def test_a_counter_jump_is_a_device_reset_not_a_motion():
    drv = core()
    drv.on_feedback(feedback(0, (0, 0)), 0.0)
    assert drv.on_feedback(feedback(1, (5000, 0)), DT) is None  # 15 rad in 2 ms
    assert drv.faults == {Fault.DEVICE_RESET} and 'arm counter jumped 5000' in drv.fault_reason


@pytest.mark.unit
def test_clock_map_follows_a_fast_device_clock_through_jitter_and_stalls():
    from rotpend_ros.core.host.clock_map import ClockMap
    rng = np.random.default_rng(4)
    ppm = 200.0
    clock = ClockMap()
    errors, stamps = [], []
    for k in range(5000):  # 10 s at 500 Hz
        device_t = 100.0 + k * DT
        true_host = 7.0 + (device_t - 100.0) / (1 + ppm * 1e-6)  # sampling instant
        delay = 2e-4 + rng.exponential(1e-4) + (0.03 if k % 997 == 500 else 0.0)
        stamp = clock.update(device_t, true_host + delay)
        stamps.append(stamp)
        if k > 1000:
            errors.append(stamp - true_host)
    assert clock.drift_ppm == pytest.approx(-ppm / (1 + ppm * 1e-6), abs=5.0)
    errors = np.array(errors)
    assert np.all(errors > 0.0) and np.all(errors < 3e-4), 'stamp within 0.3 ms above truth'
    assert np.all(np.diff(stamps) > 0)
    assert np.std(np.diff(stamps[1001:])) < 5e-6, 'stamp increments do not carry the jitter'


def _envelope_fit_by_masks(dev, host, bins):
    """The clock map's fit written plainly (a mask per stretch, np.percentile): the reference
    its sliced form must equal."""
    delay = host - dev
    edges = np.linspace(dev.min(), dev.max(), bins + 1)
    which = np.clip(np.searchsorted(edges, dev, side='right') - 1, 0, bins - 1)
    picks = [int(np.flatnonzero(which == b)[np.argmin(delay[which == b])])
             for b in range(bins) if np.any(which == b)]
    slope, intercept = np.polyfit(dev[picks], host[picks], 1)
    residual = host - (intercept + slope * dev)
    return slope, intercept + residual.min(), np.percentile(residual, 99.0) - residual.min()


@pytest.mark.unit
@pytest.mark.parametrize('pairs', [300, 4096, 4097, 9000])  # before, at and past the ring's wrap
def test_clock_map_fit_equals_the_plain_envelope_fit(pairs):
    from rotpend_ros.core.host.clock_map import ClockMap, ENVELOPE_BINS
    rng = np.random.default_rng(pairs)
    clock = ClockMap(refit_every=10**9)  # fitted below, on the whole ring
    for k in range(pairs):
        clock.update(3.0 + k * DT, 50.0 + k * DT * (1 - 80e-6) + rng.exponential(2e-4)
                     + (0.02 if k % 613 == 7 else 0.0))
    clock._fit()
    n = min(pairs, clock.window)
    slope, offset, jitter = _envelope_fit_by_masks(clock._device[:n], clock._host[:n],
                                                   ENVELOPE_BINS)
    assert clock.slope == pytest.approx(slope, rel=1e-12)
    assert clock.offset == pytest.approx(offset, abs=1e-12)
    assert clock.jitter_p99 == pytest.approx(jitter, abs=1e-12)


@pytest.mark.hil
def test_clock_map_over_the_wire_with_an_emulator_200_ppm_fast(no_leaks):
    cfg = config(emulator__clock_ppm=200.0)
    with PtyBridge() as bridge, Rig(bridge, cfg) as rig:
        t0 = time.monotonic()
        assert wait_for(lambda: rig.drv.clock_map.pairs > 3000, 30.0)  # 6 s of samples
        elapsed = time.monotonic() - t0
        report = rig.drv.clock_map.report()
    # The emulator's sample timer runs on its 200 ppm fast clock, against the host's.
    assert report['clock_drift_ppm'] == pytest.approx(-200.0, abs=80.0), (report, elapsed)
    assert rig.drv.report()['clock_drift_ppm'] == report['clock_drift_ppm']
