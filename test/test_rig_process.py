"""The rig process (core/rig/process.py) and its parent's side (core/rig/client.py) against
the device emulator on a pty null-modem, no ROS: it starts, streams every sample into the
ring, obeys commands, faults when its parent stops its heartbeat, zeroes on SIGTERM, disarms
when its parent is SIGKILLed (measured at the device: the emulator logs each Command's
CLOCK_MONOTONIC arrival), and a start that cannot succeed fails with its reason in bounded
time."""
import json
import os
import signal
import subprocess
import sys
import time

import numpy as np
import pytest

from repo_paths import REPO
from rotpend_ros.core.config import RigConfig
from rotpend_ros.core.rig.client import RigClient
from rotpend_ros.core.link.transport import TransportError
from rotpend_ros.testing.emulated_rig import EmulatedBoard
from rotpend_ros.testing.processes import wait_for

pytestmark = pytest.mark.timeout(120)
FURUTA = str(REPO / 'config' / 'furuta.yaml')
CFG = RigConfig.from_file(FURUTA)
DT = CFG.dt
WATCHDOG = CFG.values['driver.watchdog_timeout']


def gone(pid):
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return True
    return False


def first_zero_after(board, t):
    return next((c.t for c in board.commands() if c.t > t and c.setpoint == 0), None)


@pytest.mark.hil
def test_rig_process_streams_obeys_faults_without_heartbeat_and_zeroes_on_sigterm(
        tmp_path, host_stalls):
    samples, faults = [], []
    with EmulatedBoard(tmp_path) as board:
        assert board.wait_ready(), board.emulator.output()
        client = RigClient(board.driver_values(), samples.append, error=faults.append)
        try:
            client.connect(5.0)
            client.start(30)  # as driver_node's driver.rt_priority: a busy host starves no beat
            t0 = time.monotonic()
            assert wait_for(lambda: len(samples) > 0.5 / DT, 5.0)
            # every sample of the device, in order, on its clock
            device_t = np.array([s.device_t for s in samples])
            steps = np.diff(device_t)
            assert np.all(steps > 0) and np.median(steps) == pytest.approx(DT, rel=1e-3)
            assert client.reader.lost == 0 and samples[-1].host_t > t0 - 0.1
            assert client.rt_warnings == []  # root here: SCHED_FIFO and mlockall granted
            client.command(0.0)  # a live commander first: enable refuses without one
            assert client.enable(True) == (True, 'armed')

            def drive(seconds, volts=1.0):
                end = time.monotonic() + seconds
                while time.monotonic() < end:
                    client.command(volts)
                    time.sleep(DT)
            drive(0.3)
            driven = [c for c in board.commands() if c.enable and c.setpoint != 0]
            assert driven, 'no driven set-point reached the device'
            status = client.report()
            assert status['state'] == 'armed' and status['command_v'] == 1.0
            assert client.core.state == 'armed'  # from the samples
            assert status['rig_gc_enabled'] is False and status['rig_commands_taken'] > 10
            assert status['rig_imports_rclpy'] is False

            # the parent stops its heartbeat but commands go on: the rig faults in one
            # watchdog period and zeroes the wire
            client.beat = lambda: None
            t_silent = time.monotonic()
            drive(WATCHDOG * 3)
            t_zero = first_zero_after(board, t_silent)
            assert t_zero is not None
            silent_zero = t_zero - t_silent
            bound = WATCHDOG + 2 * 0.005 + host_stalls.within(t_silent, t_zero)
            assert silent_zero <= bound
            assert any('heartbeat' in text for text in faults), faults
            assert client.report()['rig_heartbeat_faults'] == 1
            del client.beat
            assert client.clear_fault()[0]
            client.command(1.0)
            assert client.enable(True)[0]
            drive(0.1)

            # SIGTERM from outside, armed and driven: zero on the wire, then a clean exit,
            # which this side reports as the rig_process fault
            t_term = time.monotonic()
            client.popen.send_signal(signal.SIGTERM)
            assert client.popen.wait(5.0) == 0
            t_zero = first_zero_after(board, t_term)
            assert t_zero is not None and t_zero - t_term <= 0.05 + host_stalls.within(
                t_term, t_zero)
            assert all(c.setpoint == 0 and not c.enable for c in board.commands()
                       if c.t >= t_zero)
            assert wait_for(lambda: 'rig_process' in client.report().get('fault_reason', ''),
                            1.0), client.report().get('fault_reason')
            assert client.report()['state'] == 'fault' and client.core.state == 'fault'
            print(f'\nrig process: {len(samples)} samples; heartbeat silent: zero at the device '
                  f'{silent_zero * 1e3:.1f} ms later (watchdog {WATCHDOG * 1e3:.0f} ms); SIGTERM: '
                  f'zero {(t_zero - t_term) * 1e3:.2f} ms later')
        finally:
            client.close()
        assert board.close() == 0


PARENT = '''
import json, sys, time
sys.path.insert(0, {repo!r})
from rotpend_ros.core.rig.client import RigClient
client = RigClient(json.loads(sys.stdin.read()), lambda s: None)
client.connect(5.0)
client.start(30)
client.command(1.0)
assert client.enable(True)[0]
print(client.popen.pid, client.mem.name, flush=True)
while True:
    client.command(1.0)
    time.sleep({dt})
'''


@pytest.mark.hil
def test_rig_process_disarms_when_its_parent_is_sigkilled(tmp_path, host_stalls):
    with EmulatedBoard(tmp_path) as board:
        assert board.wait_ready(), board.emulator.output()
        parent = subprocess.Popen([sys.executable, '-c', PARENT.format(repo=str(REPO), dt=DT)],
                                  stdin=subprocess.PIPE, stdout=subprocess.PIPE, text=True)
        try:
            parent.stdin.write(json.dumps(board.driver_values()))
            parent.stdin.close()
            rig_pid, segment = parent.stdout.readline().split()
            rig_pid = int(rig_pid)
            assert os.path.exists(f'/dev/shm/{segment.lstrip("/")}')
            assert wait_for(lambda: sum(c.enable and c.setpoint != 0
                                        for c in board.commands()) > 50, 10.0)
            t_kill = time.monotonic()
            parent.kill()
            parent.wait()
            t_zero = wait_for(lambda: first_zero_after(board, t_kill), 5.0)
            assert t_zero is not None, 'no zero reached the device'
            delay = t_zero - t_kill
            print(f'\nparent SIGKILLed: zero at the device {delay * 1e3:.2f} ms later (bound '
                  f'watchdog {WATCHDOG * 1e3:.0f} ms + 1 period)')
            assert delay <= WATCHDOG + DT + host_stalls.within(t_kill, t_zero)
            assert wait_for(lambda: gone(rig_pid), 5.0), 'the rig process outlived its parent'
            # and the parent's resource tracker unlinked the segment (nothing left in /dev/shm)
            assert wait_for(lambda: not os.path.exists(f'/dev/shm/{segment.lstrip("/")}'),
                            15.0), 'the segment outlived its parent'
            after = [c for c in board.commands() if c.t >= t_zero]
            assert all(c.setpoint == 0 and not c.enable for c in after), after[:5]
        finally:
            if parent.poll() is None:
                parent.kill()
                parent.wait()


@pytest.mark.process
def test_a_start_that_cannot_succeed_fails_with_its_reason_in_bounded_time(tmp_path):
    values = RigConfig.from_file(FURUTA, {'driver.transport': 'serial',
                                          'driver.port': str(tmp_path / 'no-such-tty'),
                                          'driver.connect_timeout': 0.5}).resolved_values()
    client = RigClient(values, lambda s: None)
    t0 = time.monotonic()
    with pytest.raises(TransportError, match='no-such-tty') as err:
        client.connect(0.5)
    elapsed = time.monotonic() - t0
    print(f'\nno port: failed after {elapsed:.2f} s: {err.value}')
    assert elapsed < 10.0 and 'rig process' in str(err.value)
    assert client.popen.poll() == 3 and client.mem is None  # EXIT_LINK, segment unlinked

    # a port with no board behind it: the calibration times out, with that reason
    from rotpend_ros.tools.pty_bridge import BridgeProcess
    bridge = BridgeProcess(dict(os.environ))
    try:
        client = RigClient({**values, 'driver.port': bridge.paths[0]}, lambda s: None)
        t0 = time.monotonic()
        with pytest.raises(TransportError, match='not calibrated within 0.5 s'):
            client.connect(0.5)
        assert time.monotonic() - t0 < 10.0 and client.popen.poll() == 3
    finally:
        bridge.close()


@pytest.mark.unit
def test_bench_rig_refuses_a_loaded_host_and_tabulates_both_modes(capsys):
    from rotpend_ros.benchmarks.bench_rig import main, table
    assert main(['--max-load', '-1']) == 2  # any load is above -1: nothing is started
    assert 'not measured: load average' in capsys.readouterr().err
    link = {'via': 'serial', 'on_time_pct': 99.95, 'gaps_over_3_samples_software': 0,
            'gaps_over_3_samples_host': 1, 'gap_max_ms': 4.2, 'operator_rearms': 0}
    report = {'rate_hz': 1000.0, 'hogs': 0, 'load_before': [0.5], 'load_average': [0.7],
              'links': [{**link, 'io': 'thread', 'cpu_share': {'driver': 0.45,
                                                               'controller': 0.3}},
                        {**link, 'io': 'process', 'cpu_share': {'driver': 0.2, 'controller':
                                                                0.3, 'rig_process': 0.12}},
                        {'via': 'serial', 'io': 'process', 'error': 'no balance'}]}
    rows = table(report).splitlines()
    assert '| serial | thread | 99.950 % | 0 / 1 | 4.2 ms | - | 45.0 % | 30.0 % | 0 |' in rows
    assert '| serial | process | 99.950 % | 0 / 1 | 4.2 ms | 12.0 % | 20.0 % | 30.0 % | 0 |' \
        in rows
    assert rows[-1] == '| serial | process | not measured: no balance |'


@pytest.mark.unit
def test_bad_parameters_are_refused_before_any_process_starts():
    from rotpend_ros.core.schema import ConfigError
    values = RigConfig.from_file(FURUTA, {'driver.transport': 'serial'}).resolved_values()
    with pytest.raises(ConfigError, match='driver.watchdog_timeout'):
        RigClient({**values, 'driver.watchdog_timeout': -1.0}, lambda s: None)
