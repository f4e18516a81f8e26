"""Hardware-in-the-loop across processes: device_emulator + driver_node + controller_node on a
pty null-modem (serial, CAN through slcan) or udp_multicast in a private network namespace,
observed by an in-test rclpy node. Timings are measured on the wire: the emulator logs every
Command it receives with its CLOCK_MONOTONIC arrival time, the clock this test uses too."""
import json
import os
import shutil
import signal
import subprocess
import sys
import time

import pytest

from repo_paths import REPO as REPO_ROOT
from hil_rate import FURUTA, HIL_CFG as CFG, HIL_PARAMS, HIL_RATE_HZ, RELAXED_TIMEOUTS
from rotpend_ros.core.host.faults import TIMING_FAULTS
from rotpend_ros.testing.emulated_rig import (arm_and_balance, EmulatedRig, EmulatedRigSetup,
                                              run_swing_up, wait_balanced, wait_driver_ready)
from rotpend_ros.testing.processes import wait_for

pytestmark = pytest.mark.timeout(150)
REPO = str(REPO_ROOT)
DT = CFG.dt  # these rigs run at the hardware-path tests' rate (hil_rate.py)
STALE = CFG.values['driver.stale_timeout']


@pytest.fixture
def domain(ros_domain):
    """A ROS domain of this test alone, localhost discovery (conftest's ros_domain)."""
    return ros_domain


@pytest.fixture
def observer(domain):
    from rotpend_ros.testing.observer import Recorder
    obs = Recorder(domain_id=domain)
    yield obs
    obs.close()
    # every joint_states / motor_command the nodes published decoded (core/messages/cdr's layout)
    assert obs.undecodable == 0


#: for tests that are not about the stale-encoder check (python-can's udp_multicast and a
#: loaded 2-core machine can stall a process for longer than the 50 ms default)
RELAXED_STALE = {'driver.stale_timeout': RELAXED_TIMEOUTS['driver.stale_timeout']}
#: and for tests that are not about the command watchdog
RELAXED_WATCHDOG = {'driver.watchdog_timeout': RELAXED_TIMEOUTS['driver.watchdog_timeout']}


def start_rig(tmp_path, domain, observer, via, **kwargs):
    setup = EmulatedRigSetup(via=via, params={'controller.executor': 'single_threaded',
                                              **HIL_PARAMS, **kwargs.pop('params', {})},
                             **kwargs)
    rig = EmulatedRig(setup, tmp_path, domain).start()
    # With a controller: wait for its commands, not only its latched mode (published while it
    # starts): a driver armed before the controller's subscription has matched trips the
    # command watchdog (once in CI, 0.2 s after enable), as arm_rig also waits. A timing
    # fault a stall of this shared machine latched while the participants joined is cleared,
    # so the test measures what it injects, and said in the output.
    ready, cleared = wait_driver_ready(observer, 60.0, 20 if setup.controller else 0)
    ready = ready and (not setup.controller or wait_for(lambda: observer.mode, 10.0))
    for reason in cleared:
        print(f'\nstart-up fault cleared: {reason}')
    if not ready:
        logs = {n: c.output()[-2000:] for n, c in rig.children.items()}
        seen = {'driver diagnostics': observer.driver_diag(), 'mode': observer.mode}
        rig.close()
        pytest.fail(f'rig did not come up: {seen}; logs {logs}')
    return rig


def start_balanced(tmp_path, domain, observer, via, params, hold_s=3.0, attempts=4):
    """start_rig, enable, and wait for a balance held ``hold_s``; (rig, its start).

    For a test whose subject comes after the balance: a timing fault (a host stall) before it
    ends the attempt at once and starts the rig again, said in the output.
    """
    for attempt in range(attempts):
        rig = start_rig(tmp_path / f'attempt{attempt}', domain, observer, via, params=params)

        def held_or_faulted():
            if diag_is(observer, 'state', 'fault'):
                return 'fault'
            since = observer.balanced_since(2.0)
            return since if since is not None and time.monotonic() - since >= hold_s else None
        assert enable(observer).success
        outcome = wait_for(held_or_faulted, 60.0, 0.05)
        # held by the pendulum, and by the wire: a fault in the last second of the hold shows
        # on the wire (a disabled Command) before the 1 Hz diagnostics say it
        if outcome not in (None, 'fault') and all(c.enable for c in rig.commands()
                                                  if c.t > outcome):
            return rig, outcome
        wait_for(lambda: diag_is(observer, 'state', 'fault'), 3.0)
        diag = observer.driver_diag()
        rig.close()
        if attempt + 1 == attempts or not diag.get('fault_reason', '').startswith(TIMING_FAULTS):
            pytest.fail(f'no balance over {via}: {diag}')
        print(f"\nrig started again after a timing fault: {diag.get('fault_reason')}")
        observer.forget()


def commands_seen(observer, n=20):
    """Whether the observer has received ``n`` motor_commands (the controller answers)."""
    with observer.lock:
        return len(observer.data.command) >= n


def first_zero_after(rig, t):
    """Arrival time of the first zero set-point on the wire after ``t`` (None if none)."""
    return next((c.t for c in rig.commands() if c.t > t and c.setpoint == 0), None)


def diag_is(observer, key, value):
    return observer.driver_diag().get(key) == value


# A test that is not about the faults a stall of this shared host trips (TIMING_FAULTS; the
# VM is descheduled for up to ~100 ms) clears one and arms again, and says so.


def enable(observer, attempts=3):
    """enable_driver(True); refused for a latched timing fault (a host stall since the rig
    came up), clear it and enable again, said in the output.  Returns the last response."""
    for _ in range(attempts):
        response = observer.enable_driver(True)
        if response.success or not any(name in response.message for name in TIMING_FAULTS):
            return response
        print(f'\ntiming fault cleared before enabling: {response.message}')
        observer.clear_fault()
    return response


def armed_again(observer, attempts=3):
    """Wait for the driver to be armed; after a timing fault, clear it and enable again."""
    for _ in range(attempts):
        if wait_for(lambda: diag_is(observer, 'state', 'armed'), 5.0):
            return True
        reason = observer.driver_diag().get('fault_reason', '')
        if not reason.startswith(TIMING_FAULTS):
            return False
        print(f'\ntiming fault cleared and re-armed: {reason}')
        if not (observer.clear_fault().success and observer.enable_driver(True).success):
            return False
        observer.enable_controller(True)  # the fault sent it to idle
    return False


# --- swing-up and balance, watchdog on the wire ------------------------------------------------

@pytest.mark.hil
def test_serial_swing_up_balance_then_controller_sigkill_zeroes_the_wire(
        tmp_path, domain, observer, host_stalls):
    # This test measures the command watchdog across processes, at the relaxed timeout: with
    # the 50 ms default a host losing 45 % of its CPU (emulated) tripped it in 4 of 4
    # swing-ups before the kill (the 50 ms bound is held in-process by test_driver_core and
    # across processes by the fault campaign). A generous stale-encoder timeout too.
    watchdog = RELAXED_WATCHDOG['driver.watchdog_timeout']
    rig, since = start_balanced(tmp_path, domain, observer, 'serial',
                                {**RELAXED_WATCHDOG, **RELAXED_STALE})
    try:
        assert max(abs(a) for _, a in observer.pendulum_wrapped_deg(since)) < 2.0
        driving = [c for c in rig.commands() if c.t > since]
        assert driving and all(c.enable for c in driving) and any(c.setpoint for c in driving)

        t_kill = time.monotonic()
        rig.children['controller'].popen.kill()
        t_zero = wait_for(lambda: first_zero_after(rig, t_kill), 5.0)
        assert t_zero is not None, 'no zero set-point reached the wire'
        delay = t_zero - t_kill
        last = max(c.t for c in rig.commands() if c.t < t_zero and c.setpoint != 0)
        print(f'\nwatchdog: zero on the wire {delay * 1e3:.2f} ms after SIGKILL '
              f'(timeout {watchdog * 1e3:.0f} ms + 3 samples = {(watchdog + 3 * DT) * 1e3:.0f}); '
              f'last driven set-point {(last - t_kill) * 1e3:+.2f} ms from the kill')
        # The I/O thread checks on its 2 ms grid and a loaded host wakes it late by a few ms
        # (54.6 ms seen once in CI against 48.7-49.8 ms usually): three samples of slack, and
        # the time the host itself stalled in between.
        stalled = host_stalls.within(t_kill, t_zero)
        assert delay <= watchdog + 3 * DT + stalled, f'host stalled {stalled * 1e3:.1f} ms'
        assert wait_for(lambda: diag_is(observer, 'state', 'fault'), 5.0)
        assert 'command_watchdog' in observer.driver_diag()['fault_reason']
        after = [c for c in rig.commands() if c.t >= t_zero]
        assert after and all(c.setpoint == 0 and not c.enable for c in after)
    finally:
        codes = rig.close()
    assert codes['driver'] == 0 and codes['emulator'] == 0


@pytest.mark.hil
def test_can_slcan_swing_up_balance_disconnect_reconnect_then_sigterm(
        tmp_path, domain, observer):
    # Not a test of the command watchdog: relaxed like the stale-encoder check.
    rig = start_rig(tmp_path, domain, observer, 'can',
                    params={'driver.reconnect_period': 0.2, **RELAXED_WATCHDOG,
                            **RELAXED_STALE})
    try:
        assert enable(observer).success
        since = wait_balanced(observer, 3.0, 60.0)
        assert since is not None, f'no balance over slcan: {observer.driver_diag()}'

        # Unplug the driver's adapter: fault, zero output (the device watchdog zeroes it).
        t_unplug = time.monotonic()
        rig.bridge.disconnect(0)
        assert wait_for(lambda: diag_is(observer, 'link_up', 'False'), 10.0)
        assert observer.driver_diag()['state'] == 'fault'
        assert 'link_lost' in observer.driver_diag()['fault_reason']
        # The device trips its watchdog emulator.watchdog_timeout after the last frame it
        # heard, which can be after the driver has already reported its link down.
        assert wait_for(lambda: [t for t, name, _ in rig.events()
                                 if name == 'watchdog_trip' and t > t_unplug], 5.0), \
            'the device watchdog zeroed the amplifier'

        # Plug it back: the driver reopens the port and keeps the fault latched.
        t_back = time.monotonic()
        rig.bridge.reconnect(0)
        assert wait_for(lambda: diag_is(observer, 'link_up', 'True'), 10.0)
        n_states = len(observer.data.position)
        assert wait_for(lambda: len(observer.data.position) > n_states + 100, 10.0)
        assert wait_for(lambda: any(c.t > t_back for c in rig.commands()), 5.0), \
            'an explicit zero Command follows the reconnect'
        assert all(c.setpoint == 0 and not c.enable for c in rig.commands() if c.t > t_back)
        assert not observer.enable_driver(True).success, 'enable refused while latched'
        assert observer.mode == 'idle', 'the link fault sent the controller to idle'
        assert observer.clear_fault().success
        t_clear = time.monotonic()
        assert wait_for(lambda: sum(1 for t in observer.data.command_rx if t > t_clear) > 50,
                        10.0), 'the idle controller keeps commanding (0 V)'
        assert observer.enable_driver(True).success
        t_enable = time.monotonic()
        time.sleep(0.3)
        assert all(c.setpoint == 0 for c in rig.commands() if c.t > t_clear), \
            'clear_fault and the driver enable alone do not drive: the controller is idle'
        assert observer.enable_controller(True).success
        t_enable = time.monotonic()
        assert wait_for(lambda: any(c.setpoint != 0 and c.enable for c in rig.commands()
                                    if c.t > t_enable), 5.0), \
            "drives again after the controller's enable"

        # SIGTERM while driving: the driver's last word on the wire is zero.
        assert armed_again(observer), f'not armed: {observer.driver_diag()}'
        t_term = time.monotonic()
        code = rig.children['driver'].stop(signal.SIGTERM)
        assert code == 0
        # The driver has exited; its last frames may still be on their way through the bridge
        # to the emulator's log.
        last = wait_for(lambda: (c := [c for c in rig.commands() if c.t > t_term])
                        and c[-1].setpoint == 0 and not c[-1].enable and c, 2.0)
        assert last, [c for c in rig.commands() if c.t > t_term][-3:]
        print(f'\nSIGTERM: zero on the wire {(first_zero_after(rig, t_term) - t_term) * 1e3:.2f}'
              ' ms after the signal')
    finally:
        rig.close()


@pytest.mark.hil
def test_stale_encoder_zero_and_fault_within_timeout(tmp_path, domain, observer, host_stalls):
    # A longer command watchdog, so the stale-encoder check alone answers the silence.
    rig = start_rig(tmp_path, domain, observer, 'serial',
                    params={'driver.watchdog_timeout': 4 * STALE})
    try:
        assert enable(observer).success
        assert wait_for(lambda: sum(c.setpoint != 0 for c in rig.commands()) > 50, 20.0)
        # driving when the device goes mute (a host stall before it is not this test's subject)
        assert armed_again(observer), f'not armed: {observer.driver_diag()}'
        rig.children['emulator'].send('mute')
        t_mute = wait_for(lambda: next((t for t, name, _ in rig.events() if name == 'mute'),
                                       None), 5.0)
        assert t_mute is not None
        t_zero = wait_for(lambda: first_zero_after(rig, t_mute), 5.0)
        assert t_zero is not None
        delay = t_zero - t_mute
        print(f'\nstale encoder: zero on the wire {delay * 1e3:.2f} ms after the last frame '
              f'(timeout {STALE * 1e3:.0f} ms + 3 samples = {(STALE + 3 * DT) * 1e3:.0f})')
        stalled = host_stalls.within(t_mute, t_zero)
        assert delay <= STALE + 3 * DT + stalled, f'host stalled {stalled * 1e3:.1f} ms'
        assert wait_for(lambda: diag_is(observer, 'state', 'fault'), 5.0)
        assert observer.driver_diag()['fault_reason'].startswith('stale_encoder')
        assert all(c.setpoint == 0 for c in rig.commands() if c.t >= t_zero)
    finally:
        rig.close()


# --- udp_multicast inside a private network namespace ---------------------------------------

def _unshare_works():
    if shutil.which('unshare') is None or shutil.which('ip') is None:
        return False, 'unshare or ip not installed'
    probe = subprocess.run(['unshare', '-n', 'true'], capture_output=True, text=True)
    return probe.returncode == 0, probe.stderr.strip()


@pytest.mark.netns
def test_udp_multicast_swing_up_in_private_netns(tmp_path, domain):
    ok, why = _unshare_works()
    if not ok:
        pytest.skip(f'cannot create a network namespace here: {why}')
    script = ('ip link set lo up; ip link set lo multicast on; ip route add 224.0.0.0/4 dev lo; '
              f'exec {sys.executable} -m rotpend_ros.testing.emulated_rig --via udp_multicast '
              f'--hold 3 --timeout 60 --work-dir {tmp_path} -p driver.stale_timeout=0.25 '
              f'-p driver.watchdog_timeout=0.25 -p timing.sample_rate_hz={HIL_RATE_HZ}')
    env = {**os.environ, 'PYTHONPATH': REPO, 'ROS_DOMAIN_ID': str(domain),
           'ROS_AUTOMATIC_DISCOVERY_RANGE': 'LOCALHOST'}
    done = subprocess.run(['unshare', '-n', 'sh', '-c', script], capture_output=True, text=True,
                          cwd=REPO, timeout=140, env=env)
    result = json.loads(done.stdout.strip().splitlines()[-1])
    assert result['balanced'], (result, done.stderr[-3000:])
    assert result['driver']['link_decode_errors'] == '0'


@pytest.mark.hil
def test_run_swing_up_helper_reports_figures(tmp_path, domain):
    # A test of the helper's report, not of the timing checks: both relaxed. The one
    # multi-process hardware-path run at the default 500 Hz (hil_rate.py).
    result = run_swing_up('serial', tmp_path, domain, hold_s=1.0, timeout_s=60.0,
                          params={**RELAXED_WATCHDOG, **RELAXED_STALE})
    assert result['balanced'] and result['swing_up_s'] > 0, result
    assert result['max_abs_pendulum_deg_while_held'] < 2.0


# --- bad configuration exits 1 at start, naming the key -------------------------------------

@pytest.mark.hil
@pytest.mark.timeout(180)
def test_failed_configure_stays_unconfigured_and_autostart_retries_until_the_board_answers(
        tmp_path, domain, observer):
    """No port: configure fails (ERROR, the reason), the node stays up unconfigured; the port
    appears with no board behind it: fails again, saying so; the board starts: configured,
    active, and the rig balances after enable."""
    port = tmp_path / 'tty'
    setup = EmulatedRigSetup(via='serial', params={
        'controller.executor': 'single_threaded', **HIL_PARAMS, 'driver.port': str(port),
        'driver.configure_retry_s': 0.5, 'driver.connect_timeout': 0.5})
    rig = EmulatedRig(setup, tmp_path, domain)
    try:
        rig.start(device=False)
        driver = rig.children['driver']

        def failures():
            return [line for line in driver.output().splitlines()
                    if '[ERROR]' in line and 'configure failed, still unconfigured' in line]
        assert wait_for(lambda: len(failures()) >= 2, 30.0), driver.output()[-2000:]
        assert 'No such file' in failures()[0] and driver.running
        assert wait_for(lambda: diag_is(observer, 'state', 'unconfigured'), 10.0)
        os.symlink(rig.bridge.paths[0], port)  # the port appears, no board answers yet
        seen = len(failures())
        assert wait_for(lambda: any('not calibrated within' in line
                                    for line in failures()[seen:]), 20.0), failures()
        rig.start_device()
        assert wait_for(lambda: diag_is(observer, 'state', 'disarmed'), 30.0), \
            observer.driver_diag()
        assert 'active: publishing joint_states' in driver.output()
        run = arm_and_balance(observer, 1.0, 60.0)
        assert run.began is not None, (run, observer.driver_diag())
    finally:
        codes = rig.close()
    assert codes['driver'] == 0, rig.children['driver'].output()[-2000:]


@pytest.mark.process
@pytest.mark.parametrize('extra, named', [
    ({'driver': {'bogus_key': 1}}, 'driver.bogus_key'),
    ({'driver': {'watchdog_timeout': 100.0}}, 'driver.watchdog_timeout'),
    ({'driver': {'transport': 'can', 'can_interface': 'nosuchcan'}}, 'nosuchcan'),
    # keys checked against each other: the message names both
    ({'driver': {'port': '/nonexistent/tty'}, 'controller': {'arm_hard_limit': 20.0}},
     "'controller.arm_hard_limit' = 20.0 and 'driver.arm_limit' = 15.0"),
])
def test_bad_yaml_exits_1_and_names_it(tmp_path, domain, extra, named):
    import yaml
    with open(FURUTA, encoding='utf-8') as stream:
        tree = yaml.safe_load(stream)
    for section, values in extra.items():
        tree['/**']['ros__parameters'].setdefault(section, {}).update(values)
    path = tmp_path / 'bad.yaml'
    path.write_text(yaml.safe_dump(tree))
    env = {**os.environ, 'PYTHONPATH': REPO, 'ROS_DOMAIN_ID': str(domain),
           'ROS_AUTOMATIC_DISCOVERY_RANGE': 'LOCALHOST'}
    done = subprocess.run([sys.executable, '-m', 'rotpend_ros.nodes.driver_node', '--ros-args',
                           '--params-file', str(path)], capture_output=True, text=True,
                          timeout=60, env=env)
    assert done.returncode == 1, done.stderr[-2000:]
    assert named in done.stderr
