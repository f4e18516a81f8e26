"""The studies' draws on a Dask cluster give the local pool's results draw for draw: on a local
cluster in this process, on a scheduler and workers as separate processes on loopback, and when
a worker is SIGKILLed mid-run (its draws are re-run elsewhere)."""
import json
import threading

import pytest

from rotpend_ros.core.config import read_params_file
from rotpend_ros.core.score.cases import make_cases
from rotpend_ros.core.score.presets import read_presets
from rotpend_ros.core.score.runner import run_cases
from rotpend_ros.core.studies.executor import Executor, ExecutorError, Progress, SCHEDULER_ENV
from rotpend_ros.testing.dask_cluster import free_port
from rotpend_ros.core.studies.montecarlo import monte_carlo
from rotpend_ros.core.config import RigConfig
from rotpend_ros.ros.paths import config_file
from rotpend_ros.tools import score as score_tool

VALUES = read_params_file(config_file('furuta.yaml'))
PRESETS = read_presets(config_file('controllers'))


def cases(draws: int, duration: float = 1.0):
    """A robust controller's nominal run and ``draws`` model draws, ``duration`` s each."""
    return make_cases(VALUES, {'robust': PRESETS['robust']}, ['model_20'], draws, 3, duration,
                      duration)


def as_json(outcomes) -> str:
    """Every figure of every run, in order, as the score tool writes them."""
    return json.dumps([[o.controller, o.condition, o.draw, o.performance.as_dict()]
                       for o in outcomes])


LOCAL = {}


def local(draws: int) -> str:
    """The local pool's results (this process, computed once per size)."""
    if draws not in LOCAL:
        LOCAL[draws] = as_json(run_cases(cases(draws), Executor(workers=1, progress=False)))
    return LOCAL[draws]


@pytest.mark.unit
def test_progress_counts_draws_rate_and_eta():
    class Lines(list):
        def write(self, text):
            self.append(text)

        def flush(self):
            pass

    out = Lines()
    progress = Progress('score', 4, out, interval_s=1e9)
    progress.start -= 10.0  # ten seconds ago
    progress.step()  # the first line at once, then none until the interval or the last draw
    progress.step()
    assert ''.join(out).startswith('score: 1/4 draws, 0.10 draws/s, ETA 30 s')
    progress.step()
    progress.step()
    lines = ''.join(out).splitlines()
    assert len(lines) == 2 and lines[1].startswith('score: 4/4 draws, 0.40 draws/s, ETA 0 s')


@pytest.mark.process  # a local cluster in this process still runs `uname` (platform)
def test_a_local_cluster_gives_the_local_pools_json(tmp_path, monkeypatch):
    import distributed
    with distributed.LocalCluster(n_workers=2, threads_per_worker=1, processes=False,
                                  dashboard_address=None) as cluster:
        on_cluster = run_cases(cases(3), Executor(scheduler=cluster.scheduler_address,
                                                  progress=False))
        assert as_json(on_cluster) == local(3)
        # the tool reaches the cluster through the environment variable as well
        monkeypatch.setenv(SCHEDULER_ENV, cluster.scheduler_address)
        args = ['--controller', 'robust', '--condition', 'model_5', '--draws', '2',
                '--duration', '1', '--nominal-duration', '1']
        assert score_tool.main(args + ['--out', str(tmp_path / 'dask.json')]) == 0
    monkeypatch.delenv(SCHEDULER_ENV)
    assert score_tool.main(args + ['--workers', '1', '--out', str(tmp_path / 'local.json')]) == 0

    def report(name):
        data = json.loads((tmp_path / name).read_text())
        data.pop('wall_s')
        return data
    assert report('dask.json') == report('local.json')
    assert len(report('local.json')['runs']['furuta']) == 3


@pytest.mark.process  # the client's platform query runs `uname`
def test_a_scheduler_out_of_reach_is_a_one_line_error(tmp_path, capsys):
    port = free_port()  # nothing listens there
    address = f'tcp://127.0.0.1:{port}'
    with pytest.raises(ExecutorError, match=f"cannot reach the Dask scheduler '{address}'"):
        Executor(scheduler=address, connect_timeout_s=1.0).map(abs, [1])
    assert score_tool.main(['--scheduler', address, '--connect-timeout', '1', '--controller',
                            'robust', '--condition', 'model_5', '--draws', '1',
                            '--out', str(tmp_path / 's.json')]) == 1
    err = capsys.readouterr().err
    assert 'score: cannot reach the Dask scheduler' in err and 'Traceback' not in err


@pytest.fixture(scope='module')
def cluster(tmp_path_factory):
    """`dask scheduler` and two `dask worker` processes on 127.0.0.1, stopped after the
    module (its last test kills one)."""
    from rotpend_ros.testing.dask_cluster import DaskCluster
    with DaskCluster(tmp_path_factory.mktemp('dask'), workers=2) as running:
        yield running
    assert not any(p.running for p in [running.scheduler, *running.workers])


@pytest.mark.process
def test_separate_scheduler_and_worker_processes_give_the_same_json(cluster):
    on_cluster = run_cases(cases(3), Executor(scheduler=cluster.address, progress=False))
    assert as_json(on_cluster) == local(3)
    cfg = RigConfig.from_file(config_file('furuta.yaml'), {'timing.sample_rate_hz': 500.0})
    study = dict(cfg=cfg, draws=2, spread=0.2, seed=1, duration=1.0)
    assert (monte_carlo(**study, executor=Executor(scheduler=cluster.address, progress=False))
            == monte_carlo(**study, executor=Executor(workers=1, progress=False)))


@pytest.mark.process
def test_a_worker_killed_mid_run_loses_no_draw(cluster):
    from distributed import Client
    from rotpend_ros.testing.processes import wait_for
    result = {}
    run = threading.Thread(target=lambda: result.update(outcomes=run_cases(
        cases(10), Executor(scheduler=cluster.address, progress=False))))
    run.start()
    victim = cluster.workers[0]
    with Client(cluster.address, timeout='10s') as client:
        workers = client.scheduler_info(n_workers=-1)['workers']
        address = next(a for a, w in workers.items() if w['name'] == 'worker-0')

        def busy():
            return bool(client.processing().get(address))
        # the victim holds a task when it dies, and the run has tasks left
        assert wait_for(busy, 60.0, 0.05)
        alive = run.is_alive()
        cluster.kill_worker(0)
    run.join(120.0)
    assert alive and not run.is_alive() and not victim.running
    assert as_json(result['outcomes']) == local(10)
