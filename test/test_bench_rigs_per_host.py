"""bench_rigs_per_host (the figures are a benchmark's, never a test's): it refuses a loaded
host, and its per-rig figures come from each simulator_node's diagnostics as documented."""
import pytest

from rotpend_ros.benchmarks.bench_rigs_per_host import main, node_figures, table

pytestmark = pytest.mark.unit


def test_a_loaded_host_is_not_measured(capsys):
    assert main(['--max-load', '-1']) == 2  # any load is above -1: nothing is started
    assert 'bench_rigs_per_host: not measured: load average' in capsys.readouterr().err


def test_samples_on_time_and_answered_come_from_the_nodes_counters():
    def report(samples, caught_up, commands, p50='0.4', p99='1.5'):
        return {'samples': str(samples), 'samples_caught_up': str(caught_up),
                'commands_received': str(commands), 'round_trip_p50_ms': p50,
                'round_trip_p99_ms': p99}
    diagnostics = [(9.0, '/rig0/simulator_node', report(500, 0, 500)),
                   (10.5, '/rig1/simulator_node', report(0, 0, 0)),
                   (12.0, '/rig0/simulator_node', report(1500, 3, 1490)),
                   (19.9, '/rig0/controller_node', {}),
                   (21.0, '/rig0/simulator_node', report(5500, 5, 5500, '0.5', '2.0'))]
    rig0 = node_figures(diagnostics, '/rig0', 10.0, 20.0)
    assert rig0 == {'samples': 5000, 'on_time_percent': pytest.approx(99.9),
                    'answered_percent': pytest.approx(100.0), 'round_trip_p50_ms': 0.5,
                    'round_trip_p99_ms': 2.0}
    assert node_figures(diagnostics, '/rig1', 10.0, 20.0) == {}  # one report: no interval


def test_the_table_has_a_row_per_mode_and_n_and_the_largest_held_of_each():
    def row(n, on_time):
        return {'rigs': n, 'on_time_percent_worst': on_time, 'missing_percent_worst': 0.0,
                'round_trip_p50_ms_worst': 0.5, 'round_trip_p99_ms_worst': 1.5,
                'cpu_percent_total': 30.0 * n}
    report = {'rate_hz': 500.0, 'on_time_required_percent': 99.9, 'modes': {
        'processes': {'largest_held': 1, 'rows': [row(1, 99.95), row(2, 98.0)]},
        'one_process': {'largest_held': 2, 'rows': [row(1, 100.0), row(2, 99.99)]}}}
    text = table(report)
    assert len([line for line in text.splitlines() if line.startswith(('processes ',
                                                                       'one_process '))]) == 4
    assert 'processes: largest N held at 500 Hz with >= 99.9 % on time: 1\n' in text
    assert text.endswith('one_process: largest N held at 500 Hz with >= 99.9 % on time: 2 '
                         '(none failed up to the largest N tried)')
