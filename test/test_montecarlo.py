"""The Monte-Carlo study tool (the full 50-draw study is `make montecarlo`, see README)."""
import json

import numpy as np

import pytest

from repo_paths import CONFIG
from rotpend_ros.core.config import RigConfig
from rotpend_ros.core.studies.montecarlo import perturbed_values
from rotpend_ros.tools import montecarlo


@pytest.mark.unit
def test_perturbations_are_seeded_and_within_the_spread():
    cfg = RigConfig.from_file(CONFIG / 'furuta.yaml')
    a = perturbed_values(cfg, np.random.default_rng(5), 0.2)
    b = perturbed_values(cfg, np.random.default_rng(5), 0.2)
    assert a == b
    assert 'plant.m2' in a and 'actuator.k_t' in a and 'plant.g' not in a
    assert all(0.8 <= f <= 1.2 for f in a.values())


@pytest.mark.slow
def test_zero_spread_draws_all_succeed_and_the_tool_prints_json(capsys):
    assert montecarlo.main(['--draws', '2', '--spread', '0', '--rate', '500',
                            '--duration', '9', '--workers', '1']) == 0
    result = json.loads(capsys.readouterr().out.strip().splitlines()[-1])
    assert result['draws'] == 2 and result['success_rate_eventually'] == 1.0


@pytest.mark.unit
def test_the_batched_study_gives_the_same_verdicts(capsys):
    args = ['--draws', '2', '--spread', '0', '--rate', '500', '--duration', '9']
    assert montecarlo.main(args + ['--batched']) == 0
    result = json.loads(capsys.readouterr().out.strip().splitlines()[-1])
    assert result['draws'] == 2 and result['success_rate_eventually'] == 1.0
