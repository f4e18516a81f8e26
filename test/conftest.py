"""Shared fixtures: a leak check for tests that open ports, threads and processes."""
import os
import subprocess
import threading
import time

import pytest


#: every test carries exactly one of these (registered in setup.cfg); ``make test-fast`` runs
#: ``unit``, ``make test`` the pure tiers on both cores, then the others one at a time
TIERS = ('unit', 'slow', 'process', 'hil', 'dds', 'netns')
#: tiers whose tests never start a process (the guard below proves it)
PURE_TIERS = ('unit', 'slow')


#: the modules whose tests take minutes, started first: the parallel phase hands a worker the
#: next module when it is done with one, so a long module started last is a tail both wait on
LONG_MODULES = ('test_identify_over_topics.py', 'test_identify_tools.py',
                'test_planned_swing_up.py', 'test_identification.py', 'test_docs.py')


def pytest_collection_modifyitems(config, items):
    """Fail the collection when a test has no tier marker or more than one; the long modules
    first (each module's own order kept)."""
    rank = {name: i for i, name in enumerate(LONG_MODULES)}
    items.sort(key=lambda item: rank.get(item.path.name, len(rank)))
    bad = []
    for item in items:
        tiers = sorted({m.name for m in item.iter_markers() if m.name in TIERS})
        if len(tiers) != 1:
            bad.append(f'{item.nodeid}: {tiers or "no tier"}')
    if bad:
        raise pytest.UsageError('every test needs exactly one tier marker of '
                                f'{", ".join(TIERS)}:\n  ' + '\n  '.join(bad))


class ProcessStarted(AssertionError):
    """A test of a pure tier tried to start a child process."""


@pytest.fixture(autouse=True)
def _pure_tiers_start_no_process(request, monkeypatch):
    """unit and slow tests run in the pytest process only: starting a child (subprocess,
    multiprocessing, os.fork) fails the test, so ``make test-fast`` provably starts none."""
    if request.node.get_closest_marker('unit') is None and \
            request.node.get_closest_marker('slow') is None:
        return

    def refuse(*args, **kwargs):
        raise ProcessStarted(f'{request.node.nodeid} is marked {PURE_TIERS} but starts a '
                             'process: mark it process (or hil, dds, netns)')
    monkeypatch.setattr(subprocess.Popen, '_execute_child', refuse)
    monkeypatch.setattr(os, 'fork', refuse)
    monkeypatch.setattr(os, 'posix_spawn', refuse)
    monkeypatch.setattr(os, 'posix_spawnp', refuse)


def _open_fds() -> set[str]:
    return set(os.listdir('/proc/self/fd'))


@pytest.fixture
def no_leaks():
    """Fail the test if it leaves threads or file descriptors behind."""
    threads, fds = set(threading.enumerate()), _open_fds()
    yield
    deadline = time.monotonic() + 2.0  # a joined thread may take a moment to leave the list
    while set(threading.enumerate()) - threads and time.monotonic() < deadline:
        time.sleep(0.01)
    assert set(threading.enumerate()) - threads == set(), 'threads left running'
    assert _open_fds() - fds == set(), 'file descriptors left open'


# --- ROS process tests: one colcon build per pytest run, one DDS domain per test -------------
import itertools  # noqa: E402
import pathlib  # noqa: E402
import sys  # noqa: E402

from repo_paths import REPO  # noqa: E402

_DOMAINS = itertools.count()
#: DDS domains per pytest process: make test runs the real-time phase (no xdist worker) beside
#: the parallel one's two workers (gw0, gw1), each in a band of its own, so no two tests that
#: run at the same time share a domain; within a band the pid spreads unrelated runs.
DOMAIN_BAND = 66


def _domain(index: int) -> int:
    worker = os.environ.get('PYTEST_XDIST_WORKER', '')
    band = 1 + int(worker[2:]) if worker.startswith('gw') else 0
    return 1 + DOMAIN_BAND * (band % 3) + (os.getpid() * 7 + index) % DOMAIN_BAND


# A test without ros_domain that still meets DDS stays in this process's band too.
os.environ.setdefault('ROS_DOMAIN_ID', str(_domain(DOMAIN_BAND - 1)))


@pytest.fixture
def host_stalls(tmp_path):
    """The host's own stalls over the test (tools/host_latency.StallMeter: one SCHED_FIFO 99
    probe per CPU): a test that bounds a latency on the wire allows the software's bound plus
    the time the host stalled inside the interval (this VM is descheduled
    for up to ~100 ms, and a 2 ms-period promise cannot hold through that)."""
    from rotpend_ros.benchmarks.host_latency import StallMeter
    meter = StallMeter(tmp_path / 'host_probes')
    assert meter.ready, 'the host probes did not start'
    yield meter
    meter.close()


# package: test/ is one directory, so this is the whole run (each xdist worker its own)
@pytest.fixture(scope='package')
def installed(tmp_path_factory):
    """A colcon install tree of this checkout: ``ROTPEND_TEST_INSTALL`` where the caller built
    one (``make test`` uses ``make build``'s, shared by both phases and every xdist worker),
    else a colcon build in a temporary workspace; returns the install base."""
    given = os.environ.get('ROTPEND_TEST_INSTALL')
    if given:
        install = pathlib.Path(given)
        assert (install / 'rotpend_ros' / 'lib' / 'rotpend_ros' / 'simulator_node').exists(), \
            f'ROTPEND_TEST_INSTALL={given} holds no colcon install of rotpend_ros'
        return install
    ws = tmp_path_factory.mktemp('colcon_ws')
    bindir = pathlib.Path(sys.executable).parent
    env = dict(os.environ, PATH=f'{bindir}{os.pathsep}{os.environ.get("PATH", "")}')
    out = subprocess.run(
        [str(bindir / 'colcon'), '--log-base', str(ws / 'log'), 'build', '--base-paths',
         str(REPO), '--build-base', str(ws / 'build'), '--install-base', str(ws / 'install')],
        cwd=ws, env=env, capture_output=True, text=True, timeout=600)
    assert out.returncode == 0, out.stdout + out.stderr
    # numba compiles the nodes' kernels once per tree (seconds), then loads them from its
    # cache beside the installed sources: compile now, not inside the first test's nodes.
    site = next((ws / 'install').glob('rotpend_ros/lib/python3*/site-packages'))
    warm = subprocess.run(
        [sys.executable, '-P', '-c', 'from rotpend_ros.core.compiled import kernels; '
         'kernels.warm_up(); print(kernels.__file__)'],
        cwd=ws, env={**env, 'PYTHONPATH': str(site)}, capture_output=True, text=True,
        timeout=600)
    assert warm.returncode == 0 and str(site) in warm.stdout, warm.stdout + warm.stderr
    return ws / 'install'


@pytest.fixture(scope='package', autouse=True)
def compiled_kernels():
    """The source tree's numba kernels compiled (or loaded) once, before any test starts a
    node from this checkout."""
    from rotpend_ros.core.compiled import kernels
    kernels.warm_up()


@pytest.fixture
def ros_domain(monkeypatch):
    """A DDS domain of this test's own, localhost discovery only (also for in-test nodes)."""
    domain = _domain(next(_DOMAINS))
    monkeypatch.setenv('ROS_DOMAIN_ID', str(domain))
    monkeypatch.setenv('ROS_AUTOMATIC_DISCOVERY_RANGE', 'LOCALHOST')
    return domain
