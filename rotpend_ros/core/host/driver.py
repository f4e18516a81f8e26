"""The hardware driver's logic without ROS: counts to angles, volts to set-points, safety.

:class:`DriverCore` is what driver_node wraps.  It is fed device Feedback messages and
motor_command volts with the host time of their arrival, and it answers with the Command the
device must receive.  It never touches a transport (core/host/driver_loop.py does), so every rule
below is tested with plain calls:

* disarmed at start: the output is off until :meth:`DriverCore.enable` (True);
* any fault forces the output to zero and disarms; faults are latched until
  :meth:`DriverCore.clear_fault`, which also leaves the driver disarmed, so the amplifier drives
  again only after ``clear_fault`` and then ``enable``;
* faults: command watchdog (armed, no accepted motor_command within ``watchdog_timeout``),
  stale encoder (no device Feedback within ``stale_timeout``), arm-angle limit, device-reported
  amplifier fault or over-current, device watchdog while armed, link lost, a Feedback gap in
  which a counter could have moved half its range (the unwrap can no longer be trusted: the
  driver stays uncalibrated, publishes nothing and refuses enable until
  :meth:`DriverCore.request_calibration`), a device that keeps reporting ENABLED for a stale
  timeout after the host disabled it;
* a device that reports ENABLED while the host is disarmed missed the disable: the core asks
  for it to be sent again at once (``resend_disable``) and counts the episode;
* NaN/inf commands are refused (zero output for them, counted, they do not feed the watchdog);
  commands beyond the voltage limit are clamped (counted).

Angles follow the contract: arm 0 at the calibrated zero, pendulums pi hanging (the
calibration at configure, when the pendulum hangs at rest), continuous, rad; velocities by the
same filtered difference as the simulator (core/measure/sensing.py), on the device's sample clock.
"""
from __future__ import annotations

import math
from collections import deque
from dataclasses import dataclass

import numpy as np

from rotpend_ros.core.host.checks import RestCheck, StallCheck
from rotpend_ros.core.host.clock_map import ClockMap, DeviceClock
from rotpend_ros.core.host.faults import DriverCounters, Fault, FAULT_COUNTER
from rotpend_ros.core.host.params import DriverParams
from rotpend_ros.core.model.actuators import Actuator, amplifier_gains, CurrentAmplifier
from rotpend_ros.core.measure.encoder import (count_step, CounterUnwrapper, EncoderChannel,
                                              rest_positions)
from rotpend_ros.core.plants.base import Array
from rotpend_ros.core.measure.sensing import VelocityEstimator
from rotpend_ros.core.wire import Command, Feedback, SeqTracker, Status
from rotpend_ros.core.wire.setpoint import ma_to_amps, SetpointConverter
from rotpend_ros.core.wrapping import wrap_delta


@dataclass
class DriverSample:
    """One joint_states sample as the driver publishes it.

    Attributes
    ----------
    host_t : float
        Host monotonic time at which the device took the sample: its device timestamp mapped
        onto host time (core/host/clock_map.py), s.
    device_t : float
        Device clock at the sampling instant, continuous, s.
    position : array
        Joint angles, rad (contract conventions).
    velocity : array
        Estimated joint rates, rad/s.
    effort : array
        Arm: estimated motor torque, N m; pendulums 0.
    """

    host_t: float
    device_t: float
    position: Array
    velocity: Array
    effort: Array


@dataclass
class Gaps:
    """Longest host-side silences seen, s: between accepted motor_commands while armed,
    and between device Feedbacks (what the watchdog and stale timeouts are compared with)."""

    command: float = 0.0
    feedback: float = 0.0


#: Feedbacks that may still report ENABLED after the host sent a disable: sampled before the
#: device received it (in flight, or queued while the host was late).
DISABLE_GRACE_FRAMES = 3


class DriverCore:
    """Safety state machine and signal conversions of the driver (see module docstring).

    Parameters
    ----------
    params : DriverParams
        Driver settings.
    joint_names : sequence of str
        Plant joints, arm first; one encoder channel each.
    actuator : Actuator
        Amplifier model: set-point conversion and the effort estimate.
    voltage_limit : float
        Largest command magnitude, V; larger commands are clamped.
    counts_per_rev : int
        Encoder counts per revolution after quadrature decoding.
    velocity_cutoff_hz : float
        Cut-off of the velocity estimator, Hz.
    seq_bits : int
        Sequence number width of the transport (16 serial, 8 CAN).
    """

    def __init__(self, params: DriverParams, joint_names: tuple[str, ...], actuator: Actuator,
                 voltage_limit: float, counts_per_rev: int = 2048,
                 velocity_cutoff_hz: float = 50.0, seq_bits: int = 16) -> None:
        self.params = params
        self.joint_names = tuple(joint_names)
        n = len(self.joint_names)
        self.n = n
        self.wire = params.wire(n)
        self.actuator = actuator
        self.voltage_limit = voltage_limit
        self.converter = SetpointConverter.configured(params.setpoint_mode,
                                                      params.supply_voltage,
                                                      amplifier_gains(actuator))
        signs = params.channel_signs(n)
        self.offsets = params.channel_offsets(n)
        self.unwrappers = [CounterUnwrapper(EncoderChannel(counts_per_rev, params.counter_bits,
                                                           sign)) for sign in signs]
        self.velocity = VelocityEstimator(n, velocity_cutoff_hz)
        self.clock = DeviceClock()
        self.seq = SeqTracker(seq_bits)
        self.counters = DriverCounters()
        self.gaps = Gaps()
        self.calibrated = False
        self.armed = False
        self.faults: set[Fault] = set()
        self.fault_reason = ''
        #: each newly latched fault as (kind, reason), for the caller to report and drain
        #: (deque: appends and pops are atomic, so another thread may drain it)
        self.fault_events: deque[tuple[Fault, str]] = deque(maxlen=64)
        self.volts = 0.0
        self.last_command_t: float | None = None
        self.last_feedback_t: float | None = None
        self.armed_t = 0.0
        self.link_up = True
        self.device_status = Status(0)
        self.last_sample: DriverSample | None = None
        self.tx_seq = 0
        # The first Feedback calibrates (the contract: the rig is at rest at start-up); after an
        # untrustworthy gap only an explicit request_calibration does.
        self.calibrate_pending = True
        self.rest = self._new_rest_check()
        # A counter moves less than half its range between two readings within this gap.
        self.counts_per_rad = 1.0 / count_step(counts_per_rev)
        half_range = (1 << (params.counter_bits - 1)) - 1
        self.unwrap_max_gap = half_range / self.counts_per_rad / params.max_joint_speed
        self.clock_map = ClockMap()
        self.last_device_t: float | None = None
        self.sent_enable = False  # ENABLE of the last Command put on the wire
        self.frames_since_disable = 0
        self.lost_disable_since: float | None = None  # host time the episode was noticed
        self.resend_disable = False  # the loop sends a disable Command at once when set
        self.stall = StallCheck(params.stall_command * voltage_limit, params.stall_time,
                                params.stall_counts)

    # --- state ---------------------------------------------------------------------------
    @property
    def driving(self) -> bool:
        """True while the set-point is passed to the amplifier (armed, no fault)."""
        return self.armed and not self.faults

    @property
    def state(self) -> str:
        """'fault', 'armed' or 'disarmed'."""
        return 'fault' if self.faults else ('armed' if self.armed else 'disarmed')

    def fault(self, kind: Fault, reason: str) -> None:
        """Latch a fault: zero output, disarmed until clear_fault and enable."""
        if kind not in self.faults:
            self.faults.add(kind)
            self.counters.faults += 1
            name = FAULT_COUNTER[kind]
            setattr(self.counters, name, getattr(self.counters, name) + 1)
            text = f'{kind.value}: {reason}'
            self.fault_reason = f'{self.fault_reason}; {text}' if self.fault_reason else text
            self.fault_events.append((kind, reason))
        self.armed = False

    def enable(self, on: bool, now: float) -> tuple[bool, str]:
        """Arm (refused while a fault is latched) or disarm; returns (success, message)."""
        if not on:
            self.armed = False
            return True, 'disarmed'
        if self.faults:
            self.counters.enables_refused += 1
            return False, f'fault latched ({self.fault_reason}); call clear_fault first'
        if not self.calibrated:
            self.counters.enables_refused += 1
            if self.calibrate_pending:
                return False, 'not calibrated: no device frame yet'
            return False, 'not calibrated: call calibrate with the rig at rest'
        timeout = self.params.watchdog_timeout
        if self.last_command_t is None or now - self.last_command_t > timeout:
            # Armed without a live commander, the command watchdog would trip a period later.
            self.counters.enables_refused += 1
            return False, (f'no motor_command in the last {timeout * 1e3:g} ms (the command '
                           'watchdog): start the commander (controller_node) first')
        self.armed = True
        self.armed_t = now
        self.counters.enables += 1
        return True, 'armed'

    def clear_fault(self, now: float) -> tuple[bool, str]:
        """Clear latched faults; the driver stays disarmed. Refused while the link is down."""
        if not self.link_up:
            return False, 'link still down'
        had = self.fault_reason or 'no fault'
        self.faults.clear()
        self.fault_reason = ''
        self.armed = False
        self.counters.clears += 1
        if self.last_feedback_t is not None:
            # The stale check restarts from now; it faults again if frames still do not come.
            self.last_feedback_t = max(self.last_feedback_t, now)
        return True, f'cleared: {had}; disarmed (call enable)'

    def request_calibration(self) -> tuple[bool, str]:
        """Recalibrate on the next Feedback (arm 0, pendulums hanging); refused while armed."""
        if self.armed:
            return False, 'armed: disable first'
        self.calibrate_pending = True
        self.calibrated = False
        self.rest = self._new_rest_check()
        return True, (f'calibrating once the rig has been at rest for '
                      f'{self.params.calibration_rest_s} s: arm at its zero, pendulums hanging')

    def calibration_problem(self) -> str:
        """Why calibration has not happened yet ('' if calibrated)."""
        if self.calibrated:
            return ''
        if not self.calibrate_pending:
            return 'not calibrated: call calibrate with the rig at rest'
        if self.counters.feedback_received == 0:
            return 'no device frame yet'
        if self.rest.reason:
            return (f'rig not at rest ({self.rest.reason}); calibration needs '
                    f'{self.params.calibration_rest_s} s without motion, pendulums hanging')
        return 'waiting for the rest window'

    def _new_rest_check(self) -> RestCheck:
        p = self.params
        return RestCheck(self.joint_names, p.counter_bits, p.calibration_rest_s,
                         p.calibration_rest_counts)

    # --- inputs ----------------------------------------------------------------------------
    def calibrate(self, fb: Feedback, now: float, device_t: float) -> None:
        """Map this Feedback's counts to arm 0 and pendulums pi (plus the offsets)."""
        rest = rest_positions(len(self.unwrappers))
        for i, (unwrapper, raw) in enumerate(zip(self.unwrappers, fb.counts)):
            unwrapper.calibrate(raw, rest[i] + self.offsets[i])
        self.velocity.reset(np.array([u.angle for u in self.unwrappers]), device_t)
        self.calibrated = True
        self.calibrate_pending = False
        self.counters.calibrations += 1

    def on_feedback(self, fb: Feedback, now: float) -> DriverSample | None:
        """Take a device sample received at host time ``now`` (s); None if not publishable."""
        if len(fb.counts) != self.n:
            return None
        if not self.seq.update(fb.seq).fresh:
            self.counters.feedback_stale_seq += 1
            return None
        self.counters.feedback_received += 1
        host_gap = 0.0 if self.last_feedback_t is None else now - self.last_feedback_t
        self.gaps.feedback = max(self.gaps.feedback, host_gap)
        self.last_feedback_t = now
        device_t = self.clock.update(fb.timestamp_us)
        device_gap = None if self.last_device_t is None else device_t - self.last_device_t
        self.last_device_t = device_t
        self._check_device(fb.status, now)
        if self.calibrate_pending:
            if not self.rest.update(fb.counts, device_t):
                self.counters.samples_uncalibrated += 1
                return None
            self.calibrate(fb, now, device_t)
            return self._sample(fb, now, device_t)
        if not self.calibrated:
            self.counters.samples_uncalibrated += 1
            return None
        problem = self._continuity_problem(fb, max(host_gap, device_gap or 0.0), device_gap)
        if problem is not None:
            kind, reason = problem
            self.calibrated = False
            if kind is Fault.DEVICE_RESET:
                self.clock_map.reset()
            self.fault(kind, f'{reason}; call calibrate with the rig at rest')
            return None
        for unwrapper, raw in zip(self.unwrappers, fb.counts):
            unwrapper.update(raw)
        sample = self._sample(fb, now, device_t)
        if abs(sample.position[0]) > self.params.arm_limit:
            self.fault(Fault.ARM_LIMIT, f'arm at {sample.position[0]:.3f} rad beyond '
                                        f'{self.params.arm_limit} rad')
        stalled = self.stall.update(self.volts if self.driving else 0.0,
                                    self.unwrappers[0].count, device_t)
        if stalled:
            self.fault(Fault.ARM_STALL, stalled)
        return sample

    def _continuity_problem(self, fb: Feedback, gap: float, device_gap: float | None
                            ) -> tuple[Fault, str] | None:
        """Why this Feedback cannot continue the unwrapped angles (None if it can): the
        device restarted (its clock went back, or a counter jumped farther than any joint can
        turn in the gap), or the gap was long enough for a counter to move half its range."""
        if device_gap is not None and device_gap < 0.0:
            return Fault.DEVICE_RESET, (f'device clock went back {-device_gap:.3f} s: the '
                                        f'device restarted, its counters may have reset')
        if gap > self.unwrap_max_gap:
            return Fault.UNWRAP_LOST, (f'{gap:.3f} s without a device frame: a counter may have '
                                       f'moved half its range (more than '
                                       f'{self.unwrap_max_gap:.3f} s at '
                                       f'{self.params.max_joint_speed} rad/s)')
        limit = self.params.max_joint_speed * max(gap, 1e-3) * self.counts_per_rad + 2.0
        for name, unwrapper, raw in zip(self.joint_names, self.unwrappers, fb.counts):
            step = wrap_delta(raw, unwrapper.count, self.params.counter_bits)
            if abs(step) > limit:
                return Fault.DEVICE_RESET, (f'{name} counter jumped {step} counts in '
                                            f'{gap:.4f} s (at most {limit:.0f} plausible): '
                                            f'counters reset or glitched')
        return None

    def on_command(self, volts: float, now: float) -> float:
        """Take a motor_command (V) received at ``now``; returns the accepted volts."""
        self.counters.commands_received += 1
        if not math.isfinite(volts):
            self.counters.commands_rejected += 1
            self.volts = 0.0
            return 0.0
        if self.armed and self.last_command_t is not None:
            self.gaps.command = max(self.gaps.command, now - self.last_command_t)
        clamped = max(-self.voltage_limit, min(self.voltage_limit, volts))
        if clamped != volts:
            self.counters.commands_clamped += 1
        self.volts = clamped
        self.last_command_t = now
        return clamped

    def on_link_lost(self, reason: str) -> None:
        """The transport failed: fault with zero output until clear_fault."""
        self.link_up = False
        self.fault(Fault.LINK_LOST, reason)

    def on_link_restored(self, now: float) -> None:
        """The transport is open again (the fault stays latched)."""
        self.link_up = True
        self.last_feedback_t = now

    def check(self, now: float) -> None:
        """Time-based checks at host time ``now`` (s): command watchdog, stale encoder."""
        p = self.params
        if self.calibrated and self.link_up and self.last_feedback_t is not None \
                and now - self.last_feedback_t > p.stale_timeout:
            self.fault(Fault.STALE_ENCODER, f'no device frame for '
                                            f'{now - self.last_feedback_t:.3f} s')
        if self.armed:
            last = max(self.armed_t, self.last_command_t or -math.inf)
            if now - last > p.watchdog_timeout:
                self.fault(Fault.COMMAND_WATCHDOG, f'no motor_command for {now - last:.3f} s')

    def next_expiry(self) -> float:
        """Host time (s) at which :meth:`check` would next fault if nothing arrives (inf if
        none), so the I/O thread can wake exactly then."""
        p = self.params
        times = [math.inf]
        if self.calibrated and self.link_up and self.last_feedback_t is not None \
                and Fault.STALE_ENCODER not in self.faults:
            times.append(self.last_feedback_t + p.stale_timeout)
        if self.armed:
            times.append(max(self.armed_t, self.last_command_t or -math.inf)
                         + p.watchdog_timeout)
        return min(times)

    # --- outputs ---------------------------------------------------------------------------
    @property
    def setpoint(self) -> int:
        """Set-point on the wire now: zero unless driving."""
        return self.converter.to_setpoint(self.volts) if self.driving else 0

    def next_command(self) -> Command:
        """The Command to send now (a new sequence number each call)."""
        self.tx_seq = (self.tx_seq + 1) & 0xFFFF
        self.counters.commands_sent += 1
        enable = self.driving
        if not enable and self.sent_enable:
            self.frames_since_disable = 0  # a new disable: the grace for frames in flight
        self.sent_enable = enable
        self.resend_disable = False
        return Command(self.tx_seq, enable, self.setpoint, self.converter.mode)

    def report(self) -> dict[str, object]:
        """Everything diagnostics shows: state, faults, counters, last sample."""
        out: dict[str, object] = {
            'state': self.state, 'fault_reason': self.fault_reason, 'armed': self.armed,
            'calibrated': self.calibrated, 'link_up': self.link_up,
            'device_status': int(self.device_status), 'command_v': self.volts,
            'setpoint': self.setpoint, 'setpoint_mode': self.converter.mode.name.lower(),
            **self.counters.as_dict(), **{f'seq_{k}': v for k, v in self.seq.as_dict().items()},
            'max_count_step': max(u.max_step for u in self.unwrappers),
            'command_gap_max_s': self.gaps.command, 'feedback_gap_max_s': self.gaps.feedback,
            'unwrap_max_gap_s': self.unwrap_max_gap,
            'calibration': self.calibration_problem() or 'calibrated',
            'rest_restarts': self.rest.restarts, **self.clock_map.report()}
        if self.last_sample is not None:
            for name, pos in zip(self.joint_names, self.last_sample.position):
                out[f'{name}_rad'] = float(pos)
        return out

    # --- helpers -----------------------------------------------------------------------------
    def _check_device(self, status: Status, now: float) -> None:
        self.device_status = status
        if status & (Status.AMP_FAULT | Status.OVER_CURRENT):
            self.fault(Fault.DEVICE_FAULT, f'device reports {status!r}')
        if status & Status.WATCHDOG and self.armed:
            self.fault(Fault.DEVICE_WATCHDOG, 'device watchdog tripped while armed')
        self._watch_disable(bool(status & Status.ENABLED), now)

    def _watch_disable(self, device_enabled: bool, now: float) -> None:
        """A device that reports ENABLED after the host's disable missed it (a corrupted
        frame is enough): ask the loop to send it again at once, count the episode, and fault
        if the device keeps driving for a stale timeout."""
        self.frames_since_disable += 1
        if self.sent_enable or not device_enabled:
            self.lost_disable_since = None
            return
        if self.frames_since_disable <= DISABLE_GRACE_FRAMES:
            return
        self.resend_disable = True
        self.counters.disable_resends += 1
        if self.lost_disable_since is None:
            self.lost_disable_since = now
            self.counters.lost_disables += 1
        elif now - self.lost_disable_since > self.params.stale_timeout:
            late = now - self.lost_disable_since
            self.fault(Fault.DEVICE_FAULT, f'device still reports ENABLED {late:.3f} s after '
                                           f'the host disabled it')

    def _sample(self, fb: Feedback, now: float, device_t: float) -> DriverSample:
        position = np.array([u.angle for u in self.unwrappers])
        velocity = self.velocity.update(position, device_t).copy()
        effort = np.zeros(self.n)
        effort[0] = self._arm_torque(fb, float(velocity[0]))
        sampled_at = self.clock_map.update(device_t, now)
        sample = DriverSample(sampled_at, device_t, position, velocity, effort)
        self.last_sample = sample
        return sample

    def _arm_torque(self, fb: Feedback, arm_rate: float) -> float:
        """Measured current times k_t where the device measures it, else the model's torque
        for the set-point being driven."""
        if fb.current_ma is not None and isinstance(self.actuator, CurrentAmplifier):
            return self.actuator.params.k_t * ma_to_amps(fb.current_ma)
        volts = self.converter.to_volts(self.setpoint) if fb.status & Status.ENABLED else 0.0
        return self.actuator.torque(volts, arm_rate)
