"""simulator_node in real time keeps plant time and stamps together under load.

Every joint_states sample is stamped with the wall time its plant time was due (core
sim/lockstep.py: absolute deadlines; a late tick integrates the samples it missed).  So with
two CPU hogs beside it, each received sample must be exactly the core simulation's sample at
the plant time its stamp names: the stamp differences are plant-time differences, sample for
sample, however late the process ran.
"""
import subprocess
import sys
import time

import numpy as np
import pytest

from repo_paths import CONFIG
from rotpend_ros.core.config import RigConfig
from rotpend_ros.testing.processes import NodeProcess, ros_env, wait_for
from rotpend_ros.testing.observer import Recorder

pytestmark = pytest.mark.hil  # simulator_node as a process, real time

#: released 0.8 rad from hanging, no controller: a swing the core simulation reproduces exactly
INITIAL = [0.0, np.pi - 0.8, 0.0, 0.0]
RUN_S = 6.0


def core_samples(cfg: RigConfig, n: int) -> np.ndarray:
    sim = cfg.plant_simulator()
    out = []
    for _ in range(n):
        sim.advance(0.0)
        out.append(sim.sample().position)
    return np.array(out)  # row k: plant time (k + 1) dt


def test_stamps_are_plant_time_sample_for_sample_with_cpu_hogs(ros_domain, tmp_path):
    values = {'simulator.initial_state': INITIAL}
    cfg = RigConfig.from_file(CONFIG / 'furuta.yaml', values)
    env = ros_env(None, ros_domain)
    hogs = [subprocess.Popen([sys.executable, '-c', 'while True: pass']) for _ in range(2)]
    observer = Recorder(domain_id=ros_domain)
    t_launch = time.monotonic()
    sim = NodeProcess([sys.executable, '-m', 'rotpend_ros.nodes.simulator_node', '--ros-args',
                       '--params-file', str(CONFIG / 'furuta.yaml'),
                       '-p', f'simulator.initial_state:={INITIAL}'], env,
                      tmp_path / 'simulator.log')
    try:
        assert wait_for(lambda: len(observer.data.state_t) > 10, 60.0), sim.output()
        assert wait_for(lambda: observer.data.state_t[-1] - observer.data.state_t[0] > RUN_S,
                        RUN_S + 30.0)
        with observer.lock:
            diag = {k: v for name, status in observer.data.diagnostics.items()
                    if 'simulator' in name for k, v in status.items()
                    if k in ('late_ticks', 'samples_caught_up', 'resyncs', 'sample_rate_hz')}
    finally:
        sim.stop()
        for hog in hogs:
            hog.kill()
            hog.wait()
        observer.close()
    with observer.lock:
        stamps = np.array(observer.data.state_t)
        positions = np.array(observer.data.position)
        rx = np.array(observer.data.state_rx)
    # The plant started after the launch and before the first sample arrived: discovery under
    # the hogs has taken several seconds (CI: beyond 2 s), so every plant time up to the first
    # arrival is a candidate for the first sample's.
    latest_first = int((rx[0] - t_launch) / cfg.dt) + 10
    reference = core_samples(cfg, latest_first + int(round((stamps[-1] - stamps[0]) / cfg.dt))
                             + 10)
    steps = np.round((stamps - stamps[0]) / cfg.dt).astype(int)
    # stamps fall on the sample grid ...
    assert np.max(np.abs((stamps - stamps[0]) / cfg.dt - steps)) < 0.01
    # ... and each sample is the plant at the time its stamp says: find the first one's plant
    # time (quantised angles repeat, so by the most matches over the first 500 samples)
    head = slice(0, 500)

    def matches(first):
        return int(np.sum(np.all(np.abs(positions[head] - reference[first + steps[head]])
                                 < 1e-9, axis=1)))

    first = max(range(0, latest_first), key=matches)
    # still swinging where the comparison starts (a pendulum at rest would match trivially)
    assert np.ptp(positions[head, 1]) > 0.1, first
    index = first + steps
    mismatched = np.flatnonzero(np.any(np.abs(positions - reference[index]) > 1e-9, axis=1))
    print(f'{len(stamps)} samples over {stamps[-1] - stamps[0]:.2f} s of stamps, '
          f'{np.ptp(rx):.2f} s received, the first at plant sample {first} '
          f'({rx[0] - t_launch:.2f} s after the launch); mismatched {len(mismatched)}; '
          f'diagnostics {diag}')
    assert len(mismatched) == 0, (mismatched[:10], stamps[mismatched[:3]] - stamps[0])
    # and the plant kept up with the wall clock: stamps span the time it ran
    assert (stamps[-1] - stamps[0]) == pytest.approx(rx[-1] - rx[0], abs=0.1)
