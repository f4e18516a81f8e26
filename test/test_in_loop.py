"""The in-loop law (core/rig/in_loop.py, ``driver.control: in_loop``) on recorded samples: the
controller the rig process unpickles gives, sample for sample, the commands and modes of
controller_node's law (node_forms.node_controller, with controller_node's ``missed`` for a gap
of the stamps), and applies controller_node's hardware/state rule; the schema refuses in_loop
without the rig process; the ring carries the law's set-point and mode."""
import pickle

import numpy as np
import pytest

from repo_paths import REPO
from rotpend_ros.core.config import RigConfig
from rotpend_ros.core.control.supervisor import Mode
from rotpend_ros.core.host import shm_ring as ring
from rotpend_ros.core.node_forms import node_controller, run_as_nodes
from rotpend_ros.core.rig.client import law_controller
from rotpend_ros.core.rig.in_loop import InLoopLaw, MODES
from rotpend_ros.core.schema import ConfigError

pytestmark = pytest.mark.unit
FURUTA = REPO / 'config' / 'furuta.yaml'
IN_LOOP = {'driver.io': 'process', 'driver.control': 'in_loop', 'timing.sample_rate_hz': 1000}


@pytest.fixture(scope='module')
def recorded():
    """A closed-loop run of the configured rig at 1 kHz (swing-up, catch, balance): the
    samples the law is replayed on."""
    cfg = RigConfig.from_file(FURUTA, IN_LOOP)
    return cfg, run_as_nodes(cfg, 8.0)


def controller_node_law(cfg, states, stamps):
    """What controller_node's on_state computes for each sample: missed(unseen) from the
    stamps' gap, then update(x, dt)."""
    law = node_controller(cfg)
    law.enable(True)
    volts, modes, last = [], [], None
    for x, t in zip(states, stamps):
        if last is not None and round((t - last) / cfg.dt) - 1 > 0:
            law.missed(round((t - last) / cfg.dt) - 1)
        last = t
        volts.append(law.update(x, cfg.dt))
        modes.append(law.mode.value)
    return volts, modes


def rig_law(cfg, states, stamps, driver_state='armed'):
    """The rig process's: the parent's controller through a pickle, InLoopLaw.step."""
    controller = pickle.loads(pickle.dumps(law_controller(cfg)))
    law = InLoopLaw(controller, cfg.dt)
    n = cfg.n_dof
    volts, modes = [], []
    for x, t in zip(states, stamps):
        volts.append(law.step(x[:n].tolist(), x[n:].tolist(), t, driver_state))
        modes.append(law.mode)
    return law, volts, modes


def test_mode_names_are_the_supervisors():
    assert MODES == tuple(m.value for m in Mode)


def test_the_rig_law_gives_controller_node_commands_on_recorded_samples(recorded):
    cfg, run = recorded
    states, stamps = run['measured'], run['t']
    assert 'balance' in set(run['mode']), 'the recorded run never balanced'
    keep = np.ones(len(stamps), bool)
    keep[1500:1504] = False  # four samples lost in swing-up: both see the gap
    keep[6000:6002] = False  # and two in balance
    states, stamps = states[keep], stamps[keep]
    want_volts, want_modes = controller_node_law(cfg, states, stamps)
    law, volts, modes = rig_law(cfg, states, stamps)
    assert modes == want_modes
    assert volts == want_volts  # the same floats, bit for bit
    assert law.counts['law_missed'] == 6 and law.counts['law_samples'] == len(stamps)
    assert 'balance' in modes and modes[-1] == 'balance'


def test_the_driver_leaving_armed_idles_the_law_until_its_own_enable(recorded):
    cfg, run = recorded
    n = cfg.n_dof
    law = InLoopLaw(law_controller(cfg), cfg.dt)
    assert law.mode == 'swing_up'  # controller.autostart, as controller_node starts
    x, t = run['measured'], run['t']
    law.step(x[0, :n], x[0, n:], t[0], 'disarmed')
    assert law.mode == 'swing_up'  # never armed yet: nothing to leave
    law.step(x[1, :n], x[1, n:], t[1], 'armed')
    assert law.step(x[2, :n], x[2, n:], t[2], 'fault') == 0.0
    assert law.mode == 'idle' and law.counts['law_idled_by_driver'] == 1
    law.step(x[3, :n], x[3, n:], t[3], 'armed')
    assert law.mode == 'idle'  # armed again: still idle until the controller's enable
    assert law.enable(True) == 'swing_up'
    assert law.step([0.0, float('nan')], [0.0, 0.0], t[4], 'armed') == 0.0
    assert law.mode == 'fault' and 'non-finite' in law.report()['law_fault_reason']


def test_a_retune_keeps_the_running_state(recorded):
    cfg, run = recorded
    law, _, _ = rig_law(cfg, run['measured'][:7000], run['t'][:7000])
    assert law.mode == 'balance'
    before = law.controller.arm_reference
    law.retune(pickle.loads(pickle.dumps(node_controller(
        RigConfig.from_file(FURUTA, {**IN_LOOP, 'controller.catch_deg': 15.0})))))
    assert law.mode == 'balance' and law.controller.params.catch_deg == 15.0
    assert law.controller.arm_reference == before and law.counts['law_retunes'] == 1


def test_in_loop_needs_the_rig_process():
    with pytest.raises(ConfigError, match="'driver.control'.*'driver.io'"):
        RigConfig.from_file(FURUTA, {'driver.control': 'in_loop'})
    with pytest.raises(ConfigError, match="'driver.control'"):
        RigConfig.from_file(FURUTA, {'driver.control': 'in-loop', 'driver.io': 'process'})


def test_the_ring_carries_the_set_point_and_the_mode():
    mem = ring.create(8)
    try:
        writer, reader = ring.RingWriter(mem), ring.RingReader(mem)
        writer.sample(1.0, 2.0, (0.1, 3.0), (0.2, 0.3), (0.0, 0.0), 1, -1.25, 3)
        writer.sample(1.1, 2.1, (0.1, 3.0), (0.2, 0.3), (0.0, 0.0), 1)
        first, second = reader.read()
        assert (first['command'], first['mode'], first['code']) == (-1.25, 3, 1)
        assert first['position'][:2] == (0.1, 3.0) and first['device_t'] == 2.0
        assert (second['command'], second['mode']) == (0.0, 0)
        ring.write_law(mem.slots['law'], b'x' * 1000)
        assert ring.read_law(mem.slots['law']) == b'x' * 1000
        with pytest.raises(ValueError, match='law slot'):
            ring.write_law(mem.slots['law'], b'x' * (ring.LAW_BYTES + 1))
    finally:
        mem.close()
