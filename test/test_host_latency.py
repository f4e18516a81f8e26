"""Host stalls (core/measure/host_latency.py): the probe's bookkeeping on a scripted clock,
the union of stalls and the split of device-side gaps into the host's and the software's; the
probe processes of rotpend_ros/benchmarks/host_latency.py run for real, briefly."""
import json
import subprocess
import sys

import pytest

from repo_paths import REPO
from rotpend_ros.core.measure.host_latency import (merge, run_probe, split_gaps, Stall,
                                                   stalled_within)


class ScriptedClock:
    """A clock that a sleep advances exactly, plus a scripted extra delay on chosen wake-ups."""

    def __init__(self, extra: dict[int, float]) -> None:
        self.t = 100.0
        self.wakeups = 0
        self.extra = extra

    def now(self) -> float:
        return self.t

    def sleep(self, s: float) -> None:
        self.t += s + self.extra.get(self.wakeups, 0.0)
        self.wakeups += 1


@pytest.mark.unit
def test_probe_records_each_late_wakeup_as_the_interval_from_its_deadline():
    clock = ScriptedClock({3: 0.030, 7: 0.0005})     # one 30 ms stall, one 0.5 ms hiccup
    result = run_probe(0.001, 0.020, 0.001, clock=clock.now, sleep=clock.sleep)
    assert len(result.stalls) == 1                    # 0.5 ms is under the threshold
    stall, = result.stalls
    assert stall.start == pytest.approx(100.004) and stall.duration == pytest.approx(0.030)
    assert result.late_max_s == pytest.approx(0.030)
    # The grid restarts at the late wake-up: no burst of catch-up wake-ups, each late.
    assert result.cycles < 25


@pytest.mark.unit
def test_merge_joins_overlapping_stalls_of_two_cpus():
    merged = merge([Stall(1.0, 1.02), Stall(1.01, 1.05), Stall(2.0, 2.01)])
    assert merged == [Stall(1.0, 1.05), Stall(2.0, 2.01)]
    assert stalled_within(1.04, 2.005, merged) == pytest.approx(0.015)
    assert stalled_within(3.0, 4.0, merged) == 0.0


@pytest.mark.unit
def test_a_gap_is_the_hosts_only_when_the_stall_inside_it_explains_it():
    dt = 0.002
    times = [0.0, 0.002, 0.004, 0.034, 0.036, 0.058, 0.060, 0.080, 0.200]
    driving = [True] * 8 + [False]                    # the last: a disarmed keep-alive
    stalls = [Stall(0.005, 0.033),                    # 28 ms of the 30 ms gap: the host's
              Stall(0.040, 0.045)]                    # 5 ms of the 22 ms gap: not enough
    verdict = split_gaps(times, driving, 3 * dt, stalls)
    assert verdict.host == 1
    assert [round(t, 3) for t, _ in verdict.software] == [0.058, 0.080]
    assert verdict.software[0][1] == pytest.approx(0.022)
    assert split_gaps([0.0], [True], 3 * dt, stalls).host == 0


@pytest.mark.process
def test_host_latency_tool_runs_one_probe_per_cpu(tmp_path):
    out = tmp_path / 'report.json'
    done = subprocess.run([sys.executable, '-m', 'rotpend_ros.benchmarks.host_latency',
                           '--duration', '0.5', '--json', str(out)], cwd=REPO,
                          capture_output=True, text=True, timeout=60,
                          env={'PYTHONPATH': str(REPO), 'PATH': '/usr/bin:/bin'})
    assert done.returncode == 0, done.stderr
    report = json.loads(out.read_text())
    assert len(report['cpus']) >= 1
    for row in report['cpus']:
        assert 300 <= row['cycles'] <= 600, row      # about 1 kHz for 0.5 s
        assert 0.0 <= row['late_max_ms'] < 500.0, row  # within the 0.5 s run
        bins = [v for k, v in row.items() if k.startswith('over_')]
        assert len(bins) >= 2 and bins == sorted(bins, reverse=True), row  # nested bins
