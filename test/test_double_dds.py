"""Both double pendulums through the same nodes and topics as the Furuta pendulum."""
import math

import numpy as np
import pytest

from rotpend_ros.core.config import RigConfig
from rotpend_ros.core.wrapping import wrap_angle
from rotpend_ros.core.node_forms import run_as_nodes
from rotpend_ros.testing.processes import installed_config
from rotpend_ros.testing.observer import Recorder
from test_nodes_dds import DETERMINISTIC, start, swing_up_over_dds

pytestmark = [pytest.mark.timeout(240), pytest.mark.dds]

# parallel pendulum 1 at 5 deg with pendulum 2 hanging; serial both rods at 3 deg.
# The parallel rig runs with the stronger motor: paper 000's own cannot balance within its
# voltage limit (analyze reports it).
TILTS = {
    'double_parallel_strong': [0.0, math.radians(5.0), math.pi],
    'double_serial': [0.0, math.radians(3.0), math.radians(3.0)],
}


@pytest.mark.parametrize('plant', sorted(TILTS))
def test_balance_from_a_tilt_over_dds_stays_within_1_deg_for_10_s(
        installed, ros_domain, tmp_path, plant):
    config = installed_config(installed, plant)
    cfg = RigConfig.from_file(config)
    x0 = TILTS[plant] + [0.0, 0.0, 0.0]
    params = DETERMINISTIC + (f"simulator.initial_state:=[{','.join(map(str, x0))}]",)
    procs = [start(installed, ros_domain, 'simulator_node', tmp_path, *params, config=config),
             start(installed, ros_domain, 'controller_node', tmp_path, *params, config=config)]
    try:
        with Recorder() as rec:
            rec.wait_for(lambda r: len(r.data.state_t) > 0 and r.data.state_t[-1] > 13.0,
                         180, '13 s of simulated balance')
            # Lockstep runs faster than real time: wait for the 1 Hz diagnostics that cover
            # the run, not the ones (if any) from before it.
            rec.wait_for(lambda r: float(r.diagnostics_of('simulator_node').get(
                'sim_time_s', 0.0)) > 13.0, 10, 'simulator diagnostics after the run')
            data = rec.data
            sim_diag = rec.diagnostics_of('simulator_node')
    finally:
        codes = [p.stop() for p in procs]
    assert codes == [0, 0], [p.output() for p in procs]
    assert data.names == ['arm', 'pendulum1', 'pendulum2']
    t = np.asarray(data.state_t)
    position = np.asarray(data.position)
    errors = np.degrees(np.abs(wrap_angle(position[:, 1:] - cfg.target())))
    window = (t > 3.0) & (t <= 13.0)  # settled from the tilt, then 10 s of samples
    assert window.sum() > 1000
    assert errors[window].max() < 1.0, errors[window].max()
    assert set(data.mode_at_state[-100:]) == {'balance'}
    # The simulator held the tilt until the controller answered, and no sample timed out:
    # the trajectory is the core simulation's (same quantised readings, bit for bit) with
    # the nodes' own rig and controller forms (compiled by default).
    assert sim_diag['lockstep_timeouts'] == '0', sim_diag
    core = run_as_nodes(cfg, 13.5, np.asarray(x0))
    steps = np.rint(t / cfg.dt).astype(int)
    keep = steps < len(core['t'])
    np.testing.assert_array_equal(position[keep], core['measured'][steps[keep], :3])


def test_parallel_swing_up_over_dds(installed, ros_domain, tmp_path):
    config = installed_config(installed, 'double_parallel_strong')
    data, _ = swing_up_over_dds(installed, ros_domain, tmp_path, *DETERMINISTIC,
                                config=config, target=RigConfig.from_file(config).target())
    assert data.names == ['arm', 'pendulum1', 'pendulum2']
