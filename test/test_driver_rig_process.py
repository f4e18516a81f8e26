"""driver_node with ``driver.io: process`` through the hardware-path harness: the rig process
owns the link, driver_node publishes its samples and forwards the controller's commands; the
rig's configured 500 Hz and the real 50 ms watchdog. SIGKILL of the rig process while it
balances: driver_node reports the fault at once and the board's watchdog zeroes."""
import os
import signal
import time

import pytest

from rotpend_ros.testing.processes import wait_for
from test_driver_hil import domain, observer, start_balanced  # noqa: F401 (fixtures)

pytestmark = pytest.mark.timeout(150)
PROCESS = {'driver.io': 'process', 'timing.sample_rate_hz': 500}


def children_of(pid):
    """Child pids of ``pid`` (the rig process, and multiprocessing's resource tracker)."""
    return [int(p) for p in open(f'/proc/{pid}/task/{pid}/children').read().split()]


@pytest.mark.hil
def test_driver_node_process_io_balances_then_reports_a_killed_rig_process(
        tmp_path, domain, observer, host_stalls):  # noqa: F811
    rig, since = start_balanced(tmp_path, domain, observer, 'serial', PROCESS, hold_s=2.0)
    try:
        diag = observer.driver_diag()
        assert diag['io'] == 'process' and diag['ring_lost'] == '0', diag
        assert int(diag['ring_samples']) > 500 and diag['rig_rt_warning'] == ''
        rig_pid = int(diag['rig_pid'])
        assert rig_pid in children_of(rig.children['driver'].popen.pid)

        t_kill = time.monotonic()
        os.kill(rig_pid, signal.SIGKILL)

        def reported():
            diag = observer.driver_diag_after(t_kill)
            return time.monotonic() if diag.get('state') == 'fault' else None
        t_report = wait_for(reported, 5.0, 0.002)
        assert t_report is not None, 'driver_node did not report the fault'
        # driver_node's own times (CLOCK_MONOTONIC, as here): the end seen (pidfd), and the
        # error logged and /diagnostics published, in its 1 Hz diagnostics that follow
        assert wait_for(lambda: 'rig_end_reported_at_s' in observer.driver_diag(), 3.0)
        delay = float(observer.driver_diag()['rig_end_reported_at_s']) - t_kill
        seen = float(observer.driver_diag()['rig_end_seen_at_s']) - t_kill
        reason = observer.driver_diag()['fault_reason']
        assert 'rig_process' in reason and 'SIGKILL' in reason, reason
        assert wait_for(lambda: any(name == 'watchdog_trip' and t > t_kill
                                    for t, name, _ in rig.events()), 3.0), rig.events()
        trip = next(t for t, name, _ in rig.events() if name == 'watchdog_trip' and t > t_kill)
        stalled = host_stalls.within(t_kill, t_kill + delay)
        print(f'\nrig process SIGKILLed: driver_node saw it {seen * 1e3:.1f} ms later and had '
              f'logged and published the fault {delay * 1e3:.1f} ms later (host stalled '
              f'{stalled * 1e3:.1f} ms meanwhile; this observer received it '
              f'{(t_report - t_kill) * 1e3:.1f} ms after the kill); the board\'s watchdog '
              f'tripped {(trip - t_kill) * 1e3:.1f} ms after the kill')
        assert delay <= 0.1 + stalled
        assert not observer.enable_driver(True).success
    finally:
        codes = rig.close()
    assert codes['driver'] == 0 and codes['emulator'] == 0
