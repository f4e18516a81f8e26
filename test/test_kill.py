"""SIGKILL safety on the process path, CI-sized (campaigns/kill.py, ``make kill`` runs 20 of
each): the emulated board and driver_node with ``driver.io: process`` balancing with the
in-loop law at the rig's configured 500 Hz with the real 50 ms watchdog; once each while
balancing, driver_node SIGKILLed (zero at the device within watchdog_timeout + 1 period, the
rig process gone) and the rig process SIGKILLed (driver_node reports the fault within 0.1 s,
the board's watchdog zeroes). A re-arm after a timing fault is allowed only where the host
probes measured a stall in its window; each is printed."""
import pytest

from rotpend_ros.campaigns.kill import run, table

pytestmark = pytest.mark.timeout(300)


@pytest.mark.hil
def test_sigkill_of_driver_node_and_of_the_rig_process_measured_at_the_device(tmp_path):
    report = run(1, 'serial', 'in_loop', tmp_path)
    print('\n' + table(report))
    assert report['sample_rate_hz'] == 500 and report['watchdog_timeout_s'] == 0.05
    assert not report['error'], table(report)
    for rearm in report['rearms']:
        assert rearm['host_stalled_ms'] > 0, f're-armed with no host stall measured: {rearm}'
    for failure in report['setup_failures']:  # a start that faulted before the kill
        print(f"start again after: {failure['reason'][:120]} (host stalled "
              f"{failure['host_stalled_ms']} ms)")
    assert report['ok'], table(report)
    summary = report['summary']
    assert summary['driver_node']['trials'] == summary['rig_process']['trials'] == 1
    assert summary['driver_node']['orphans'] == 0
    assert summary['rig_process']['board_watchdog_trips'] == 1
    assert report['exit_codes']['emulator'] == 0
    for check in report['checks']:  # the rig seen from driver_node before each kill
        assert check['io'] == 'process' and check['ring_lost'] == 0, check
        assert check['ring_samples'] > 500 and check['rig_rt_warning'] == '', check
        assert check['rig_is_child'], check
