"""Parameter schema: every bad key or value is refused with a message naming it."""
import math
import re

import pytest

from repo_paths import CONFIG, layers, SHIPPED_CONFIGS
from rotpend_ros.core.config import RigConfig, read_params_file
from rotpend_ros.core.schema import ConfigError, flatten

pytestmark = pytest.mark.unit


@pytest.mark.parametrize('path', SHIPPED_CONFIGS, ids=lambda p: p.name)
def test_every_shipped_config_loads_and_designs(path):
    cfg = RigConfig.from_files(layers(path))  # a hardware file on its rig's
    assert cfg.design().k_state.shape == (2 * cfg.n_dof,)


def test_from_files_applies_files_in_order_then_the_overrides(tmp_path):
    first, second = tmp_path / 'first.yaml', tmp_path / 'second.yaml'
    first.write_text('/**:\n  ros__parameters:\n    plant: {m2: 0.2, l21: 0.15}\n'
                     '    controller: {r_weight: 2.0}\n')
    second.write_text('/**:\n  ros__parameters:\n    plant: {m2: 0.3}\n'
                      '    driver: {port: /dev/ttyACM0}\n')
    cfg = RigConfig.from_files([first, second], {'controller.r_weight': 3.0})
    assert (cfg.values['plant.m2'], cfg.values['plant.l21']) == (0.3, 0.15)  # later file wins
    assert cfg.values['driver.port'] == '/dev/ttyACM0'
    assert cfg.values['controller.r_weight'] == 3.0  # overrides last
    assert RigConfig.from_files([second, first]).values['plant.m2'] == 0.2
    assert RigConfig.from_files([first]).values == RigConfig.from_file(first).values
    assert RigConfig.from_files(first).values == RigConfig.from_file(first).values
    assert (RigConfig.from_file(first, {'plant.m2': 0.4}).values
            == RigConfig.from_files([first], {'plant.m2': 0.4}).values)


def test_the_hardware_file_carries_only_what_the_hardware_adds():
    """config/furuta_rig.yaml: one home per fact, no key of furuta.yaml repeated; it adds
    the driver section."""
    rig, hardware = layers(CONFIG / 'furuta_rig.yaml')
    base, added = read_params_file(rig), read_params_file(hardware)
    assert not set(base) & set(added), set(base) & set(added)
    assert added and all(key.startswith('driver.') for key in added), added
    assert not any(key.startswith('driver.') for key in base)


def test_unknown_key_is_named_with_its_neighbours():
    with pytest.raises(ConfigError, match=r"unknown parameter 'plant\.m22'.*plant\.m2"):
        RigConfig({'plant.m22': 1.0})


@pytest.mark.parametrize('key, closest', [
    ('controller.q_wieghts', 'controller.q_weights'),
    ('timing.sample_rate', 'timing.sample_rate_hz'),
    ('driver.watchdog_timout', 'driver.watchdog_timeout')])
def test_a_misspelt_key_gets_the_closest_one_suggested(key, closest):
    with pytest.raises(ConfigError, match=rf"did you mean '{re.escape(closest)}'"):
        RigConfig({key: 1.0})


@pytest.mark.parametrize('key, value, message', [
    ('plant.m2', -1.0, r"'plant\.m2'.*out of range \[0\.0001, 100\.0\] kg"),
    ('timing.sample_rate_hz', 5.0, r"'timing\.sample_rate_hz'.*\[10\.0, 10000\.0\] Hz"),
    ('actuator.voltage_limit', math.inf, r"'actuator\.voltage_limit'.*not finite"),
    ('controller.executor', 'multi', r"'controller\.executor'.*one of 'events'"),
    ('plant.type', 'cartpole', r"'plant\.type'.*one of 'furuta'"),
    ('simulator.lockstep', 1, r"'simulator\.lockstep'.*true or false"),
    ('plant.m1', 'heavy',
     r"'plant\.m1': 'heavy' is a string, expected a number \[0\.0, 100\.0\] kg"),
    ('driver.baud', 1.5, r"'driver\.baud': 1\.5 is a number, expected an integer \[1200"),
    ('simulator.initial_state', [0.0, 1.0], r"'simulator\.initial_state'.*needs 4 values"),
])
def test_bad_values_name_the_key_and_the_allowed_range(key, value, message):
    with pytest.raises(ConfigError, match=message):
        RigConfig({key: value})


def test_integers_are_accepted_for_floats_and_converted():
    cfg = RigConfig({'plant.m2': 1, 'timing.sample_rate_hz': 1000})
    assert isinstance(cfg.values['plant.m2'], float) and cfg.dt == pytest.approx(1e-3)


def test_ros_owned_parameters_are_ignored():
    cfg = RigConfig({'use_sim_time': True, 'qos_overrides./clock.subscription.depth': 1})
    assert cfg.values == RigConfig({}).values  # accepted, and changes nothing of the rig's
    with pytest.raises(ConfigError, match="unknown parameter 'use_sim_timer'"):
        RigConfig({'use_sim_timer': True})  # a look-alike is not ROS's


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


# --- keys checked against each other ---------------------------------------------------------
HARDWARE = {'driver.port': '/dev/ttyACM0'}  # the driver's rules apply where it has a link


@pytest.mark.parametrize('good, bad, named', [
    ({'controller.fall_deg': 20.0}, {'controller.fall_deg': 19.9},
     ('controller.fall_deg', 'controller.catch_deg')),
    ({'controller.catch_deg': 25.0}, {'controller.catch_deg': 30.5},
     ('controller.fall_deg', 'controller.catch_deg')),
    ({'controller.swing_off_deg': 20.0}, {'controller.swing_off_deg': 19.0},
     ('controller.swing_off_deg', 'controller.catch_deg')),
    ({'controller.swing_off_deg': 0.0}, {'controller.swing_off_deg': 0.5},
     ('controller.swing_off_deg', 'controller.catch_deg')),
    ({'controller.arm_soft_limit': 11.9}, {'controller.arm_soft_limit': 12.0},
     ('controller.arm_soft_limit', 'controller.arm_hard_limit')),
    ({'controller.arm_hard_limit': 3.1}, {'controller.arm_hard_limit': 2.0},
     ('controller.arm_soft_limit', 'controller.arm_hard_limit')),
    ({**HARDWARE, 'controller.arm_hard_limit': 14.9},
     {**HARDWARE, 'controller.arm_hard_limit': 15.0},
     ('controller.arm_hard_limit', 'driver.arm_limit')),
    ({**HARDWARE, 'driver.arm_limit': 12.5}, {**HARDWARE, 'driver.arm_limit': 11.0},
     ('controller.arm_hard_limit', 'driver.arm_limit')),
    ({**HARDWARE, 'driver.watchdog_timeout': 0.0021},
     {**HARDWARE, 'driver.watchdog_timeout': 0.002},
     ('driver.watchdog_timeout', 'timing.sample_rate_hz')),
    ({**HARDWARE, 'timing.sample_rate_hz': 21.0}, {**HARDWARE, 'timing.sample_rate_hz': 20.0},
     ('driver.watchdog_timeout', 'timing.sample_rate_hz')),
    ({**HARDWARE, 'driver.watchdog_timeout': 1.0, 'driver.stale_timeout': 0.0021},
     {**HARDWARE, 'driver.watchdog_timeout': 1.0, 'driver.stale_timeout': 0.002},
     ('driver.stale_timeout', 'timing.sample_rate_hz')),
    ({'driver.transport': 'can', 'driver.connect_timeout': 0.26},
     {'driver.transport': 'can', 'driver.connect_timeout': 0.25},
     ('driver.calibration_rest_s', 'driver.connect_timeout')),
    ({**HARDWARE, 'driver.calibration_rest_s': 4.9},
     {**HARDWARE, 'driver.calibration_rest_s': 5.0},
     ('driver.calibration_rest_s', 'driver.connect_timeout')),
])
def test_keys_checked_against_each_other_name_both(good, bad, named):
    """Each rule from either side: the consistent value loads, the other is refused with a
    message naming both keys and their values."""
    RigConfig(good)
    with pytest.raises(ConfigError) as err:
        RigConfig(bad)
    text = str(err.value)
    for key in named:
        assert f"'{key}' = " in text, text
    key, value = list(bad.items())[-1]  # the value that breaks the rule: named with it
    assert f"'{key}' = {value!r}" in text, text


def test_driver_rules_apply_only_where_the_config_names_a_link():
    # a simulator config never reads the driver's keys: the serial rig's hard limit of 20 rad
    # beyond the driver default of 15 only matters on hardware
    RigConfig({'controller.arm_hard_limit': 20.0, 'timing.sample_rate_hz': 10.0})
    with pytest.raises(ConfigError, match="'controller.arm_hard_limit' = 20.0 and "
                                          "'driver.arm_limit' = 15.0"):
        RigConfig({**HARDWARE, 'controller.arm_hard_limit': 20.0})


def test_every_cross_rule_names_two_schema_keys():
    from rotpend_ros.core.config import CROSS_RULES, schema_for
    keys = {s.name for s in schema_for({})}
    for rule in CROSS_RULES:
        assert {rule.first, rule.second} <= keys, rule


def test_parameters_page_lists_every_cross_rule():
    from repo_paths import REPO
    from rotpend_ros.core.config import CROSS_RULES
    rows = [line for line in (REPO / 'doc' / 'parameters.md').read_text().splitlines()
            if line.startswith('| `') and ('>=' in line or '<' in line or '>' in line)]
    for rule in CROSS_RULES:
        assert any(f'`{rule.first}`' in row and f'`{rule.second}`' in row for row in rows), rule
