"""One commander: a receiver follows one publisher at a time, and the driver arms only for a
live one (DESIGN.md: One commander)."""
import os

import numpy as np
import pytest

from repo_paths import REPO
from rotpend_ros.core.command.commander import CommanderGate
from rotpend_ros.core.config import RigConfig
from rotpend_ros.core.wire import Feedback, Status

A, B = b'a' * 16, b'b' * 16


@pytest.mark.unit
def test_the_first_publisher_commands_and_another_is_refused_and_counted():
    gate = CommanderGate(hold_s=0.5)
    assert gate.admit(A, 0.0) == (True, False)
    assert gate.admit(B, 0.01) == (False, True), 'refused, the first refusal'
    assert gate.admit(B, 0.02) == (False, False), 'refused again, reported once'
    assert gate.admit(A, 0.03) == (True, False)
    assert gate.refused == {B: 2} and gate.refused_total == 2 and gate.commander == A


@pytest.mark.unit
def test_hand_over_and_silence_give_the_next_publisher_the_rig():
    gate = CommanderGate(hold_s=0.5)
    gate.admit(A, 0.0)
    gate.hand_over()  # enable / reset
    assert gate.admit(B, 0.1) == (True, False) and gate.commander == B
    assert gate.admit(A, 0.2)[0] is False
    assert gate.admit(A, 0.61)[0] is True, 'B silent for more than hold_s'
    assert gate.handovers == 3 and gate.recent(0.7, 0.1) and not gate.recent(0.9, 0.1)


def _calibrated_driver():
    cfg = RigConfig.from_file(os.path.join(REPO, 'config', 'furuta.yaml'),
                              {'driver.calibration_rest_s': 0.0})
    drv = cfg.driver_core()
    drv.on_feedback(Feedback(0, (0, 0), Status(0), None, 0), 0.0)
    return drv


@pytest.mark.unit
def test_enable_is_refused_without_a_command_within_the_watchdog():
    drv = _calibrated_driver()
    ok, why = drv.enable(True, 0.01)
    assert not ok and 'no motor_command' in why and 'controller_node' in why
    drv.on_command(0.0, 0.02)
    timeout = drv.params.watchdog_timeout
    ok, why = drv.enable(True, 0.02 + timeout + 0.001)
    assert not ok and drv.counters.enables_refused == 2, 'the last command too old'
    drv.on_command(float('nan'), 0.2)
    assert not drv.enable(True, 0.2)[0], 'a refused NaN is no live commander'
    drv.on_command(1.0, 0.3)
    assert drv.enable(True, 0.3) == (True, 'armed') and np.isclose(drv.volts, 1.0)


@pytest.mark.dds
@pytest.mark.timeout(180)
def test_a_second_controller_is_refused_counted_reported_once_and_the_rig_follows_the_first(
        installed, ros_domain, tmp_path):
    """controller_b (idle: 0 V every sample, enough to drop the pendulum in a second if it
    were followed) starts while controller_node balances."""
    from rotpend_ros.testing.observer import Recorder
    from rotpend_ros.testing.processes import executable, installed_config, NodeProcess, ros_env
    from test_nodes_dds import balanced_for, start
    sim = start(installed, ros_domain, 'simulator_node', tmp_path)
    first = start(installed, ros_domain, 'controller_node', tmp_path,
                  'controller.autostart:=false')
    procs = [sim, first]
    try:
        with Recorder() as rec:
            rec.wait_for(lambda r: len(r.data.command) > 20 and r.data.modes, 60,
                         'commands flowing and the latched controller/mode')
            assert rec.reset_simulator().success and rec.enable_controller(True).success
            rec.wait_for(lambda r: balanced_for(r, 1.0), 60, 'a balance')
            second = NodeProcess(
                [str(executable(installed, 'controller_node')), '--ros-args', '--params-file',
                 str(installed_config(installed, 'furuta')), '-p', 'controller.autostart:=false',
                 '-r', '__node:=controller_b', '-r', 'controller/mode:=controller_b/mode',
                 '-r', 'enable:=controller_b/enable'],
                ros_env(installed, ros_domain), tmp_path / 'controller_b.log')
            procs.append(second)
            rec.wait_for(lambda r: int(r.diagnostics_of('simulator_node').get(
                'commands_from_other_publishers', 0)) > 500, 60,
                "500 of controller_b's commands refused")
            assert balanced_for(rec, 2.0), 'the rig follows controller_node'
            diag = rec.diagnostics_of('simulator_node')
    finally:
        codes = [p.stop() for p in procs]
    assert codes == [0] * len(procs), [p.output() for p in procs]
    assert diag['commander'] == '/controller_node', diag
    warnings = [line for line in sim.output().splitlines()
                if 'refused' in line and 'one commander' in line]
    assert len(warnings) == 1 and '/controller_b' in warnings[0], warnings


@pytest.mark.unit
def test_late_samples_warn_once_when_their_share_rises_over_the_threshold():
    from rotpend_ros.core.stats import LATE_WARN_FRACTION, LateShare
    share = LateShare(interval_s=60.0)
    assert LATE_WARN_FRACTION == 0.05
    assert share.update(4, 500, 0.0) == '' and share.fraction == pytest.approx(0.008)
    assert share.update(4 + 50, 1000, 1.0) == 'rose' and share.above, '10 % late'
    assert share.update(54 + 40, 1500, 2.0) == '', 'still above: no second WARN'
    assert share.update(94 + 20, 2000, 3.0) == '', '4 %: under the threshold, over half of it'
    assert share.update(114, 2000, 4.0) == '' and share.above, 'no samples: nothing either way'
    assert share.update(114 + 5, 2500, 5.0) == 'fell' and not share.above
    assert 'late' in share.text('samples') and '2.5%' in share.text('samples')
    # A busy host flickers around the threshold: one WARN a minute, silent rises counted.
    assert share.update(119 + 50, 3000, 6.0) == '' and share.above and share.rises == 2
    assert share.update(169, 3500, 7.0) == '' and not share.above, 'its fall is silent too'
    assert share.update(169 + 50, 4000, 62.0) == 'rose' and share.rises == 3
