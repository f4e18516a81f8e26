"""identify_study's per-parameter tally (the 20-rig figure in the README)."""
import pytest

from rotpend_ros.core.identification.study import OFF_MODEL, StudyRow
from rotpend_ros.tools.identify_study import spread, tolerance

pytestmark = pytest.mark.unit


def row(seed, scale):
    truth = {k: 1.0 for k in OFF_MODEL}
    return StudyRow(seed, truth, {k: scale.get(k, 1.0) for k in OFF_MODEL}, 2.0, 2.0)


def test_spread_counts_seeds_within_each_tolerance_and_sums_arm_and_motor_friction():
    assert tolerance('plant.i2x') == 0.05 and tolerance('arm + motor Coulomb') == 0.2
    rows = [row(0, {'plant.i2x': 1.04, 'plant.pendulum_coulomb': 1.3}),
            row(1, {'plant.i2x': 0.94, 'plant.arm_coulomb': 1.5, 'plant.motor_coulomb': 0.7}),
            StudyRow(2, {k: 1.0 for k in OFF_MODEL}, {}, None, None, 'failed')]
    lines = {line.split(' |')[0]: line for line in spread(rows)[2:]}
    assert lines['| `plant.i2x` (+-5 %)'].endswith('| 1/3 | -6.0 % |')
    assert lines['| `plant.pendulum_coulomb` (+-20 %)'].endswith('| 1/3 | +30.0 % |')
    # (1.5 + 0.7) / 2: the sum is off by +10 %, inside 20 %
    assert lines['| `arm + motor Coulomb` (+-20 %)'].endswith('| 2/3 | +10.0 % |')
    assert not any('plant.m2' in line for line in lines)  # measured, not fitted
