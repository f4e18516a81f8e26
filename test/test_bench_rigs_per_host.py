"""bench_rigs_per_host (the figures are a benchmark's, never a test's): it refuses a loaded
host, and its per-rig figures come from each simulator_node's diagnostics as documented."""
import pytest

from rotpend_ros.benchmarks.bench_rigs_per_host import main, node_figures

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
