"""Parameter schema: every bad key or value is refused with a message naming it."""
import math

import pytest

from repo_paths import SHIPPED_CONFIGS
from rotpend_ros.core.config import RigConfig, read_params_file
from rotpend_ros.core.schema import ConfigError, flatten


@pytest.mark.parametrize('path', SHIPPED_CONFIGS, ids=lambda p: p.name)
def test_every_shipped_config_loads_and_designs(path):
    cfg = RigConfig.from_file(path)
    assert cfg.design().k_state.shape == (2 * cfg.n_dof,)


def test_unknown_key_is_named_with_its_neighbours():
    with pytest.raises(ConfigError, match=r"unknown parameter 'plant\.m22'.*plant\.m2"):
        RigConfig({'plant.m22': 1.0})


@pytest.mark.parametrize('key, value, message', [
    ('plant.m2', -1.0, r"'plant\.m2'.*out of range \[0\.0001, 100\.0\] kg"),
    ('timing.sample_rate_hz', 5.0, r"'timing\.sample_rate_hz'.*\[10\.0, 10000\.0\] Hz"),
    ('actuator.voltage_limit', math.inf, r"'actuator\.voltage_limit'.*not finite"),
    ('controller.executor', 'multi', r"'controller\.executor'.*one of 'events'"),
    ('plant.type', 'cartpole', r"'plant\.type'.*one of 'furuta'"),
    ('simulator.lockstep', 1, r"'simulator\.lockstep'.*true or false"),
    ('plant.m1', 'heavy', r"'plant\.m1'.*not \[0\.0, 100\.0\] kg"),
    ('simulator.initial_state', [0.0, 1.0], r"'simulator\.initial_state'.*needs 4 values"),
])
def test_bad_values_name_the_key_and_the_allowed_range(key, value, message):
    with pytest.raises(ConfigError, match=message):
        RigConfig({key: value})


def test_integers_are_accepted_for_floats_and_converted():
    cfg = RigConfig({'plant.m2': 1, 'timing.sample_rate_hz': 1000})
    assert isinstance(cfg.values['plant.m2'], float) and cfg.dt == pytest.approx(1e-3)


def test_ros_owned_parameters_are_ignored():
    RigConfig({'use_sim_time': True, 'qos_overrides./clock.subscription.depth': 1})


def test_params_file_sections_flatten_like_ros(tmp_path):
    path = tmp_path / 'p.yaml'
    path.write_text('/**:\n  ros__parameters:\n    plant: {m2: 0.2}\n'
                    'controller_node:\n  ros__parameters:\n    controller: {r_weight: 2.0}\n')
    assert read_params_file(path) == {'plant.m2': 0.2, 'controller.r_weight': 2.0}
    assert flatten({'a': {'b': {'c': 1}}}) == {'a.b.c': 1}


def test_a_file_without_ros_parameters_is_refused(tmp_path):
    path = tmp_path / 'p.yaml'
    path.write_text('plant:\n  m2: 0.2\n')
    with pytest.raises(ConfigError, match='ros__parameters'):
        read_params_file(path)
