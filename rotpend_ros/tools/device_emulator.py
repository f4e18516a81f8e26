"""device_emulator: the firmware twin of a configured rig on a serial port or a CAN bus.

    device_emulator --config config/furuta.yaml --transport serial --port /dev/pts/N
    device_emulator --config config/furuta.yaml --config config/furuta_rig.yaml \\
        --transport can --interface slcan --channel /dev/pts/N

``--config`` more than once layers the files in order, later keys winning (as ROS applies
several ``--params-file``): the rig's file, then its hardware file.

Faults by option (``--drop-rate``, ``--corrupt-rate``, ``--bus-error-rate``, ``--freeze CH@T``,
``--mute-at T``, ``--disconnect-at T --disconnect-for S``, ``--amp-fault-at T``; T in s after
start) or at run time by lines on stdin with ``--control-stdin``: ``mute``, ``unmute``,
``freeze CH``, ``unfreeze``, ``drop RATE``, ``corrupt RATE``, ``noise RATE``, ``amp_fault 0|1``,
``over_current 0|1``, ``disconnect S``, ``power_cycle``, ``lose_disables N``, ``settle [S]`` (a
hand stops the pendulums for S s, default 3), ``impulse NMS [JOINT]`` (a tap: a torque impulse
in N m s on a joint, default the pendulum), ``quit``.  ``--log FILE`` records every
received Command with its host monotonic arrival time, and every event (see
core/device/wire_log.py, WireLog).  SIGTERM or SIGINT end the run; the last stdout line is a
JSON summary.
"""
from __future__ import annotations

import argparse
import functools
import gc
import json
import math
import signal
import sys
import threading
import time
from types import FrameType
from typing import Any, Callable, IO

import yaml

from rotpend_ros.core.config import RigConfig
from rotpend_ros.core.host.driver_loop import set_realtime
from rotpend_ros.core.device.emulator import FaultInjection
from rotpend_ros.core.device.runner import EmulatorRunner
from rotpend_ros.core.device.wire_log import WireLog
from rotpend_ros.core.link.spec import LinkSpec
from rotpend_ros.core.schema import ConfigError
from rotpend_ros.core.link.transport import TransportError
from rotpend_ros.core.wire.params import WireParams


def _option(text: str) -> tuple[str, Any]:
    key, _, value = text.partition('=')
    if not key or not _:
        raise argparse.ArgumentTypeError(f'expected KEY=VALUE, got {text!r}')
    return key, yaml.safe_load(value)


def _timed(text: str) -> tuple[int, float]:
    channel, _, at = text.partition('@')
    return int(channel), float(at or 0.0)


def parse_args(argv: list[str] | None) -> argparse.Namespace:
    parser = argparse.ArgumentParser(prog='device_emulator', description=__doc__.split('\n')[0])
    parser.add_argument('--config', required=True, action='append',
                        help='rig params file (config/*.yaml); again to layer another on it '
                        '(e.g. the hardware file <rig>_rig.yaml), later keys winning')
    parser.add_argument('--param', action='append', default=[], type=_option,
                        metavar='KEY=VALUE', help='override a flat key, e.g. emulator.'
                        'watchdog_timeout=0.05')
    parser.add_argument('--transport', choices=('serial', 'can'), help='default: driver.transport')
    parser.add_argument('--port', help='serial device or pyserial URL')
    parser.add_argument('--baud', type=int)
    parser.add_argument('--interface', help='python-can interface')
    parser.add_argument('--channel', help='python-can channel')
    parser.add_argument('--bitrate', type=int)
    parser.add_argument('--can-option', action='append', default=[], type=_option,
                        metavar='KEY=VALUE', help='extra can.Bus argument')
    parser.add_argument('--duration', type=float, help='s; default: until SIGTERM or quit')
    parser.add_argument('--log', help='wire log file (received Commands and events)')
    parser.add_argument('--drop-rate', type=float, default=0.0)
    parser.add_argument('--corrupt-rate', type=float, default=0.0)
    parser.add_argument('--bus-error-rate', type=float, default=0.0)
    parser.add_argument('--freeze', type=_timed, action='append', default=[], metavar='CH@T')
    parser.add_argument('--mute-at', type=float)
    parser.add_argument('--disconnect-at', type=float)
    parser.add_argument('--disconnect-for', type=float, default=1.0)
    parser.add_argument('--amp-fault-at', type=float)
    parser.add_argument('--seed', type=int, default=0)
    parser.add_argument('--rt-priority', type=int, default=0,
                        help='SCHED_FIFO priority of the device loop (0: normal scheduling)')
    parser.add_argument('--control-stdin', action='store_true',
                        help='read fault commands from stdin lines')
    return parser.parse_args(argv)


def link_spec(cfg: RigConfig, args: argparse.Namespace) -> LinkSpec:
    """The device end of the link: the driver section, overridden by the options."""
    params = cfg.section(WireParams, 'driver')  # the device reads the link's part
    spec = LinkSpec.from_params(params, cfg.n_dof)
    kind = args.transport or spec.kind
    spec = LinkSpec(kind, args.port or spec.port, args.baud or spec.baud,
                    args.interface or spec.interface, args.channel or spec.channel,
                    spec.bitrate if args.bitrate is None else args.bitrate, spec.ids, spec.wire,
                    dict(args.can_option))
    spec.check()
    return spec


def _finite(text: str) -> float:
    value = float(text)
    if not math.isfinite(value):
        raise ValueError(f'not a finite number: {text}')
    return value


def control_action(runner: EmulatorRunner, line: str) -> Callable[[], None] | None:
    """The action of one stdin control line (None: not understood)."""
    faults = runner.emu.faults
    words = line.split()
    if not words:
        return None
    name, rest = words[0], words[1:]

    def set_attr(attr: str, value: Any) -> Callable[[], None]:
        return lambda: setattr(faults, attr, value)
    # Each entry parses its arguments when called here (partial, not a lambda), so a bad
    # line is refused at once and never raises later in the device loop.
    table: dict[str, Callable[[], Callable[[], None]]] = {
        'mute': lambda: set_attr('muted', True),
        'unmute': lambda: set_attr('muted', False),
        'freeze': lambda: functools.partial(faults.frozen.add, int(rest[0])),
        'unfreeze': lambda: (lambda: faults.frozen.clear()),
        'drop': lambda: set_attr('drop_rate', float(rest[0])),
        'corrupt': lambda: set_attr('corrupt_rate', float(rest[0])),
        'noise': lambda: set_attr('bus_error_rate', float(rest[0])),
        'amp_fault': lambda: set_attr('amp_fault', rest[0] == '1'),
        'over_current': lambda: set_attr('over_current', rest[0] == '1'),
        'disconnect': lambda: functools.partial(runner.disconnect, float(rest[0])),
        'power_cycle': lambda: runner.emu.power_cycle,
        'settle': lambda: functools.partial(runner.emu.settle,
                                            float(rest[0]) if rest else 3.0),
        'lose_disables': lambda: set_attr('lose_disables', int(rest[0])),
        'impulse': lambda: functools.partial(runner.emu.impulse, _finite(rest[0]),
                                             int(rest[1]) if len(rest) > 1 else 1),
        'quit': lambda: runner.stop_event.set,
    }
    if name not in table:
        return None
    try:
        action = table[name]()
    except (IndexError, ValueError):
        return None

    def logged() -> None:
        runner.log.event(time.monotonic(), name, ' '.join(rest))
        action()
    return logged


def _read_control(runner: EmulatorRunner, stream: IO[str]) -> None:
    for line in stream:
        action = control_action(runner, line)
        if action is None:
            print(f'device_emulator: ignored control line {line.strip()!r}', file=sys.stderr)
        else:
            runner.schedule(action)
    runner.schedule(runner.stop_event.set)


def schedule_faults(runner: EmulatorRunner, args: argparse.Namespace) -> None:
    """Timed faults from the options."""
    for channel, at in args.freeze:
        runner.schedule(control_action(runner, f'freeze {channel}'), at)
    if args.mute_at is not None:
        runner.schedule(control_action(runner, 'mute'), args.mute_at)
    if args.disconnect_at is not None:
        runner.schedule(control_action(runner, f'disconnect {args.disconnect_for}'),
                        args.disconnect_at)
    if args.amp_fault_at is not None:
        runner.schedule(control_action(runner, 'amp_fault 1'), args.amp_fault_at)


def main(argv: list[str] | None = None) -> int:
    args = parse_args(argv)
    try:
        cfg = RigConfig.from_files(args.config, dict(args.param))
        spec = link_spec(cfg, args)
        faults = FaultInjection(args.drop_rate, args.corrupt_rate, args.bus_error_rate,
                                seed=args.seed)
        emulator = cfg.device_emulator(faults)
    except (ConfigError, OSError) as err:
        print(f'device_emulator: {err}', file=sys.stderr)
        return 1
    log_stream = open(args.log, 'w', encoding='utf-8') if args.log else None
    runner = EmulatorRunner(emulator, spec.open, WireLog(log_stream))
    schedule_faults(runner, args)

    def stop(signum: int, frame: FrameType | None) -> None:
        runner.stop_event.set()
    signal.signal(signal.SIGTERM, stop)
    signal.signal(signal.SIGINT, stop)
    if args.control_stdin:
        threading.Thread(target=_read_control, args=(runner, sys.stdin), daemon=True).start()
    if args.rt_priority > 0:
        problem = set_realtime(args.rt_priority)
        if problem:
            print(f'device_emulator: warning: {problem}', file=sys.stderr)
    gc.collect()
    gc.freeze()  # a full collection of the start-up objects would stall the device ~60 ms
    print(json.dumps({'emulator': spec.name, 'sample_rate_hz': 1.0 / cfg.dt}), flush=True)
    try:
        runner.run(args.duration)
    except TransportError as exc:
        print(f'device_emulator: {exc}', file=sys.stderr)
        return 2
    finally:
        if log_stream is not None:
            log_stream.close()
    print(json.dumps(runner.report()), flush=True)
    return 0


if __name__ == '__main__':
    sys.exit(main())
