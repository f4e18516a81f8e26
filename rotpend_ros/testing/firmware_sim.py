"""Firmware in the loop: the reference firmware's .elf under simavr, in simulated time.

:func:`build` compiles the firmware (``make -C firmware``, the .elf that would be flashed) and
the harness firmware/sim/rp_fil.c (against libsimavr). :class:`FirmwareSim` runs the harness as
a child process and talks to it over a pipe: bytes into the MCU's UART, encoder counts onto
its interrupt pins (the harness spreads the quadrature steps over the interval), the fault
input, and back the UART bytes, pin changes and PWM compare values with simulated times.
:class:`FirmwareRig` closes the loop in simulated time: the plant (core/model/rig.py) is driven by
the firmware's PWM output read back as the amplifier input, its angles become encoder counts, and
a host made of the driver's core (DriverCore: calibration at rest, safety rules)
and the controller core answers each Feedback on the UART like driver_node does.

Used by test/test_firmware_sim.py; ``python -m rotpend_ros.testing.firmware_sim`` prints the
timing budget at 500 Hz and 1 kHz; with ``--serve PORT --config CFG`` it is the simulated rig
behind a serial port for a driver_node (``make demo VIA=firmware``).
"""
from __future__ import annotations

import argparse
import json
import math
import shutil
import signal
import subprocess
import sys
import tempfile
import time
from dataclasses import dataclass, field
from pathlib import Path
from typing import Callable

import numpy as np

from rotpend_ros.core.config import RigConfig
from rotpend_ros.core.measure.encoder import EncoderChannel
from rotpend_ros.core.schema import ConfigError
from rotpend_ros.ros.paths import SOURCE_ROOT
from rotpend_ros.core.wire import (
    Command, encode_serial, Feedback, Heartbeat, SerialFrameDecoder, SetpointMode, Status,
    WireConfig)

FIRMWARE_DIR = SOURCE_ROOT / 'firmware'
F_CPU = 16_000_000
PWM_HZ = 20_000
BYTE_NS = 10_000  # one byte on the wire at 1 Mbaud, 8N1
DEFAULTS = {'CHANNELS': 2, 'COUNTER_BITS': 16, 'SAMPLE_HZ': 500, 'WATCHDOG_MS': 100,
            'SETPOINT_MODE': 0, 'CURRENT_FULL_SCALE_MA': 10000}


class FirmwareSimError(RuntimeError):
    """The toolchain, the build or the simulated MCU failed."""


@dataclass(frozen=True)
class FirmwareBuild:
    """A built firmware and harness, with the configuration the firmware was built for."""

    elf: Path
    harness: Path
    defines: dict[str, int]

    @property
    def n_channels(self) -> int:
        return self.defines['CHANNELS']

    @property
    def wire(self) -> WireConfig:
        return WireConfig(self.defines['CHANNELS'], self.defines['COUNTER_BITS'])

    @property
    def sample_period_s(self) -> float:
        return 1.0 / self.defines['SAMPLE_HZ']


def _run(cmd: list[str]) -> None:
    result = subprocess.run(cmd, capture_output=True, text=True, check=False)
    if result.returncode != 0:
        raise FirmwareSimError(f'{" ".join(cmd)} failed:\n{result.stdout}{result.stderr}')


def build(out_dir: Path, **defines: int) -> FirmwareBuild:
    """Build the firmware (defines as ``make -C firmware`` takes them) and the harness."""
    if not (FIRMWARE_DIR / 'Makefile').exists():
        raise FirmwareSimError(f'firmware sources not found in {FIRMWARE_DIR}: the firmware '
                               'is not installed by colcon, run from the source checkout')
    for tool in ('avr-gcc', 'gcc', 'make'):
        if shutil.which(tool) is None:
            raise FirmwareSimError(f'{tool} not found: run `make firmware-deps`')
    unknown = set(defines) - set(DEFAULTS)
    if unknown:
        raise FirmwareSimError(f'unknown firmware settings {sorted(unknown)}; '
                               f'known: {sorted(DEFAULTS)}')
    config = {**DEFAULTS, **defines}
    out_dir.mkdir(parents=True, exist_ok=True)
    name = 'fw_' + '_'.join(f'{v}' for v in config.values())
    _run(['make', '-s', '-C', str(FIRMWARE_DIR), f'BUILD={out_dir}', f'NAME={name}',
          *(f'{k}={v}' for k, v in config.items())])
    harness = out_dir / 'rp_fil'
    source = FIRMWARE_DIR / 'sim' / 'rp_fil.c'
    if not harness.exists() or harness.stat().st_mtime < source.stat().st_mtime:
        _run(['gcc', '-std=gnu99', '-O2', '-Wall', '-Wextra', '-Werror', '-o', str(harness),
              str(source), '-lsimavr'])
    return FirmwareBuild(out_dir / f'{name}.elf', harness, config)


def _symbols_text(elf: Path) -> str:
    """``avr-nm -S`` of the firmware (FirmwareSimError naming the file if it fails)."""
    result = subprocess.run(['avr-nm', '-S', str(elf)], capture_output=True, text=True,
                            check=False)
    if result.returncode != 0:
        raise FirmwareSimError(f'cannot read the symbols of {elf}: {result.stderr.strip()}')
    return result.stdout


def isr_ranges(elf: Path) -> list[tuple[int, int]]:
    """Flash byte ranges of the interrupt vector table and of every interrupt handler."""
    out = _symbols_text(elf)
    ranges = {(0, 57 * 4)}  # the vector table's jmp instructions (57 vectors)
    for line in out.splitlines():
        parts = line.split()
        if len(parts) == 4 and parts[3].startswith('__vector_'):
            start, size = int(parts[0], 16), int(parts[1], 16)
            ranges.add((start, start + size))
    return sorted(ranges)


def ram_symbols(elf: Path) -> dict[str, tuple[int, int]]:
    """Data-space address and size of every RAM variable with a size."""
    out = _symbols_text(elf)
    symbols = {}
    for line in out.splitlines():
        parts = line.split()
        if len(parts) == 4 and parts[2] in 'bBdD':
            symbols[parts[3]] = (int(parts[0], 16) - 0x800000, int(parts[1], 16))
    return symbols


# The counters inside the firmware's g_dev, in the order of rp_decode_stats and
# rp_device_counters (u32 each); their offsets are in the firmware's g_layout.
DECODE_STATS = ('bytes_in', 'bytes_accepted', 'bytes_discarded', 'frames_in', 'frames_ok',
                'messages', 'sync_errors', 'crc_errors', 'length_errors', 'version_errors',
                'unknown_type', 'payload_errors', 'truncated')
DEVICE_COUNTERS = ('commands', 'heartbeats', 'refused_commands', 'mode_errors',
                   'watchdog_trips', 'samples', 'feedback_received')


@dataclass
class Report:
    """What the simulated MCU did during one :meth:`FirmwareSim.run` (times in ns)."""

    t_ns: int
    cycles: int
    isr_cycles: int
    uart: list[tuple[int, int, bytes]] = field(default_factory=list)
    pins: list[tuple[int, str, int]] = field(default_factory=list)
    ocr: list[tuple[int, int]] = field(default_factory=list)


class FirmwareSim:
    """The harness process: one simulated ATmega2560 running ``fw.elf``.

    Parameters
    ----------
    fw : FirmwareBuild
        Firmware and harness.
    count_isr : bool
        Account the cycles spent in interrupt handlers (ISR load).
    """

    def __init__(self, fw: FirmwareBuild, count_isr: bool = True) -> None:
        self.fw = fw
        self._stderr = tempfile.TemporaryFile()  # a file: a chatty simavr cannot block
        self.proc = subprocess.Popen([str(fw.harness), str(fw.elf), str(fw.n_channels)],
                                     stdin=subprocess.PIPE, stdout=subprocess.PIPE,
                                     stderr=self._stderr, text=True, bufsize=1)
        self.t_ns = 0
        self.symbols = ram_symbols(fw.elf)
        if count_isr:
            for lo, hi in isr_ranges(fw.elf):
                self._send(f'isr {lo} {hi}')

    def __enter__(self) -> FirmwareSim:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()

    def close(self) -> None:
        """Stop the harness."""
        if self.proc.poll() is None:
            try:
                self._send('quit')
            except FirmwareSimError:
                pass
            try:
                self.proc.wait(timeout=5)
            except subprocess.TimeoutExpired:
                self.proc.kill()
                self.proc.wait()
        for stream in (self.proc.stdin, self.proc.stdout):
            if stream is not None:
                stream.close()
        self._stderr.close()

    def _exited(self) -> FirmwareSimError:
        """The error for a harness that exited, with what it said."""
        self.proc.wait()
        self._stderr.seek(0)
        said = self._stderr.read().decode(errors='replace').strip()[-2000:]
        return FirmwareSimError(f'the harness exited ({self.proc.returncode}): {said}')

    def _send(self, line: str) -> None:
        assert self.proc.stdin is not None
        try:
            self.proc.stdin.write(line + '\n')
            self.proc.stdin.flush()
        except BrokenPipeError as exc:
            raise self._exited() from exc

    def tx(self, data: bytes) -> None:
        """Bytes from the host into the MCU's UART (delivered at the line rate)."""
        if data:
            self._send(f'tx {data.hex()}')

    def encoders(self, counts: list[int]) -> None:
        """Encoder counts (signed, 0 at power-up) to reach by the end of the next run."""
        self._send('enc ' + ' '.join(str(int(c)) for c in counts))

    def fault(self, active: bool) -> None:
        """The amplifier fault input."""
        self._send(f'fault {int(active)}')

    def peek(self, name: str, offset: int = 0, size: int | None = None) -> int:
        """A RAM variable (or ``size`` bytes of it from ``offset``) as unsigned little-endian."""
        addr, full = self.symbols[name]
        self._send(f'peek {addr + offset} {full - offset if size is None else size}')
        assert self.proc.stdout is not None
        for line in self.proc.stdout:
            if line.startswith('m '):
                return int.from_bytes(bytes.fromhex(line[2:].strip()), 'little')
        raise self._exited()

    def device_counters(self) -> dict[str, int]:
        """The firmware's own counters: its decoder's, its device's and the board's."""
        stats_at, counters_at = self.peek('g_layout', 0, 1), self.peek('g_layout', 1, 1)
        out = {name: self.peek('g_dev', stats_at + 4 * i, 4)
               for i, name in enumerate(DECODE_STATS)}
        out.update({name: self.peek('g_dev', counters_at + 4 * i, 4)
                    for i, name in enumerate(DEVICE_COUNTERS)})
        for name in ('g_rx_overflows', 'g_tx_overflows', 'g_overruns', 'g_quad_errors'):
            out[name[2:]] = self.peek(name)
        return out

    def run(self, us: int) -> Report:
        """Simulate ``us`` microseconds; what happened meanwhile."""
        self._send(f'run {int(us)}')
        report = Report(0, 0, 0)
        assert self.proc.stdout is not None
        for line in self.proc.stdout:
            parts = line.split()
            if not parts:
                continue
            kind = parts[0]
            if kind == 'u':
                report.uart.append((int(parts[1]), int(parts[2]), bytes.fromhex(parts[3])))
            elif kind == 'p':
                report.pins.append((int(parts[1]), parts[2], int(parts[3])))
            elif kind == 'o':
                report.ocr.append((int(parts[1]), int(parts[2])))
            elif kind == '.':
                report.t_ns, report.cycles, report.isr_cycles = map(int, parts[1:4])
                self.t_ns = report.t_ns
                return report
            elif kind == 'crash':
                raise FirmwareSimError(f'the simulated MCU stopped: {line.strip()}')
        raise self._exited()


class AmplifierInput:
    """The amplifier's view of the firmware's outputs (README: set-point scaling).

    Parameters
    ----------
    fw : FirmwareBuild
        Its set-point mode and current full scale.
    """

    def __init__(self, fw: FirmwareBuild) -> None:
        self.mode = SetpointMode(fw.defines['SETPOINT_MODE'])
        self.full_scale = fw.defines['CURRENT_FULL_SCALE_MA']
        self.steps = F_CPU // PWM_HZ
        self.ocr = self.steps // 2 if self.mode is SetpointMode.CURRENT_MA else 0
        self.pins = {'dir': 0, 'en': 0, 'probe': 0}

    def update(self, report: Report) -> None:
        """Take the pin and compare-value changes of a run (the last of each wins)."""
        for _, value in report.ocr:
            self.ocr = value
        for _, name, value in sorted(report.pins):
            self.pins[name] = value

    @property
    def enabled(self) -> bool:
        return bool(self.pins['en'])

    @property
    def setpoint(self) -> float:
        """The set-point the amplifier sees (mA or Q15), 0 while the enable pin is low."""
        if not self.enabled:
            return 0.0
        if self.mode is SetpointMode.CURRENT_MA:
            return (self.ocr - self.steps / 2) * 2 * self.full_scale / self.steps
        sign = -1.0 if self.pins['dir'] else 1.0
        return sign * self.ocr * 32767 / self.steps


class FirmwareRig:
    """Plant + simulated firmware + host (DriverCore and the controller), in simulated time.

    Parameters
    ----------
    cfg : RigConfig
        The rig (plant, actuator, driver and controller settings); its driver section must
        match the firmware's build (channels, counter width, set-point mode).
    fw : FirmwareBuild
        The firmware.
    chunk_us : int
        Simulation interval between two host/plant exchanges, us (the plant's step; the
        host's reaction time to a Feedback is up to one chunk).
    """

    def __init__(self, cfg: RigConfig, fw: FirmwareBuild, chunk_us: int = 500) -> None:
        self.cfg = cfg
        self.fw = fw
        self.chunk_us = chunk_us
        self.rig = cfg.rig()
        self.x = cfg.initial_state()
        driver = cfg.values
        self.core = cfg.driver_core()
        if self.core.wire != fw.wire:
            raise FirmwareSimError(f'config wire {self.core.wire} differs from the firmware '
                                   f'{fw.wire}')
        n = self.rig.n_dof
        self.channels = [EncoderChannel(cfg.sensing().counts_per_rev,
                                        int(driver['driver.counter_bits']), sign)
                         for sign in self.core.params.channel_signs(n)]
        self.count0 = [c.angle_to_count(float(a)) for c, a in zip(self.channels, self.x[:n])]
        self.controller = cfg.controller_core(self.rig)
        self.sim = FirmwareSim(fw)
        self.amp = AmplifierInput(fw)
        self.decoder = SerialFrameDecoder(fw.wire)
        self.dt = fw.sample_period_s
        self.host_enabled = False
        self.host_alive = True
        self.last_tx_s = -math.inf
        self.feedback: list[tuple[float, Feedback]] = []
        self.reports: list[Report] = []
        self.on_feedback: Callable[[float, Feedback], None] | None = None
        self.volts_log: list[tuple[float, float]] = []
        self.noise = bytearray()
        self.tx_log: list[tuple[float, int]] = []  # (time sent, bytes) of host messages
        # Set: the MCU's UART output goes there and the in-process host is not used (the
        # host is then a real driver on a serial port, see serve()).
        self.uart_sink: Callable[[bytes], None] | None = None

    def close(self) -> None:
        self.sim.close()

    def __enter__(self) -> FirmwareRig:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()

    @property
    def t(self) -> float:
        """Simulated time, s."""
        return self.sim.t_ns * 1e-9

    def enable(self, on: bool) -> tuple[bool, str]:
        """The driver's enable service, with the controller's."""
        ok, msg = self.core.enable(on, self.t)
        if ok:
            self.controller.enable(on)
            self.host_enabled = on
            self._send(self.core.next_command())
        return ok, msg

    def inject(self, data: bytes) -> None:
        """Line noise for the MCU's UART, fed at the line rate between the host's messages."""
        self.noise += data

    def _send(self, msg: Command | Heartbeat) -> None:
        if self.host_alive:
            frame = encode_serial(msg, self.fw.wire)
            self.sim.tx(frame)
            self.last_tx_s = self.t
            self.tx_log.append((self.t, len(frame)))

    def step(self) -> Report:
        """One chunk: advance the plant with the amplifier input, move the encoders, run the
        MCU, and let the host answer what it sent."""
        volts = self.amp.setpoint / 1000.0 / self.core.actuator.params.k_a \
            if self.amp.mode is SetpointMode.CURRENT_MA else \
            self.amp.setpoint / 32767 * self.core.params.supply_voltage
        self.volts_log.append((self.t, volts))
        h = self.chunk_us * 1e-6
        self.x = self.rig.step(self.x, volts, h, 1)
        n = self.rig.n_dof
        counts = [c.angle_to_count(float(a)) - c0
                  for c, a, c0 in zip(self.channels, self.x[:n], self.count0)]
        self.sim.encoders(counts)
        self._noise(self.chunk_us, 1.0)
        return self._host(self.sim.run(self.chunk_us))

    def idle_for(self, seconds: float, chunk_us: int = 5_000, noise_share: float = 0.25
                 ) -> None:
        """Run the MCU in long chunks with the plant at rest, output off (checked), the host
        answering; queued noise goes out at ``noise_share`` of the line rate."""
        n = self.rig.n_dof
        end = self.t + seconds
        while self.t < end:
            if self.amp.enabled or np.any(self.x[n:] != 0.0):
                raise FirmwareSimError('idle_for needs the plant at rest and the output off')
            self._noise(chunk_us, noise_share)
            self._host(self.sim.run(chunk_us))

    def _noise(self, chunk_us: int, share: float) -> None:
        if self.noise:
            budget = max(1, int(chunk_us * 1000 // BYTE_NS * share))
            self.sim.tx(bytes(self.noise[:budget]))
            del self.noise[:budget]

    def _host(self, report: Report) -> Report:
        """The host's side of a run: Feedback to the driver and controller, keep-alive."""
        self.reports.append(report)
        self.amp.update(report)
        now = self.t
        if self.uart_sink is not None:
            for _, _, data in report.uart:
                self.uart_sink(data)
            return report
        for _, _, data in report.uart:
            for msg in self.decoder.feed(data):
                if isinstance(msg, Feedback):
                    self._host_feedback(msg, now)
        self.core.check(now)
        if self.host_alive and now - self.last_tx_s >= self.core.params.heartbeat_period:
            # Keep-alive (protocol rule): a Command, ENABLE=0 while disarmed.
            self._send(self.core.next_command())
        return report

    def _host_feedback(self, fb: Feedback, now: float) -> None:
        self.feedback.append((now, fb))
        if self.on_feedback is not None:
            self.on_feedback(now, fb)
        sample = self.core.on_feedback(fb, now)
        if sample is None:
            return
        if self.core.driving:
            state = np.concatenate([sample.position, sample.velocity])
            self.core.on_command(self.controller.update(state, self.dt), now)
            self._send(self.core.next_command())
        else:
            # The controller answers every sample, 0 V while the rig does not drive: the live
            # commander the driver's enable asks for.
            self.core.on_command(0.0, now)
            if self.host_enabled or fb.status & Status.ENABLED:
                # A fault, or the device drives while the host is disarmed: disable at once.
                self._send(self.core.next_command())

    def run_for(self, seconds: float, until: Callable[[], bool] | None = None) -> bool:
        """Step for ``seconds`` of simulated time or until ``until()``; True if it held."""
        end = self.t + seconds
        while self.t < end:
            self.step()
            if until is not None and until():
                return True
        return False


def timing_budget(fw: FirmwareBuild, seconds: float = 1.0) -> dict[str, float]:
    """Worst-case sample-to-Feedback times and ISR load under simavr, with the arm and the
    pendulum turning (encoder interrupts) and the host sending a Command every sample."""
    period_ns = round(1e9 / fw.defines['SAMPLE_HZ'])
    worst_queue = worst_wire = 0.0
    rise = None
    seq = 0
    speed = 3000.0  # counts/s on every channel: about 9 rad/s
    with FirmwareSim(fw) as sim:
        first = last = None
        while sim.t_ns < seconds * 1e9:
            counts = [round(speed * sim.t_ns * 1e-9)] * fw.n_channels
            sim.encoders(counts)
            report = sim.run(period_ns // 2000)
            first = first or report  # after the start-up (the counters are cumulative)
            last = report
            for t, name, value in sorted(report.pins):
                if name == 'probe' and value:
                    rise = t
                elif name == 'probe' and rise is not None:
                    worst_queue = max(worst_queue, t - rise)
            for t0, t1, data in report.uart:
                if rise is not None and t1 > rise:
                    worst_wire = max(worst_wire, t1 + BYTE_NS - rise)
            seq = (seq + 1) & 0xFFFF
            if report.uart:
                sim.tx(encode_serial(Command(seq, True, 1000), fw.wire))
    assert first is not None and last is not None
    return {'sample_hz': fw.defines['SAMPLE_HZ'],
            'sample_to_queued_us_max': round(worst_queue / 1000, 1),
            'sample_to_feedback_sent_us_max': round(worst_wire / 1000, 1),
            'isr_load_percent': round(100.0 * (last.isr_cycles - first.isr_cycles)
                                      / max(last.cycles - first.cycles, 1), 2)}


def firmware_settings(cfg: RigConfig) -> dict[str, int]:
    """The firmware build a configured rig needs (channels, counter, rate, set-point)."""
    rate = cfg.values['timing.sample_rate_hz']
    if rate != int(rate) or 2_000_000 % int(rate):
        raise FirmwareSimError(f"timing.sample_rate_hz {rate} must divide 2 MHz for the "
                               'firmware (500, 1000, ...)')
    duty = cfg.values['driver.setpoint_mode'] == 'duty'
    settings = {'CHANNELS': cfg.rig().n_dof, 'COUNTER_BITS': int(cfg.values[
        'driver.counter_bits']), 'SAMPLE_HZ': int(rate), 'SETPOINT_MODE': int(duty)}
    if not duty:
        settings['CURRENT_FULL_SCALE_MA'] = min(32767, math.floor(
            cfg.values['actuator.current_limit'] * 1000.0))
    return settings


class _Stop:
    """SIGTERM/SIGINT set :attr:`requested`."""

    def __init__(self) -> None:
        self.requested = False
        for sig in (signal.SIGTERM, signal.SIGINT):
            signal.signal(sig, self._handler)

    def _handler(self, signum: int, frame: object) -> None:
        self.requested = True


def serve(cfg: RigConfig, fw: FirmwareBuild, port: str, baud: int,
          duration_s: float | None = None) -> dict[str, object]:
    """The simulated firmware and plant behind a serial port, paced to real time at most
    (slower when simavr cannot keep up: the summary says by how much); a driver_node on the
    other end is the host. Returns the exit summary (simulated-time figures)."""
    import serial  # pyserial, a project dependency
    link = serial.serial_for_url(port, baudrate=baud, timeout=0)
    stop = _Stop()
    rig = FirmwareRig(cfg, fw)
    rig.uart_sink = link.write
    n = rig.rig.n_dof
    up_since: float | None = None
    balanced_at: float | None = None
    wall0 = time.monotonic()
    try:
        while not stop.requested and (duration_s is None or rig.t < duration_s):
            waiting = link.read(4096)
            if waiting:
                rig.sim.tx(waiting)
            rig.step()
            rig.reports.clear()  # a long run: keep no history
            rig.volts_log.clear()
            up = all(abs(math.remainder(float(a), 2 * math.pi)) < math.radians(2)
                     for a in rig.x[1:n])
            up_since = (up_since if up_since is not None else rig.t) if up else None
            if balanced_at is None and up_since is not None and rig.t - up_since >= 1.0:
                balanced_at = up_since
            ahead = rig.t - (time.monotonic() - wall0)
            if ahead > 0:
                time.sleep(ahead)
        counters = rig.sim.device_counters()
    finally:
        rig.close()
        link.close()
    wall = time.monotonic() - wall0
    return {'simulated_s': round(rig.t, 3), 'wall_s': round(wall, 3),
            'real_time_factor': round(rig.t / wall, 3) if wall > 0 else None,
            'upright_within_2deg_for_1s_at_simulated_s': None if balanced_at is None
            else round(balanced_at, 3),
            'state': [round(float(v), 6) for v in rig.x],
            'pendulum_wrapped_deg': [round(math.degrees(math.remainder(float(a), 2 * math.pi)),
                                           3) for a in rig.x[1:n]],
            **counters}


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument('--build', default=str(SOURCE_ROOT / 'build' / 'firmware'),
                        help='build directory (default build/firmware)')
    parser.add_argument('--seconds', type=float, default=1.0, help='simulated time per rate')
    parser.add_argument('--serve', metavar='PORT',
                        help='instead of the timing budget: the simulated rig behind this '
                        'serial port (a pty end) for a driver_node, until SIGTERM')
    parser.add_argument('--config', action='append',
                        help='serve: the rig params file; again to layer another on it (e.g. '
                        'the hardware file <rig>_rig.yaml), later keys winning')
    parser.add_argument('--duration', type=float, help='serve: stop after this simulated time')
    args = parser.parse_args(argv)
    try:
        if args.serve:
            if not args.config:
                parser.error('--serve needs --config')
            cfg = RigConfig.from_files(args.config)
            fw = build(Path(args.build), **firmware_settings(cfg))
            summary = serve(cfg, fw, args.serve, int(cfg.values['driver.baud']),
                            args.duration)
            print(json.dumps(summary), flush=True)
            return 0
        for rate in (500, 1000):
            fw = build(Path(args.build), SAMPLE_HZ=rate)
            print(json.dumps(timing_budget(fw, args.seconds)))
    except (FirmwareSimError, ConfigError) as exc:
        print(f'firmware_sim: {exc}', file=sys.stderr)
        return 1
    return 0


if __name__ == '__main__':
    sys.exit(main())
