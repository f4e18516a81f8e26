"""The stress run and two hosts over DDS, CI-sized: the tools
run as a user runs them, and their reports are checked for what the runs must show. Timing
figures (gaps, round trips) are printed, never asserted: these machines are shared."""
import json
import os
import subprocess
import sys

import pytest

from repo_paths import REPO as REPO_ROOT

REPO = str(REPO_ROOT)


def _run_tool(module, args, tmp_path, timeout):
    env = {**os.environ, 'PYTHONPATH': REPO}
    done = subprocess.run([sys.executable, '-m', module, *args], capture_output=True,
                          text=True, cwd=REPO, timeout=timeout, env=env)
    lines = done.stdout.strip().splitlines()
    assert lines and lines[-1].startswith('{'), (done.returncode, done.stderr[-3000:])
    print('\n'.join(lines[:-1]))
    return done.returncode, json.loads(lines[-1])


@pytest.mark.hil
def test_stress_short_run_loads_the_host_churns_participants_and_measures_the_wire(
        tmp_path, ros_domain):
    code, report = _run_tool('rotpend_ros.campaigns.stress', [
        '--duration', '15', '--via', 'serial', '--hogs', '1', '--work-dir', str(tmp_path),
        '--param-bursts', '1', '--burst-size', '3'], tmp_path, 300)
    link, = report['links']
    print({k: v for k, v in link.items() if k != 'minutes'})
    # the verdict is the software's gaps and the operator's re-arms, and the exit code says it
    assert report['ok'] == (link['gaps_over_3_samples_software'] == 0
                            and link['operator_rearms'] == 0
                            and link['param_bursts_passed'] == 1), link
    assert code == (0 if report['ok'] else 1)
    # A participant a second once the churn process is up (a few s), slower on a busy host.
    assert link['participants_joined'] >= 3, link
    assert link['discovery_joined'] >= 2, link            # and the rig's observer saw them
    assert link['hog_cpu_share'][0] > 0.05, link          # the hog really ran
    assert link['commands'] > 1000 and link['minutes'], link
    assert link['gaps_over_3_samples'] <= link['late_samples'], link
    assert len(link['rearm_reasons']) == link['operator_rearms']
    # The host probes ran beside the rig, and every long gap is charged to one cause.
    assert link['gaps_over_3_samples'] == (link['gaps_over_3_samples_host']
                                           + link['gaps_over_3_samples_software']), link
    assert 0.0 <= link['host_stall_max_ms'] <= 15_000.0, link   # within the 15 s run
    assert isinstance(link['host_realtime'], bool), link
    assert all(c == 0 for c in link['exit_codes'].values()), link['exit_codes']
    # The burst: three new participants each listed and read every driver_node parameter.
    burst, = link['param_bursts']
    assert burst['readers'] == 3 and burst['read_all'] == 3, burst
    assert burst['passed'] == (not burst['faulted'] and burst['pendulum_max_deg'] <= 2.0)
    # Each join's effect on the wire is measured (the figure is the p99 over the joins).
    assert link['joins_measured'] >= 2, link
    assert link['join_gap_max_periods'] >= link['join_gap_p99_periods'] >= 1.0, link


@pytest.mark.unit
def test_join_gaps_take_the_longest_gap_after_each_join_in_periods():
    from rotpend_ros.campaigns.stress import join_gaps, JOIN_EFFECT_S
    from rotpend_ros.core.device.wire_log import CommandRecord
    dt = 0.002
    times = [k * dt for k in range(3000)]                 # 6 s of commands at 500 Hz
    times = [t for t in times if not 1.5 < t < 1.51]      # a 5-period hole 0.5 s after a join
    commands = [CommandRecord(t=t, seq=k, enable=True, setpoint=0) for k, t in enumerate(times)]
    found = join_gaps(commands, [1.0, 3.0 + JOIN_EFFECT_S / 2], dt)
    assert found['joins_measured'] == 2
    assert found['join_gap_max_periods'] == pytest.approx(5.0, abs=0.01)
    assert found['join_gap_p99_periods'] > 1.0            # the hole dominates the p99


def _namespaces():
    done = subprocess.run(['ip', 'netns', 'list'], capture_output=True, text=True)
    return done.stdout


#: the link outage of the two-hosts test: above the relaxed 200 ms command watchdog
#: (hil_rate.RELAXED_TIMEOUTS, a stall of this shared host of up to 200 ms faults nothing)
OUTAGE_MS = 500


@pytest.mark.netns
def test_two_hosts_balance_across_a_veth_and_a_link_outage_needs_clear_fault(
        tmp_path, ros_domain):
    from rotpend_ros.testing.netns import netns_problem
    problem = netns_problem()
    if problem:
        pytest.skip(f'cannot make network namespaces here: {problem}')
    from hil_rate import hil_config
    before = _namespaces()
    code, report = _run_tool('rotpend_ros.campaigns.two_hosts', [
        '--hold', '3', '--work-dir', str(tmp_path), '--outage-ms', str(OUTAGE_MS),
        '--config', str(hil_config(tmp_path, relaxed=True))],
        tmp_path, 400)
    print(report)
    assert report['one_host']['held'] and report['two_hosts']['held'], report
    crossed = report['two_hosts']['veth_bytes']
    assert min(crossed.values()) > 100_000, crossed       # the loop's traffic took the link
    assert not any(report['shm_mapped'].values()), report['shm_mapped']
    out = report['outage']
    assert out['faulted'] and out['fault_reason'].startswith('command_watchdog'), out
    assert out['zero_on_wire_after_ms'] is not None and out['commands_flow_again'], out
    assert out['driving_commands_before_clear_fault'] == 0, out
    assert out['recovery']['held'], out
    assert code == 0 and report['ok']
    assert _namespaces() == before, 'the run left a network namespace behind'
