"""`make bench --quick` (rotpend_ros/benchmarks/bench.py) runs: figures printed and written,
none asserted."""
import json
import os
import subprocess
import sys
import pytest

from repo_paths import REPO
from rotpend_ros.benchmarks import bench


@pytest.mark.dds
def test_bench_quick_prints_the_table_and_writes_json_and_png(installed, ros_domain, tmp_path):
    """What `make bench BENCH_ARGS=--quick` runs, as its own process."""
    out, png = tmp_path / 'bench.json', tmp_path / 'bench.png'
    env = dict(os.environ, PYTHONPATH=str(REPO))
    done = subprocess.run([sys.executable, '-m', 'rotpend_ros.benchmarks.bench', '--quick',
                           '--install', str(installed), '--out', str(out), '--png', str(png)],
                          cwd=REPO, env=env, capture_output=True, text=True, timeout=240)
    assert done.returncode == 0, done.stdout + done.stderr
    text = done.stdout
    for row in ('baseline@1000', 'sim@1000', 'lockstep@1000: ', 'furuta@1000 fast',
                'Monte-Carlo (furuta', 'simulated rigs per host', 'one_process: largest N'):
        assert row in text
    results = json.loads(out.read_text())
    assert set(results['paths']) == {'baseline@1000', 'sim@1000', 'lockstep@1000'}
    for key in ('baseline@1000', 'sim@1000'):
        r = results['paths'][key]
        assert r['received'] > 0 and r['achieved_rate_hz'] > 0
        assert r['inner_round_trip']['p50_ms'] > 0
        assert all(code == 0 for code in r['exit_codes'].values()), r['exit_codes']
        assert set(r['cpu_percent']) >= ({'ping', 'pong'} if key.startswith('baseline')
                                         else {'simulator', 'controller'})
    assert results['paths']['lockstep@1000']['samples_per_s'] > 0
    rigs = results['rigs_per_host']  # quick: N = 1 in one rigs_node
    (row,) = rigs['modes']['one_process']['rows']
    assert row['rigs'] == 1 and row['processes'] == 1 and row['exit_codes'] == {'rigs_node': 0}
    assert row['per_rig']['/rig0']['node']['samples'] > 0
    core = results['core']
    assert core['furuta@1000']['fast']['simulator_sample']['p50_us'] > 0
    assert core['montecarlo']['batched_draws'] == 10
    assert png.stat().st_size > 0


@pytest.mark.unit
def test_bench_without_an_install_is_a_one_line_error(tmp_path, capsys):
    assert bench.main(['--install', str(tmp_path / 'nothing')]) == 1
    err = capsys.readouterr().err
    assert 'no rotpend_ros install' in err and 'Traceback' not in err


@pytest.mark.unit
def test_driver_paths_take_the_rate_from_a_params_file_even_if_the_rig_file_sets_none(tmp_path):
    # The hardware set config/furuta.yaml + config/furuta_rig.yaml carries no timing section
    # (the schema default applies), which once made the full bench crash on its first driver
    # path; the layered files are written as one.
    from repo_paths import CONFIG, layers
    from rotpend_ros.core.config import read_params_files, RigConfig
    files = layers(CONFIG / 'furuta_rig.yaml')
    assert [p.name for p in files] == ['furuta.yaml', 'furuta_rig.yaml']
    assert 'timing.sample_rate_hz' not in read_params_files(files)
    out = bench.params_at_rate(files, 1000.0, tmp_path / 'rig_1k.yaml')
    loaded = RigConfig.from_file(out)
    assert loaded.values['timing.sample_rate_hz'] == 1000.0
    layered = RigConfig.from_files(files).values
    assert layered['driver.port'] == '/dev/ttyUSB0'  # the hardware file's, carried over
    assert {k: v for k, v in loaded.values.items() if k != 'timing.sample_rate_hz'} == {
        k: v for k, v in layered.items() if k != 'timing.sample_rate_hz'}
    one = bench.params_at_rate(files[0], 1000.0, tmp_path / 'furuta_1k.yaml')  # one file
    assert RigConfig.from_file(one).values == RigConfig.from_file(files[0], {
        'timing.sample_rate_hz': 1000.0}).values


@pytest.mark.unit
def test_a_counter_reset_inside_the_window_does_not_count():
    """The simulator's reset zeroes its samples counter: the rate is taken after it."""
    diag = [(0.0, '/simulator_node', {'samples': '9000'}),
            (1.0, '/simulator_node', {'samples': '9500'}),
            (1.2, '/controller_node', {'samples': '3'}),
            (2.0, '/simulator_node', {'samples': '400'}),
            (3.0, '/simulator_node', {'samples': '900'}),
            (4.0, '/simulator_node', {'samples': '1400'})]
    assert bench.counter_rate(diag, 'simulator_node', 'samples', 1.0, 4.0) == 500.0
    assert bench.counter_rate(diag[:3], 'simulator_node', 'samples', 0.0, 1.0) == 500.0
    assert bench.counter_rate(diag[:1], 'simulator_node', 'samples', 0.0, 1.0) is None
