"""Rig configuration: the parameter schema of every node, and builders of the core objects.

One YAML per rig (``config/*.yaml``, ROS params-file format with ``/**:`` keys) configures every
node; a hardware file (``config/<rig>_rig.yaml``: the driver section) is layered on it, later
files winning as ROS applies several params files (:meth:`RigConfig.from_files`).  The schema
depends on ``plant.type`` and ``actuator.type``; each plant type registers its physics
dataclass, balance target and swing-up law in :data:`PLANT_TYPES`.  A configured rig's
robot description (:func:`urdf_for`) is built here too, from core/model/urdf.py.
"""
from __future__ import annotations

import dataclasses
import math
import xml.etree.ElementTree as ET
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Callable, Mapping, Sequence

import numpy as np
import yaml

from rotpend_ros.core.model.actuators import (Actuator, amplifier_gains, CurrentAmplifier,
                                              CurrentAmplifierParams, DcMotor, DcMotorParams)
from rotpend_ros.core.command.inputs import (CommandInputParams, CommandInputs,
                                             JointCommandConverter)
from rotpend_ros.core.control.integral_lqr import IntegralLqr, design_integral_lqr
from rotpend_ros.core.control.lqr import LqrDesign, design_lqr
from rotpend_ros.core.control.observer import BalanceObserver
from rotpend_ros.core.control.robust_lqr import cached_robust_lqr, UncertaintySet
from rotpend_ros.core.control.double_parallel_swing_up import (ParallelSwingParams,
                                                               make_parallel_swing_up)
from rotpend_ros.core.control.double_serial_swing_up import (SerialSwingParams,
                                                             make_serial_swing_up)
from rotpend_ros.core.control.supervisor import SupervisorParams, SwitchingController
from rotpend_ros.core.control.planned_swing_up import make_furuta_swing_up
from rotpend_ros.core.control.swing_up import EnergySwingParams, SwingUpLaw
from rotpend_ros.core.host.driver import DriverCore
from rotpend_ros.core.host.params import DriverParams
from rotpend_ros.core.live import LiveParams
from rotpend_ros.core.device.emulator import DeviceEmulator, EmulatorParams, FaultInjection
from rotpend_ros.core.measure.encoder import count_step, EncoderChannel, rest_positions
from rotpend_ros.core.plants.base import Plant
from rotpend_ros.core.plants.double_parallel import DoubleParallelParams, DoubleParallelPlant
from rotpend_ros.core.plants.double_serial import DoubleSerialParams, DoubleSerialPlant
from rotpend_ros.core.plants.furuta import FurutaParams, FurutaPlant
from rotpend_ros.core.model.rig import Rig
from rotpend_ros.core.model.urdf import BUILDERS, Description, ros2_control_block, to_xml
from rotpend_ros.core.schema import (build, check_cross_rules, ConfigError, CrossRule,
                                     ParamSpec, spec, specs_of, validate)
from rotpend_ros.core.measure.sensing import SensingParams
from rotpend_ros.core.sim.simulation import PlantSimulator
from rotpend_ros.core.wire.setpoint import SetpointConverter

# ROS adds these to every node; they are not ours to validate.
ROS_OWNED_PREFIXES = ('use_sim_time', 'qos_overrides', 'start_type_description_service')


@dataclass(frozen=True)
class TimingParams:
    """Sample timing shared by simulator, driver and controller."""

    sample_rate_hz: float = field(default=500.0, metadata=spec(
        'sample rate of joint_states and of the control loop', 'Hz', 10.0, 10000.0))
    command_delay_samples: int = field(default=1, metadata=spec(
        'samples between a state and the application of its command (simulator applies it, '
        'LQR compensates it)', 'samples', 0, 1))
    substeps: int = field(default=4, metadata=spec(
        'simulator RK4 sub-steps per sample', '', 1, 1000))


@dataclass(frozen=True)
class ActuatorLimits:
    """Command limits common to every actuator."""

    type: str = field(default='current_amplifier', metadata=spec(
        'actuator model', choices=('current_amplifier', 'dc_motor')))
    voltage_limit: float = field(default=10.0, metadata=spec(
        'largest amplifier command magnitude; larger commands are clamped', 'V', 0.0, 1000.0))


@dataclass(frozen=True)
class ControllerParams:
    """Balance design and node behaviour."""

    q_weights: tuple[float, ...] = field(default=(), metadata=spec(
        'LQR state weights, contract state order (empty: plant default)', '', 0.0, 1e9,
        read_only=False))
    r_weight: float = field(default=5.0, metadata=spec('LQR input weight', '1/V^2', 1e-12, 1e12,
                                                       read_only=False))
    settled_q_weights: tuple[float, ...] = field(default=(), metadata=spec(
        'LQR state weights once the balance has settled (controller.settled_after_s): e.g. a '
        'stiffer arm that brings it back to zero, while the catch keeps q_weights (empty: '
        'q_weights throughout)', '', 0.0, 1e9, read_only=False))
    target: tuple[float, ...] = field(default=(), metadata=spec(
        'pendulum angles of the balance equilibrium (empty: plant default)', 'rad',
        -10.0, 10.0))
    design_uncertainty: float = field(default=0.0, metadata=spec(
        'robust balance design (core/control/robust_lqr.py): the relative spread of every '
        'plant and actuator parameter the LQR gains must hold, e.g. 0.2 for +-20 % (0: the '
        'nominal LQR)', '', 0.0, 0.9, read_only=False))
    design_delay_samples: int = field(default=0, metadata=spec(
        'robust design: command delay the gains must hold on top of timing.'
        'command_delay_samples, up to this many samples', 'samples', 0, 10, read_only=False))
    design_models: int = field(default=32, metadata=spec(
        'robust design: sampled models of the stated set', '', 1, 1000, read_only=False))
    design_seed: int = field(default=0, metadata=spec(
        "robust design: seed of the models' random stream (its own, disjoint from the score "
        "benchmark's draws)", '', 0, 2 ** 31 - 1, read_only=False))
    balance_law: str = field(default='lqr', metadata=spec(
        "'lqr': the LQR about the target; 'lqr_integral': the same with integral action on "
        'the arm error (controller.arm_integral_weight), so friction cannot park the arm '
        'off its zero', choices=('lqr', 'lqr_integral')))
    arm_integral_weight: float = field(default=20.0, metadata=spec(
        'lqr_integral: LQR weight on the arm error integral', '1/(rad s)^2', 1e-9, 1e9))
    arm_integral_limit: float = field(default=0.5, metadata=spec(
        'lqr_integral: anti-windup bound of the arm error integral', 'rad s', 0.0, 100.0))
    autostart: bool = field(default=True, metadata=spec('enabled at start (else call enable)'))
    executor: str = field(default='events', metadata=spec(
        'rclpy executor', choices=('events', 'single_threaded')))
    compiled: bool = field(default=True, metadata=spec(
        'run the per-sample law on floats with the PFL torque compiled (core/compiled: the '
        "reference's commands to 1e-12, about 5x less CPU); false: the reference code"))


@dataclass(frozen=True)
class SimulatorParams:
    """simulator_node behaviour."""

    initial_state: tuple[float, ...] = field(default=(), metadata=spec(
        'initial state: positions then velocities, rad and rad/s (empty: hanging at rest)'))
    lockstep: bool = field(default=False, metadata=spec(
        'advance one sample per received command and publish /clock (deterministic tests)'))
    lockstep_timeout: float = field(default=0.05, metadata=spec(
        'lockstep: advance anyway after this wall time without a command', 's', 1e-4, 60.0))
    realtime_factor: float = field(default=1.0, metadata=spec(
        'real-time mode: simulated seconds per wall second', '', 0.01, 100.0))
    compiled: bool = field(default=True, metadata=spec(
        "integrate the plant in the compiled kernels (core/compiled: the reference's steps to "
        '1e-12, about 10x less CPU per sample); false: the reference model'))


@dataclass(frozen=True)
class PlantType:
    """What a plant type contributes: physics, defaults and its swing-up law."""

    params: type
    make_plant: Callable[[Any], Plant]
    default_target: tuple[float, ...]
    default_q_weights: tuple[float, ...]
    swing_params: type
    make_swing_up: Callable[[Rig, Any], SwingUpLaw]
    default_actuator: str = 'current_amplifier'


PLANT_TYPES: dict[str, PlantType] = {
    'furuta': PlantType(
        params=FurutaParams, make_plant=FurutaPlant, default_target=(0.0,),
        default_q_weights=(5.0, 50.0, 0.1, 0.5),
        swing_params=EnergySwingParams,
        make_swing_up=make_furuta_swing_up),
    # Paper 000: pendulum 1 up, pendulum 2 hanging at rest (the paper's objective).
    'double_parallel': PlantType(
        params=DoubleParallelParams, make_plant=DoubleParallelPlant,
        default_target=(0.0, math.pi), default_q_weights=(5.0, 100.0, 500.0, 0.5, 1.0, 20.0),
        swing_params=ParallelSwingParams, make_swing_up=make_parallel_swing_up,
        default_actuator='dc_motor'),
    # Paper 002: both rods up.
    'double_serial': PlantType(
        params=DoubleSerialParams, make_plant=DoubleSerialPlant,
        default_target=(0.0, 0.0), default_q_weights=(2.0, 100.0, 300.0, 0.5, 2.0, 5.0),
        swing_params=SerialSwingParams, make_swing_up=make_serial_swing_up),
}

ACTUATOR_TYPES: dict[str, tuple[type, Callable[[Any], Actuator]]] = {
    'current_amplifier': (CurrentAmplifierParams, CurrentAmplifier),
    'dc_motor': (DcMotorParams, DcMotor),
}

#: sections that other parts of the package add (e.g. ``driver``), name -> schema dataclass
EXTRA_SECTIONS: dict[str, type] = {}
EXTRA_SECTIONS['driver'] = DriverParams
EXTRA_SECTIONS['emulator'] = EmulatorParams
EXTRA_SECTIONS['io'] = CommandInputParams
EXTRA_SECTIONS['live'] = LiveParams


def drives_hardware(values: Mapping[str, Any]) -> bool:
    """True if the config names the driver's link (a serial port, or CAN): the driver's
    timing and its arm limit matter only then (a simulator never reads them)."""
    return values['driver.transport'] == 'can' or bool(values['driver.port'])


def _one_sample_rule(key: str, what: str) -> CrossRule:
    return CrossRule(key, 'timing.sample_rate_hz', lambda t, rate: t * rate > 1.0,
                     '{first} must be longer than one sample period, 1 / {second}',
                     f'{what} arrives once per sample, so a shorter timeout faults between '
                     'any two of them', drives_hardware)


#: Constraints between keys that each pass their own range check; RigConfig checks them at
#: start, so a node refuses such a YAML, and controller_node's on-set callback rebuilds a
#: RigConfig, so ``ros2 param set`` of either side is refused with the same message.
CROSS_RULES: tuple[CrossRule, ...] = (
    CrossRule('controller.fall_deg', 'controller.catch_deg', lambda fall, catch: fall >= catch,
              '{first} must be at least {second}',
              'balance would give up at once after a catch between the two'),
    CrossRule('controller.swing_off_deg', 'controller.catch_deg',
              lambda off, catch: off == 0.0 or off >= catch,
              '{first} must be 0 (never coast) or at least {second}',
              'swing-up coasts inside swing_off_deg so that the pendulum drifts into the catch '
              'region; a coast region inside the catch region acts only on a pendulum too fast '
              'to catch'),
    CrossRule('controller.arm_soft_limit', 'controller.arm_hard_limit',
              lambda soft, hard: soft < hard, '{first} must be below {second}',
              'the swing-up push-back beyond the soft limit must act before the controller '
              'faults at the hard limit'),
    CrossRule('controller.arm_hard_limit', 'driver.arm_limit',
              lambda hard, driver: hard < driver, '{first} must be below {second}',
              'the controller must fault and zero its output before the driver trips its '
              'latched arm-limit fault, the last line of defence', drives_hardware),
    CrossRule('driver.control', 'driver.io',
              lambda control, io: control != 'in_loop' or io == 'process',
              "{first} 'in_loop' needs {second} 'process'",
              'the control law runs in the rig process, which only driver.io process starts'),
    _one_sample_rule('driver.watchdog_timeout', 'a motor_command'),
    _one_sample_rule('driver.stale_timeout', 'a device frame'),
    CrossRule('driver.calibration_rest_s', 'driver.connect_timeout',
              lambda rest, timeout: rest < timeout, '{first} must be shorter than {second}',
              'configure waits connect_timeout for a calibration that needs calibration_rest_s '
              'without motion', drives_hardware),
)


def _choice(values: Mapping[str, Any], key: str, choices: Mapping[str, Any], default: str) -> str:
    chosen = values.get(key, default)
    if chosen not in choices:
        raise ConfigError(f'parameter {key!r}: {chosen!r} is not one of '
                          + ', '.join(repr(c) for c in choices))
    return chosen


def schema_for(values: Mapping[str, Any]) -> list[ParamSpec]:
    """Every ParamSpec that applies given the plant and actuator types chosen in ``values``."""
    plant_type = _choice(values, 'plant.type', PLANT_TYPES, 'furuta')
    entry = PLANT_TYPES[plant_type]
    actuator_type = _choice(values, 'actuator.type', ACTUATOR_TYPES, entry.default_actuator)
    specs = [ParamSpec('plant.type', plant_type, 'rig model', choices=tuple(PLANT_TYPES))]
    specs += specs_of(entry.params, 'plant')
    specs += [s if s.name != 'actuator.type' else
              ParamSpec('actuator.type', actuator_type, 'actuator model (default: the plant '
                        "type's own, " + ', '.join(f'{p} {e.default_actuator}' for p, e in
                                                   PLANT_TYPES.items()) + ')',
                        choices=tuple(ACTUATOR_TYPES))
              for s in specs_of(ActuatorLimits, 'actuator')]
    specs += specs_of(ACTUATOR_TYPES[actuator_type][0], 'actuator')
    specs += specs_of(TimingParams, 'timing') + specs_of(SensingParams, 'sensing')
    specs += specs_of(ControllerParams, 'controller') + specs_of(SupervisorParams, 'controller')
    specs += specs_of(entry.swing_params, 'swing_up') + specs_of(SimulatorParams, 'simulator')
    for section, cls in EXTRA_SECTIONS.items():
        specs += specs_of(cls, section)
    return specs


def schema_catalogue() -> list[tuple[ParamSpec, tuple[str, ...]]]:
    """Every parameter of every plant and actuator type with the types it applies to (empty:
    all), in schema order; a key whose default or range differs by type has a row per variant.
    What ``params`` and the README's table show."""
    rows: dict[str, tuple[ParamSpec, set[str]]] = {}
    for plant_type in PLANT_TYPES:
        for actuator_type in ACTUATOR_TYPES:
            values = {'plant.type': plant_type, 'actuator.type': actuator_type}
            for s in schema_for(values):
                if s.name in values:  # the type keys themselves: default and every choice
                    s = dataclasses.replace(s, default=next(
                        x.default for x in schema_for({}) if x.name == s.name))
                rows.setdefault(repr(s), (s, set()))[1].update(values.values())
    out = []
    for s, used in rows.values():
        plants = [p for p in PLANT_TYPES if p in used]
        actuators = [a for a in ACTUATOR_TYPES if a in used]
        applies = (plants if len(plants) < len(PLANT_TYPES) else []) + (
            actuators if len(actuators) < len(ACTUATOR_TYPES) else [])
        out.append((s, tuple(applies)))
    return out


def read_params_file(path: str | Path) -> dict[str, Any]:
    """Flat parameters of a ROS params file (every node section merged, ``/**`` first)."""
    from rotpend_ros.core.schema import flatten
    with open(path, encoding='utf-8') as stream:
        tree = yaml.safe_load(stream) or {}
    if not isinstance(tree, dict):
        raise ConfigError(f'{path}: not a ROS parameters file')
    flat: dict[str, Any] = {}
    for node in sorted(tree, key=lambda k: k != '/**'):
        section = tree[node]
        if not isinstance(section, dict) or 'ros__parameters' not in section:
            raise ConfigError(f'{path}: section {node!r} has no ros__parameters')
        flat.update(flatten(section['ros__parameters']))
    return flat


def read_params_files(paths: str | Path | Sequence[str | Path]) -> dict[str, Any]:
    """Flat parameters of params files layered in order, a later file's key winning (as ROS
    applies several ``--params-file``: e.g. a rig's file, then its hardware file)."""
    if isinstance(paths, (str, Path)):  # one file: not its characters
        paths = [paths]
    flat: dict[str, Any] = {}
    for path in paths:
        flat.update(read_params_file(path))
    return flat


class RigConfig:
    """Validated configuration of one rig with builders for its core objects."""

    def __init__(self, values: Mapping[str, Any]) -> None:
        self.specs = schema_for(values)
        self.values = validate(values, self.specs, ROS_OWNED_PREFIXES)
        check_cross_rules(self.values, CROSS_RULES)
        self.plant_type = self.values['plant.type']
        self.entry = PLANT_TYPES[self.plant_type]
        self._check_lengths()

    @classmethod
    def from_file(cls, path: str | Path, overrides: Mapping[str, Any] | None = None
                  ) -> 'RigConfig':
        """Load a params file, optionally overriding flat keys."""
        return cls.from_files([path], overrides)

    @classmethod
    def from_files(cls, paths: Sequence[str | Path],
                   overrides: Mapping[str, Any] | None = None) -> 'RigConfig':
        """Load params files layered as ROS applies several ``--params-file``: the flat values
        of each file in order (a later file's key wins), then ``overrides`` (flat keys).

        E.g. ``[furuta.yaml, furuta_rig.yaml]``: the rig, then what its hardware adds.
        """
        values = read_params_files(paths)
        values.update(overrides or {})
        return cls(values)

    def with_values(self, **changes: Any) -> 'RigConfig':
        """A copy with flat keys replaced (dots as ``__``: ``plant__m2=0.2``)."""
        values = dict(self.values)
        values.update({k.replace('__', '.'): v for k, v in changes.items()})
        return RigConfig(values)

    def section(self, cls: type, name: str) -> Any:
        """Instantiate a schema dataclass from this config's section ``name``."""
        return build(cls, name, self.values)

    # --- derived sizes and defaults ---------------------------------------------------------
    @property
    def n_dof(self) -> int:
        """Joint count of the configured plant."""
        return len(self.entry.default_target) + 1

    def target(self) -> np.ndarray:
        """Pendulum positions of the balance equilibrium, rad."""
        t = self.values['controller.target'] or list(self.entry.default_target)
        return np.asarray(t, dtype=float)

    def q_weights(self) -> np.ndarray:
        """LQR state weights."""
        return np.asarray(self.values['controller.q_weights']
                          or list(self.entry.default_q_weights), dtype=float)

    def initial_state(self) -> np.ndarray:
        """Simulator initial state (default hanging at rest)."""
        x0 = self.values['simulator.initial_state']
        if x0:
            return np.asarray(x0, dtype=float)
        return np.concatenate([rest_positions(self.n_dof), np.zeros(self.n_dof)])

    def resolved_values(self) -> dict[str, Any]:
        """The values with every 'empty means plant default' list filled in."""
        out = dict(self.values)
        out['controller.target'] = [float(v) for v in self.target()]
        out['controller.q_weights'] = [float(v) for v in self.q_weights()]
        out['simulator.initial_state'] = [float(v) for v in self.initial_state()]
        return out

    def _check_lengths(self) -> None:
        n = self.n_dof
        for key, want in (('controller.target', n - 1), ('controller.q_weights', 2 * n),
                          ('simulator.initial_state', 2 * n)):
            got = len(self.values[key])
            if got not in (0, want):
                raise ConfigError(f'parameter {key!r}: needs {want} values for plant type '
                                  f'{self.plant_type!r}, got {got}')

    # --- builders ---------------------------------------------------------------------------
    def plant(self) -> Plant:
        """The configured plant model."""
        return self.entry.make_plant(self.section(self.entry.params, 'plant'))

    def actuator(self) -> Actuator:
        """The configured actuator model."""
        params_cls, make = ACTUATOR_TYPES[self.values['actuator.type']]
        return make(self.section(params_cls, 'actuator'))

    def rig(self) -> Rig:
        """Plant + actuator + voltage limit."""
        return Rig(self.plant(), self.actuator(), self.values['actuator.voltage_limit'])

    @property
    def dt(self) -> float:
        """Sample period, s."""
        return 1.0 / self.values['timing.sample_rate_hz']

    def timing(self) -> TimingParams:
        """Sample timing."""
        return self.section(TimingParams, 'timing')

    def sensing(self) -> SensingParams:
        """Encoder and estimator settings."""
        return self.section(SensingParams, 'sensing')

    def simulator(self) -> SimulatorParams:
        """simulator_node settings."""
        return self.section(SimulatorParams, 'simulator')

    def controller(self) -> ControllerParams:
        """controller_node settings."""
        return self.section(ControllerParams, 'controller')

    def plant_simulator(self, x0: np.ndarray | None = None, rig: Rig | None = None
                        ) -> PlantSimulator:
        """The simulator this config describes: its sensing and timing, starting at ``x0``
        (default: the configured initial state), simulating ``rig`` (default: the config's)."""
        timing = self.timing()
        return PlantSimulator(rig or self.rig(), self.sensing(), self.dt,
                              self.initial_state() if x0 is None else x0,
                              timing.command_delay_samples, timing.substeps)

    def driver_core(self, seq_bits: int = 16) -> DriverCore:
        """The hardware driver's logic for this rig (ConfigError if the settings do not fit)."""
        sensing = self.sensing()
        return DriverCore(self.section(DriverParams, 'driver'), self.plant().joint_names,
                          self.actuator(), self.values['actuator.voltage_limit'],
                          sensing.counts_per_rev, sensing.velocity_cutoff_hz, seq_bits)

    def command_inputs(self) -> CommandInputs:
        """The arbitration of the amplifier's inputs (section ``io``): motor_command volts or
        JointState arm efforts through this rig's actuator model (ConfigError if invalid)."""
        converter = JointCommandConverter(self.plant().joint_names, self.actuator())
        return CommandInputs(self.section(CommandInputParams, 'io'), converter)

    def device_emulator(self, faults: FaultInjection | None = None) -> DeviceEmulator:
        """The firmware twin of this rig: its plant behind the link the driver section
        describes, encoders with the configured counter width, signs and power-up values."""
        wire = self.section(DriverParams, 'driver')
        params = self.section(EmulatorParams, 'emulator')
        rig = self.rig()
        n = rig.n_dof
        offsets = list(params.counter_offsets) or [0.0] * n
        if len(offsets) != n:
            raise ConfigError(f"parameter 'emulator.counter_offsets': needs {n} values, "
                              f'got {len(offsets)}')
        cpr = self.values['sensing.counts_per_rev']
        bits = wire.counter_bits
        channels = [EncoderChannel(cpr, bits, sign, int(off) % (1 << bits))
                    for sign, off in zip(wire.channel_signs(n), offsets)]
        converter = SetpointConverter.configured(wire.setpoint_mode, wire.supply_voltage,
                                                 amplifier_gains(rig.actuator))
        return DeviceEmulator(rig, channels, converter, self.dt, self.initial_state(), params,
                              self.values['timing.substeps'], faults)

    def design(self, rig: Rig | None = None) -> LqrDesign:
        """Discrete LQR about the target, delay-compensated as the timing says."""
        return self._lqr(self.q_weights(), rig)

    def settled_design(self, rig: Rig | None = None) -> LqrDesign | None:
        """The LQR with controller.settled_q_weights (None: none configured)."""
        weights = self.values['controller.settled_q_weights']
        return self._lqr(np.asarray(weights, dtype=float), rig) if weights else None

    def _lqr(self, q_weights: np.ndarray, rig: Rig | None) -> LqrDesign:
        """The discrete LQR with these state weights about the target (controller.r_weight,
        the sample period and the command delay as configured)."""
        q_eq = np.concatenate([[0.0], self.target()])
        spread = self.values['controller.design_uncertainty']
        delay = self.values['timing.command_delay_samples']
        if spread <= 0.0 or delay != 1:
            return design_lqr(rig or self.rig(), q_eq, q_weights,
                              self.values['controller.r_weight'], self.dt, delay)
        step = count_step(self.values['sensing.counts_per_rev'])
        n = self.n_dof
        uncertainty = UncertaintySet(
            spread, self.values['controller.design_delay_samples'],
            tuple([step / math.sqrt(12.0)] * n + [0.0] * n),  # the quantisation of the angles
            self.values['controller.design_models'], self.values['controller.design_seed'])
        result = cached_robust_lqr(rig or self.rig(), q_eq, q_weights,
                                   self.values['controller.r_weight'], self.dt, uncertainty)
        note = (f'robust LQR over {uncertainty.models} models (+-{100 * spread:g} %, delay '
                f'+0..{uncertainty.extra_delay_samples}): cost {result.mean_cost_ratio:.3f} of '
                f"the nominal gain's, worst radius {result.worst_radius:.4f} "
                f'({result.nominal_worst_radius:.4f} nominal), '
                + ('read from the cache' if result.from_cache else 'designed')
                + f' in {result.design_s:.2f} s')
        return dataclasses.replace(result.design, note=note)

    def balance_design(self, rig: Rig | None = None) -> LqrDesign | IntegralLqr:
        """The configured balance law (controller.balance_law) about the target."""
        rig = rig or self.rig()
        if self.values['controller.balance_law'] == 'lqr':
            return self.design(rig)
        q_eq = np.concatenate([[0.0], self.target()])
        return design_integral_lqr(
            rig, q_eq, self.q_weights(), self.values['controller.r_weight'], self.dt,
            self.values['timing.command_delay_samples'],
            self.values['controller.arm_integral_weight'],
            self.values['controller.arm_integral_limit'])

    def controller_core(self, rig: Rig | None = None) -> SwitchingController:
        """The switching controller as configured (designed on the nominal model)."""
        rig = rig or self.rig()
        swing = self.entry.make_swing_up(rig, self.section(self.entry.swing_params, 'swing_up'))
        friction_volts = rig.plant.friction.coulomb[0] / rig.actuator.gains()[0]
        supervisor = self.section(SupervisorParams, 'controller')
        design = self.balance_design(rig)
        observer = None
        if supervisor.observer:
            step = count_step(self.values['sensing.counts_per_rev'])
            observer = BalanceObserver(design, step, supervisor.observer_input_noise,
                                       self.values['timing.command_delay_samples'])
        return SwitchingController(design, swing, self.target(), rig.voltage_limit,
                                   supervisor, friction_volts, observer,
                                   self.settled_design(rig))


# The robot description (URDF) of a configured rig: core/model/urdf.py on its plant section.

def urdf_description(cfg: RigConfig) -> Description:
    """The description of a configured rig."""
    try:
        builder = BUILDERS[cfg.plant_type]
    except KeyError:
        raise ConfigError(f'parameter \'plant.type\': no URDF for {cfg.plant_type!r}') from None
    description = builder(cfg.section(cfg.entry.params, 'plant'))
    joints = tuple(link.joint for link in description.links if link.joint and not link.mimic)
    if joints != cfg.plant().joint_names:  # a guard for a new plant type, not user input
        raise AssertionError(f'URDF joints {joints} != joint_states names')
    return description


def ros2_control_for(cfg: RigConfig) -> ET.Element:
    """The topic-based ``<ros2_control>`` element of a configured rig (its joint names, its
    arm torque limit, its ``io.joint_commands_topic``)."""
    rig = cfg.rig()
    limit = abs(rig.torque(np.zeros(2 * rig.n_dof), rig.voltage_limit))
    return ros2_control_block(cfg.plant_type, rig.plant.joint_names, limit,
                              joint_commands_topic=cfg.values['io.joint_commands_topic'])


def urdf_for(cfg: RigConfig, source: str = '', ros2_control: bool = False) -> str:
    """URDF text of a configured rig (with the topic-based ``<ros2_control>`` element)."""
    return to_xml(urdf_description(cfg), source, ros2_control_for(cfg) if ros2_control else None)
