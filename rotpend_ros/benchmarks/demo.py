"""`make demo`: simulator and controller as separate processes, swing-up and balance over DDS.

Starts the installed executables (what `ros2 run rotpend_ros ...` starts) with the plant's
YAML (testing/emulated_rig.EmulatedRig: simulator_node + controller_node, or with ``--via``
the hardware path over the emulated device or the simulated firmware), waits until the
pendulum has been balanced for a while, stops the processes cleanly, prints a summary and
writes a plot.  The last printed line is one JSON object for scripts.
"""
from __future__ import annotations

import argparse
import copy
import json
import math
import sys
import time
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from rotpend_ros.core.topics import CONTROLLER_MODE, JOINT_STATES, MOTOR_COMMAND
from rotpend_ros.core.config import RigConfig
from rotpend_ros.core.studies.metrics import summarise
from rotpend_ros.core.wrapping import wrap_angle
from rotpend_ros.testing.emulated_rig import EmulatedRig, EmulatedRigSetup, hil_summary
from rotpend_ros.results import command_line
from rotpend_ros.testing.processes import (NodeProcess, default_domain_id, executable,
                                           installed_config, ros_env)


@dataclass
class DemoOptions:
    """What the command line chose."""

    install: Path
    config: Path
    via: str
    lockstep: bool
    rate_hz: float | None
    settle_hold_s: float
    timeout_s: float
    plot: Path | None
    log_dir: Path
    extra: list[str]
    record: Path | None = None
    results: Path | None = None
    command: str = 'demo'
    in_loop: bool = False


def parse(argv: list[str] | None) -> DemoOptions:
    """Command-line options."""
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument('--install', type=Path, default=Path('.ws/install'),
                    help='colcon install base containing rotpend_ros')
    ap.add_argument('--plant', default='furuta', help='config/<plant>.yaml to use')
    ap.add_argument('--config', type=Path, help='explicit params file (overrides --plant)')
    ap.add_argument('--via', default='sim', choices=['sim', 'serial', 'can', 'firmware'],
                    help='sim: simulator_node + controller_node; serial, can: device_emulator '
                    '+ driver_node + controller_node on a pty pair (can: slcan); firmware: '
                    'the reference firmware under simavr in place of device_emulator')
    ap.add_argument('--lockstep', action='store_true', help='simulator in lockstep mode')
    ap.add_argument('--in-loop', action='store_true',
                    help='serial, can, firmware: no controller_node; the rig process runs the '
                    'controller (driver.io process, driver.control in_loop)')
    ap.add_argument('--rate', type=float, help='sample rate override, Hz')
    ap.add_argument('--hold', type=float, default=5.0,
                    help='seconds to stay balanced before stopping')
    ap.add_argument('--timeout', type=float, default=40.0, help='give up after, s')
    ap.add_argument('--plot', type=Path, help='PNG path for the plot')
    ap.add_argument('--log-dir', type=Path, default=Path('out/logs'))
    ap.add_argument('--record', type=Path, metavar='FILE',
                    help='record the run to this MCAP file (the record executable)')
    ap.add_argument('-p', '--param', action='append', default=[],
                    help='extra ROS parameter for both nodes, key:=value')
    ap.add_argument('--results', type=Path, help='also write the generated results page '
                    'demo_<plant>_<via>.md (and .json) into this directory (make demo: '
                    'doc/results)')
    a = ap.parse_args(argv)
    if a.in_loop and a.via == 'sim':
        ap.error('--in-loop needs a driver: --via serial, can or firmware')
    install = a.install.resolve()
    config = a.config.resolve() if a.config else installed_config(install, a.plant)
    return DemoOptions(install, config, a.via, a.lockstep, a.rate, a.hold, a.timeout,
                       a.plot, a.log_dir, a.param, a.record, a.results,
                       command_line('demo', argv), a.in_loop)


def rig_setup(opts: DemoOptions) -> EmulatedRigSetup:
    """The processes of the chosen path from the install tree, the controller disabled until
    the run starts; ``--rate`` for every process (the device too), ``--lockstep`` the
    simulator's; ``--in-loop``: no controller_node, the law in the rig process (driver.io
    process, driver.control in_loop; driver_node serves its enable)."""
    params: dict[str, object] = dict(p.split(':=', 1) for p in opts.extra)
    if opts.via == 'sim' and opts.lockstep:
        params['simulator.lockstep'] = True
    if opts.rate_hz:
        params['timing.sample_rate_hz'] = opts.rate_hz
    params['controller.autostart'] = False
    if opts.in_loop:
        params.update({'driver.io': 'process', 'driver.control': 'in_loop'})
    return EmulatedRigSetup(via=opts.via, config=str(opts.config), install=str(opts.install),
                            params=params, controller=not opts.in_loop)


def run_demo(opts: DemoOptions) -> dict:
    """Run the whole demo; returns the summary dict (also printed)."""
    import os
    domain = default_domain_id()
    env = ros_env(opts.install, domain)
    os.environ['ROS_DOMAIN_ID'] = str(domain)
    os.environ.setdefault('ROS_AUTOMATIC_DISCOVERY_RANGE', 'LOCALHOST')
    from rotpend_ros.testing.observer import Recorder  # after the environment is set

    overrides = {}
    if opts.rate_hz:
        overrides['timing.sample_rate_hz'] = opts.rate_hz
    cfg = RigConfig.from_file(opts.config, overrides)
    target = cfg.target()
    rig = EmulatedRig(rig_setup(opts), opts.log_dir, domain).start()
    recorder = start_recorder(opts, env) if opts.record else None
    rec = Recorder()
    codes: dict[str, int] = {}
    start = time.monotonic()
    cleared = ''
    try:
        if recorder is not None:
            rec.wait_for(lambda r: recording(r, recorder), 30.0, 'the recorder receiving')
        cleared = rig.arm(rec)
        start = time.monotonic()
        rec.wait_for(lambda r: balanced_for(r, target, opts.settle_hold_s, start),
                     opts.timeout_s, 'balance')
    except TimeoutError as err:
        print(f'demo: {err}', file=sys.stderr)
    finally:
        # The run ends here: what the recorder sees while the processes stop (a driver that
        # faults on the controller's silence, a pendulum falling) is not part of it.
        with rec.lock:
            diagnostics = dict(rec.data.diagnostics)
            data = copy.deepcopy(rec.data)
        codes = rig.close()
        record_code = recorder.stop() if recorder is not None else None
        rec.close()
    summary = summarise_recording(data, start, target, opts, diagnostics, cfg)
    summary['exit_codes'] = codes
    if recorder is not None:
        summary['recording'] = str(opts.record)
        summary['record_exit_code'] = record_code
        print('\n'.join(ln for ln in recorder.output().splitlines()
                        if not ln.startswith('recording ')))
    if opts.via != 'sim':
        summary.update(hil_summary(diagnostics, rig, cleared))
    report(summary, data, start, opts, cfg)
    return summary


def start_recorder(opts: DemoOptions, env: dict[str, str]) -> NodeProcess:
    """The record executable writing ``opts.record`` (stopped with SIGINT: a complete file)."""
    return NodeProcess([str(executable(opts.install, 'record')), '--out', str(opts.record),
                        '--overwrite'], env, opts.log_dir / 'record.log')


def recording(rec: object, recorder: NodeProcess) -> bool:
    """The recorder has received samples, commands and the latched mode (or it died)."""
    from rotpend_ros.tools.record import progress_counts
    if not recorder.running:
        raise TimeoutError(f'the recorder exited: {recorder.output()}')
    counts = progress_counts(recorder.output())
    wanted = (JOINT_STATES, MOTOR_COMMAND, CONTROLLER_MODE)
    return all(counts.get(name, 0) > 0 for name in wanted)


def balanced_for(rec: object, target: np.ndarray, hold_s: float, start: float) -> bool:
    """The pendulums have been within 2 deg for ``hold_s`` seconds of samples."""
    d = rec.data
    if not d.state_rx or d.state_rx[-1] < start:
        return False
    k = len(d.state_t) - 1
    t_end = d.state_t[k]
    while k >= 0 and d.state_rx[k] >= start:
        err = np.abs(wrap_angle(np.asarray(d.position[k][1:]) - target))
        if np.degrees(err.max()) > 2.0:
            return False
        if t_end - d.state_t[k] >= hold_s:
            return True
        k -= 1
    return False


def summarise_recording(d: object, start: float, target: np.ndarray, opts: DemoOptions,
                        diagnostics: dict, cfg: RigConfig) -> dict:
    """The summary figures from the recorded topics and the simulator's diagnostics."""
    rx = np.asarray(d.state_rx)
    keep = rx >= start
    t = np.asarray(d.state_t)[keep]
    pos = np.asarray(d.position)[keep]
    modes = np.asarray(d.mode_at_state)[keep]
    t = t - t[0] if len(t) else t
    s = summarise(t, pos, modes, target, hold_s=opts.settle_hold_s)
    sim = next((v for k, v in diagnostics.items() if 'round_trip_p50_ms' in v), {})
    rate = float(sim.get('sample_rate_hz', 'nan'))
    return {
        'plant': cfg.plant_type, 'via': opts.via, 'lockstep': opts.lockstep,
        'in_loop': opts.in_loop,
        'balanced': s.balanced,
        'time_to_balance_s': s.time_to_balance_s,
        'time_to_settle_s': s.time_to_settle_s,
        'max_abs_arm_deg': round(s.max_abs_arm_deg, 2),
        'rms_pendulum_deg': None if s.rms_pendulum_deg is None else round(s.rms_pendulum_deg, 4),
        'sample_rate_hz': round(rate, 1),
        'configured_rate_hz': cfg.values['timing.sample_rate_hz'],
        'round_trip_p50_ms': _float(sim.get('round_trip_p50_ms')),
        'round_trip_p99_ms': _float(sim.get('round_trip_p99_ms')),
        'commands_rejected': int(float(sim.get('commands_rejected', 'nan')))
        if sim.get('commands_rejected') else 0,
        'samples': int(len(t)),
        'duration_s': round(float(t[-1]), 3) if len(t) else 0.0,
    }


def _float(text: str | None) -> float | None:
    if text is None:
        return None
    value = float(text)
    return None if math.isnan(value) else round(value, 4)


def report(summary: dict, d: object, start: float, opts: DemoOptions, cfg: RigConfig) -> None:
    """Print the human summary, write the plot, print the JSON line last."""
    rows = [('balanced', summary['balanced']),
            ('time to enter balance (s)', summary['time_to_balance_s']),
            ('time until it stays within 2 deg (s)', summary['time_to_settle_s']),
            ('max |arm angle| (deg)', summary['max_abs_arm_deg']),
            ('RMS pendulum error while balanced (deg)', summary['rms_pendulum_deg']),
            ('achieved sample rate (Hz)', summary['sample_rate_hz']),
            ('state-to-command round trip p50 / p99 (ms)',
             f"{summary['round_trip_p50_ms']} / {summary['round_trip_p99_ms']}")]
    head = (f"rotpend_ros demo: {summary['plant']} via {summary['via']}"
            f"{' (lockstep)' if summary['lockstep'] else ''}"
            f"{' (in-loop law, no controller_node)' if summary.get('in_loop') else ''}")
    print(head)
    for name, value in rows:
        print(f'  {name:44s} {value}')
    if opts.results:
        from rotpend_ros.results import publish
        name = f"demo_{summary['plant']}_{summary['via']}" + (
            '_lockstep' if summary['lockstep'] else '') + (
            '_in_loop' if summary.get('in_loop') else '')
        text = '\n'.join([head] + [f'  {n:44s} {v}' for n, v in rows])
        print(f"  results page {publish(opts.results, name, head, opts.command, summary, text)}")
    firmware = summary.get('firmware')
    if firmware:
        factor = firmware.get('real_time_factor')
        print(f'  simulated firmware ran at {factor} x real time: the figures above are host '
              'clock times' + (', stretched by that factor' if factor and factor < 0.95 else ''))
        print(f"  simulated: {firmware.get('simulated_s')} s, upright within 2 deg for 1 s "
              f"from {firmware.get('upright_within_2deg_for_1s_at_simulated_s')} s after "
              'power-up')
    if opts.plot:
        from rotpend_ros.plotting import plot_run
        rx = np.asarray(d.state_rx)
        keep = rx >= start
        if keep.any():
            t = np.asarray(d.state_t)[keep]
            t0 = t[0]
            crx = np.asarray(d.command_rx)
            ckeep = crx >= start
            # Commands carry no stamp: place them on the sample time axis by receive time.
            ct = np.interp(crx[ckeep], rx[keep], t - t0)
            positions = np.asarray(d.position)[keep]
            # Pendulums wrapped to +-180 deg: the continuous topic angle is unreadable after
            # a few swings over the top.
            positions[:, 1:] = wrap_angle(positions[:, 1:])
            plot_run(opts.plot, t - t0, positions,
                     np.asarray(d.command)[ckeep], list(np.asarray(d.mode_at_state)[keep]),
                     list(d.names), title=f"{summary['plant']} via {summary['via']}",
                     command_t=ct)
            print(f'  plot written to {opts.plot}')
    print(json.dumps(summary))


def main(argv: list[str] | None = None) -> int:
    """Entry point; exit 0 when balanced."""
    from rotpend_ros.testing.firmware_sim import FirmwareSimError
    try:
        summary = run_demo(parse(argv))
    except FirmwareSimError as err:  # --via firmware: toolchain, build or simulator
        print(f'demo: {err}', file=sys.stderr)
        return 1
    return 0 if summary['balanced'] else 2


if __name__ == '__main__':
    raise SystemExit(main())
