"""Wire protocol between a pendulum rig's device (firmware) and the host driver, version 1.

All multi-byte integers are little-endian. ``uN`` is unsigned, ``iN`` two's-complement signed.
Configuration both ends must agree on (:class:`WireConfig`): ``N`` = number of encoder channels
(2: arm, pendulum; 3: arm, pendulum1, pendulum2) and ``W`` = counter width in bits (8..32).
Counter values are packed into ``B = ceil(W / 8)`` bytes each.

Messages
--------
**Feedback** (device to host), exactly one per sample, sent right after sampling:

==============  =====  ==========================================================================
field           type   meaning
==============  =====  ==========================================================================
seq             u16    sample number, +1 per sample, wraps (CAN carries only its low 8 bits)
status          u8     bit 0 ENABLED: output stage armed and driving the set-point;
                       bit 1 AMP_FAULT: amplifier reports a fault;
                       bit 2 OVER_CURRENT: current limit tripped;
                       bit 3 WATCHDOG: device watchdog tripped (no Command or Heartbeat within
                       its timeout), output forced to zero;
                       bit 4 CURRENT_VALID: ``current_ma`` holds a measurement (else it is 0);
                       bits 5-7 reserved, 0 (a frame with any of them set is refused)
current_ma      i16    measured motor current, mA; positive drives the arm counter-clockwise
timestamp_us    u32    device clock at the sampling instant, microseconds, wraps at 2**32
counts[N]       B      raw counter register of each channel, B bytes, modulo 2**W, unsigned;
                       a value >= 2**W is refused. The host unwraps (core/measure/encoder.py)
==============  =====  ==========================================================================

**Command** (host to device): ``seq`` u16 (+1 per command, wraps), ``flags`` u8 (bit 0 ENABLE:
1 = drive the set-point, 0 = output off; bit 1 MODE: 0 = current, 1 = PWM duty; bits 2-7
reserved, 0), ``setpoint`` i16: MODE 0 motor current in mA; MODE 1 duty in Q15 full scale,
duty = setpoint / 32767, so -32767..32767 is -100 %..+100 % (-32768 is refused).

**Heartbeat** (host to device): ``seq`` only: liveness without a set-point. Command and
Heartbeat share the host's one seq counter. The device resets its watchdog on every valid
Command or Heartbeat; a Heartbeat never changes the enable state or the set-point.

Safety rules (unchanged wire format, so still version 1; the host side is
core/host/driver_loop.py, the device side core/device/emulator.py):

- Device: output off at power-up; Feedback streamed unasked from power-up, one per sample; on a
  watchdog trip (no valid Command or Heartbeat within its timeout, 100 ms recommended) zero the
  output and report WATCHDOG until the next valid host message; drive only while the latest
  valid Command had ENABLE set and the watchdog has not tripped since; a Command with ENABLE
  clear zeroes the output at once; ENABLED in Feedback reports exactly that the output stage is
  driving the set-point.
- Host: from the moment the link opens (configure) until it closes (cleanup), in every
  lifecycle state, the host sends a Command at least every ``driver.heartbeat_period`` (20 ms)
  repeating its current state: ENABLE clear with a zero set-point while disarmed or faulted,
  never bare Heartbeats. So a device that missed a disable (one corrupted byte loses the frame)
  hears it again within one keep-alive period. The host also watches ENABLED: a device that
  still reports it more than 3 Feedbacks after the disable was sent missed it; the host sends
  the disable again at once (counted: ``lost_disables``, ``disable_resends``) and latches a
  device fault if ENABLED persists for ``driver.stale_timeout``.
- Host: between two Feedbacks a counter must move less than half its range (2**(W-1) counts).
  After a gap (host arrival or device clock) longer than that at ``driver.max_joint_speed``,
  the unwrapped angles cannot be trusted: the host faults (``unwrap_lost``), publishes nothing
  and refuses enable until an explicit recalibration (driver_node service ``~/calibrate``).

Serial framing
--------------
::

    offset  size  field
    0       2     sync 0xA5 0x5A
    2       1     version = 1
    3       1     type: 0x01 Feedback, 0x02 Command, 0x03 Heartbeat
    4       1     L = payload length in bytes, 0..48
    5       2     seq u16
    7       L     payload
    7+L     2     CRC-16/CCITT-FALSE of bytes 2 .. 6+L (version through payload), u16

CRC-16/CCITT-FALSE: polynomial 0x1021, initial value 0xFFFF, not reflected, no final XOR
(check value of b'123456789' is 0x29B1). Payloads: Feedback ``status u8 | current_ma i16 |
timestamp_us u32 | counts N x B`` (L = 7 + N * B); Command ``flags u8 | setpoint i16`` (L = 3);
Heartbeat empty (L = 0). The receiver hunts for sync; a header with L > 48 or a CRC mismatch
makes it skip one byte and hunt again, so it resynchronises after any garbage. While a frame
is incomplete, a complete frame with a good CRC starting inside its span means it was cut
short: it is dropped and decoding goes on there. A frame with a good CRC but an unknown
version or type, or the wrong L for its type, is skipped whole.
At 1 kHz a 2-channel 16-bit Feedback (20 bytes) needs at least 230400 baud; USB CDC ports
ignore the baud rate.

CAN encoding
------------
Classic CAN, 11-bit identifiers from :class:`CanIds`, data 0..8 bytes, ``seq`` is u8 (the low
8 bits). Extended-identifier, remote, error and FD frames are refused, as is a frame whose DLC
does not match its identifier's layout.

=============  ===========  ======================================================================
identifier     DLC          data
=============  ===========  ======================================================================
feedback       8            seq u8 | status u8 | current_ma i16 | timestamp_us u32
feedback_ext   2 + k * B    seq u8 | first u8 | counts[first .. first + k - 1], B bytes each
command        4            seq u8 | flags u8 | setpoint i16
heartbeat      1            seq u8
=============  ===========  ======================================================================

A Feedback sample is one ``feedback`` frame plus ``ceil(N / P)`` ``feedback_ext`` frames, where
``P = floor(6 / B)`` counters fit in one frame: ``first`` = 0, P, 2P, ... and ``k = min(P, N -
first)``. So W <= 16 gives 2 frames per sample, W <= 24 gives 2 (N = 2) or 3 (N = 3), W <= 32
gives 3 or 4. All frames of one sample carry the same ``seq``, may arrive in any order, and are
sent before any frame of the next sample; the host emits the sample once all its frames arrived
and drops (and counts) a sample left incomplete when a frame of another sample arrives.
A 2-frame sample is about 230 bits on the bus: 23 % load at 1 kHz and 1 Mbit/s.

Golden frames (hex, as on the wire; the same bytes are asserted in test/test_wire.py
``test_golden_serial_frames`` / ``test_golden_can_frames`` and by the firmware's host tests):

- Feedback seq 0x1234, status ENABLED | OVER_CURRENT, current_ma -2, timestamp_us 0x0A0B0C0D,
  counts (0x0102, 0xFFFF), N = 2, W = 16. Serial:
  ``a5 5a 01 01 0b 34 12 15 fe ff 0d 0c 0b 0a 02 01 ff ff ca 11``; CAN: id 0x101
  ``34 15 fe ff 0d 0c 0b 0a``, id 0x102 ``34 00 02 01 ff ff``.
- Command seq 0x0102, ENABLE, current mode, set-point -1000 mA. Serial:
  ``a5 5a 01 02 03 02 01 01 18 fc a0 79``; CAN: id 0x201 ``02 01 18 fc``.
- Command seq 5, ENABLE clear, duty mode, set-point 32767. Serial:
  ``a5 5a 01 02 03 05 00 02 ff 7f 5e 19``.
- Heartbeat seq 0xBEEF. Serial: ``a5 5a 01 03 00 ef be 18 66``; CAN: id 0x202 ``ef``.

The CRC goes on the wire low byte first (``ca 11`` is CRC 0x11CA), like every other field.

For firmware authors: what each end relies on
---------------------------------------------
- Sequence numbers: the device numbers Feedbacks from 0 at power-up, +1 per sample. The host
  numbers Commands and Heartbeats with one shared counter, the first message after opening
  the link being 1; the device need not check host numbers (ours does not).
- Timing: the device samples on its own timer at the configured rate (500 Hz default) and
  streams one Feedback per sample, unasked, from power-up. Its watchdog timeout: 100 ms
  (``emulator.watchdog_timeout``); the host keeps alive every 20 ms
  (``driver.heartbeat_period``), so a healthy link never trips it. A set-point acts from the
  device's next sample instant after it arrives (the timing model: a command computed from
  sample k acts from k + 1), which is what device_emulator does.
- Calibration: the host calibrates once no counter has changed by more than 1 count for
  0.25 s (``driver.calibration_rest_s``): arm 0, pendulums pi (hanging). Counter values at
  power-up are arbitrary.
- Counters: "2048 counts" means 2048 counter increments per revolution after 4x quadrature
  decoding (a 512-line encoder). Positive rotation is counter-clockwise seen from above for the
  arm and, for a pendulum, the direction that tilts its top toward positive arm motion; the
  counter should count up for positive rotation (``driver.signs`` flips a channel that counts
  down). Between two Feedbacks a counter must move less than half its range, 2**(W-1) - 1
  counts; the host checks that the gap allows it at ``driver.max_joint_speed`` (50 rad/s)
  and that no counter jumped farther than that speed allows, else it faults and needs a
  recalibration.
- How the host reacts to each status bit: AMP_FAULT or OVER_CURRENT -> device fault (zero
  output, latched until clear_fault); WATCHDOG while the host is armed -> device watchdog
  fault; ENABLED while the host is disarmed for more than 3 Feedbacks -> the disable is sent
  again at once (and a device fault if ENABLED persists for ``driver.stale_timeout``);
  CURRENT_VALID -> ``current_ma`` times ``actuator.k_t`` is the arm effort on joint_states
  (otherwise the model's torque for the set-point). ``timestamp_us`` gives the velocities'
  time base and, mapped onto host time (core/host/clock_map.py), the joint_states stamps.
- Set-points: the host clamps the command to ``actuator.voltage_limit`` first, then converts
  (current mode: mA = round(k_a V * 1000), clamped to ``actuator.current_limit``; duty mode:
  round(V / ``driver.supply_voltage`` * 32767), clamped to +-32767), round half to even. A
  device may refuse a set-point beyond its own full scale (output unchanged) or clamp it and
  report OVER_CURRENT.
- A frame with a good CRC found inside the span of an earlier frame and ending before it means
  the earlier frame was cut short: the earlier one is dropped (``truncated``) whatever its own
  CRC, and decoding goes on at the inner frame. Decoding is therefore the same however the
  bytes are split into reads (tested), and a decoder that takes one byte at a time (firmware)
  agrees with the host's counters.
- CAN identifiers (11-bit): feedback 0x101, feedback_ext 0x102, command 0x201, heartbeat 0x202
  (``driver.can_id_*``).
- Every driver key a rig builder sets, with its default, unit and range: the schema listing
  (``ros2 run rotpend_ros params --config RIG.yaml``, and the README's parameter table).

Module layout: ``messages`` (dataclasses, configuration, counters), ``payload`` (byte layouts
shared by both encodings), ``serial_codec``, ``can_codec``, ``seq``; all re-exported here.
"""
from rotpend_ros.core.wire.can_codec import CAN_SEQ_BITS, CanFrame, CanFrameDecoder, encode_can
from rotpend_ros.core.wire.messages import (
    CanIds, Command, DecodeStats, DUTY_FULL_SCALE, Feedback, Heartbeat, Message,
    PROTOCOL_VERSION, SetpointMode, Status, WireConfig)
from rotpend_ros.core.wire.seq import seq_delta, SeqTracker, SeqVerdict
from rotpend_ros.core.wire.serial_codec import (
    crc16_ccitt_false, encode_serial, MAX_PAYLOAD, SERIAL_OVERHEAD, SERIAL_SEQ_BITS,
    SerialFrameDecoder, SYNC, TYPE_COMMAND, TYPE_FEEDBACK, TYPE_HEARTBEAT)

__all__ = [
    'CAN_SEQ_BITS', 'CanFrame', 'CanFrameDecoder', 'CanIds', 'Command', 'DUTY_FULL_SCALE',
    'DecodeStats', 'Feedback', 'Heartbeat', 'MAX_PAYLOAD', 'Message', 'PROTOCOL_VERSION',
    'SERIAL_OVERHEAD', 'SERIAL_SEQ_BITS', 'SYNC', 'SeqTracker', 'SeqVerdict', 'SerialFrameDecoder',
    'SetpointMode', 'Status', 'TYPE_COMMAND', 'TYPE_FEEDBACK', 'TYPE_HEARTBEAT', 'WireConfig',
    'crc16_ccitt_false', 'encode_can', 'encode_serial', 'seq_delta',
]
