"""The `score` benchmark: performance metrics and a robustness harness for every controller.

A run starts from hanging rest and lasts a fixed time.  :func:`performance` turns its trace
into the leaderboard's figures of merit; :class:`DisturbedSimulator` is the core simulator
with the disturbances of the robustness table applied between the controller and the plant:

- model error: every plant and actuator parameter scaled by U(1 - s, 1 + s) (the controller is
  still designed on the nominal model;
  :func:`rotpend_ros.core.studies.montecarlo.perturbed_values`),
- encoder noise: Gaussian angle noise (in encoder counts RMS) before quantisation,
- velocity noise: Gaussian noise on the published velocities,
- torque noise: Gaussian arm torque disturbance, drawn anew every sample,
- actuator lag: a first-order amplifier between the command and the torque,
- extra delay: whole samples of command delay on top of the configured one,
- sample rate: the rig run (and the controller designed) at another rate,
- jitter: every sample interval drawn around the nominal period, as on a loaded host (the
  controller still assumes the nominal period; the velocity estimate sees the true stamps),
- host stalls: at random instants the controller misses the samples of tens of milliseconds
  (a loaded host, a collection, DDS discovery; joint_states is keep-last 1, so a late
  controller sees only the newest sample) and the plant keeps the last command meanwhile;
  the controller is called with the nominal period, as controller_node calls it;
- plant bursts: the other way round, the plant runs on with the command it holds while the
  controller sees every sample of the burst and answers each, and only its last answer reaches
  the plant (simulator_node's catch-up after a late tick; a driver's queued samples).
"""
from __future__ import annotations

import math
import zlib
from concurrent.futures import ProcessPoolExecutor
from dataclasses import asdict, dataclass, field
from pathlib import Path
from typing import Any, Mapping, Sequence

import numpy as np

from rotpend_ros.core.config import read_params_file, RigConfig
from rotpend_ros.core.compiled.control import FastSwitchingController
from rotpend_ros.core.compiled.rig import FastRig
from rotpend_ros.core.studies.montecarlo import perturbed_values
from rotpend_ros.core.plants.base import Array
from rotpend_ros.core.model.rig import Rig
from rotpend_ros.core.sim.simulation import PlantSimulator, Sample
from rotpend_ros.core.studies.closed_loop import run_closed_loop
from rotpend_ros.core.wrapping import wrap_angle

#: success: every pendulum within this of its target ...
TOLERANCE_DEG = 2.0
#: ... held for at least this long to the end of the run, with no fault
HOLD_S = 5.0
#: the steady-balance figures are taken over the last this many seconds of a run
STEADY_WINDOW_S = 2.0


class ScoreError(ValueError):
    """An unknown rig, controller or condition; the message names it and the choices."""


# --- controllers ------------------------------------------------------------------------------
#: the rig's YAML as it stands (any rig: the double rigs' only entry)
CONFIGURED = 'configured'


def read_presets(directory: str | Path) -> dict[str, dict[str, Any]]:
    """The named controllers: ``<directory>/<name>.yaml`` (config/controllers/, params files
    a node takes beside its rig's) as flat config overrides, and :data:`CONFIGURED` (none).

    Raises
    ------
    ScoreError
        The directory holds no preset.
    ConfigError
        A preset names an unknown key or an invalid value.
    """
    paths = sorted(Path(directory).glob('*.yaml'))
    if not paths:
        raise ScoreError(f'no controller presets (*.yaml) in {directory}')
    presets = {path.stem: read_params_file(path) for path in paths}
    presets[CONFIGURED] = {}
    return presets


def _state_size(values: Mapping[str, Any]) -> int:
    """Length of the rig's state vector (two per joint)."""
    return 2 * len(RigConfig(dict(values)).plant().joint_names)


def check_controller(name: str, overrides: Mapping[str, Any],
                     values: Mapping[str, Any]) -> None:
    """ScoreError for a preset whose state weights do not fit the rig of ``values``."""
    weights = overrides.get('controller.q_weights')
    states = _state_size(values)
    if weights is not None and len(weights) != states:
        raise ScoreError(f'controller {name!r} weighs {len(weights)} states; the '
                         f'{values["plant.type"]} rig has {states}: choose {CONFIGURED} or a '
                         'preset written for it')


def default_controllers(presets: Mapping[str, Mapping[str, Any]],
                        values: Mapping[str, Any]) -> list[str]:
    """The controllers a benchmark of the rig of ``values`` runs unless named: every preset
    written for its state size, else :data:`CONFIGURED`."""
    states = _state_size(values)
    fitting = [name for name, o in presets.items() if name != CONFIGURED
               and len(o.get('controller.q_weights', ())) == states]
    return fitting or [CONFIGURED]


def controller_overrides(name: str, presets: Mapping[str, Mapping[str, Any]]
                         ) -> dict[str, Any]:
    """Config overrides of the named controller.

    Raises
    ------
    ScoreError
        ``name`` is not a preset.
    """
    if name not in presets:
        raise ScoreError(f'unknown controller {name!r}; choose from '
                         + ', '.join(sorted(presets)))
    return dict(presets[name])


# --- disturbances -----------------------------------------------------------------------------
@dataclass(frozen=True)
class Disturbance:
    """What the harness does to a run (all zero: the nominal case).

    Attributes
    ----------
    model_spread : float
        Relative model error: each parameter times U(1 - s, 1 + s).
    encoder_noise_counts : float
        Angle noise before quantisation, encoder counts RMS.
    velocity_noise : float
        Noise on the published velocities, rad/s RMS.
    torque_noise : float
        Arm torque disturbance, N m RMS, new every sample.
    actuator_lag_s : float
        Time constant of a first-order amplifier (0: none), s.
    extra_delay : int
        Samples of command delay on top of the configured delay.
    sample_rate_hz : float or None
        Run the rig at this rate instead of the configured one, Hz.
    jitter_s : float
        Standard deviation of each sample interval about the nominal period, s.
    stall_every_s : float
        Mean time between host stalls (0: none), s.
    stall_max_s : float
        Longest stall; each lasts a whole number of samples drawn uniformly from 2 up to
        this, s.
    burst_every_s : float
        Mean time between plant catch-up bursts (0: none), s: the plant runs on with the
        command it holds for 2 up to ``burst_max_s`` of samples while the controller sees each
        of them and answers; only its answer to the burst's last sample reaches the plant (what
        simulator_node does after a late tick, and a driver whose queued samples arrive at
        once after a host stall).
    burst_max_s : float
        Longest burst, s.
    """

    model_spread: float = 0.0
    encoder_noise_counts: float = 0.0
    velocity_noise: float = 0.0
    torque_noise: float = 0.0
    actuator_lag_s: float = 0.0
    extra_delay: int = 0
    sample_rate_hz: float | None = None
    jitter_s: float = 0.0
    stall_every_s: float = 0.0
    stall_max_s: float = 0.0
    burst_every_s: float = 0.0
    burst_max_s: float = 0.0

    @property
    def random(self) -> bool:
        """True when draws differ (noise or model error), so more than one draw is needed."""
        return bool(self.model_spread or self.encoder_noise_counts or self.velocity_noise
                    or self.torque_noise or self.jitter_s or self.stall_every_s
                    or self.burst_every_s)


#: The robustness table's rows, in order: name -> disturbance.
CONDITIONS: dict[str, Disturbance] = {
    'model +-30 %': Disturbance(model_spread=0.3),
    'model +-20 %': Disturbance(model_spread=0.2),
    'model +-10 %': Disturbance(model_spread=0.1),
    'model +-5 %': Disturbance(model_spread=0.05),
    'encoder noise 2 counts': Disturbance(encoder_noise_counts=2.0),
    'velocity noise 0.5 rad/s': Disturbance(velocity_noise=0.5),
    'torque noise 0.02 N m': Disturbance(torque_noise=0.02),
    'actuator lag 5 ms': Disturbance(actuator_lag_s=0.005),
    'delay +1 sample': Disturbance(extra_delay=1),
    'delay +2 samples': Disturbance(extra_delay=2),
    'delay +3 samples': Disturbance(extra_delay=3),
    '250 Hz': Disturbance(sample_rate_hz=250.0),
    'jitter 0.3 ms': Disturbance(jitter_s=0.0003),
    'host stalls 4-70 ms each 1 s': Disturbance(stall_every_s=1.0, stall_max_s=0.07),
    'plant bursts 4-70 ms each 1 s': Disturbance(burst_every_s=1.0, burst_max_s=0.07),
}


class _DisturbedRig(Rig):
    """A rig with an extra arm torque (N m) held over each sample."""

    extra_torque: float = 0.0

    def torque(self, x: Array, volts: float) -> float:
        return super().torque(x, volts) + self.extra_torque


class DisturbedSimulator(PlantSimulator):
    """:class:`PlantSimulator` with a :class:`Disturbance`'s noise, lag, delay and jitter.

    Encoder noise goes through the configured ``sensing.noise_std_rad`` (set it from
    ``encoder_noise_counts``, see :func:`run_case`); the rest is applied here.  The actuator
    lag is the exact response of a first-order amplifier to the held command, taken at the end
    of each sample and held over the next (a half-sample more lag than the continuous filter;
    hand-written: a one-line recursion per sample).
    """

    def __init__(self, rig: Rig, sensing: Any, dt: float, x0: Array, delay_samples: int,
                 substeps: int, disturbance: Disturbance, seed: int = 0) -> None:
        self.disturbance = disturbance
        self._rng = np.random.default_rng(seed)
        self.amplifier = 0.0
        # The compiled plant (same steps to 1e-12) unless a torque disturbance is added, which
        # the kernels' volts-in step cannot take: then the reference plant with the extra term.
        plant: Rig = (_DisturbedRig(rig.plant, rig.actuator, rig.voltage_limit)
                      if disturbance.torque_noise > 0.0 else FastRig.from_rig(rig))
        super().__init__(plant, sensing, dt, x0,
                         delay_samples + disturbance.extra_delay, substeps)

    def reset(self, x0: Array) -> None:
        super().reset(x0)
        self.amplifier = 0.0
        self.stall_left = 0
        self.burst_left = 0
        self.held_command = 0.0
        if isinstance(self.rig, _DisturbedRig):
            self.rig.extra_torque = 0.0

    def _event_samples(self, every_s: float, max_s: float) -> int:
        """A stall or burst starting at this sample (chance dt / ``every_s``): its length, 2 up
        to ``max_s`` of samples, drawn uniformly; 0 when none starts."""
        if self._rng.random() >= self.dt / every_s:
            return 0
        return int(self._rng.integers(2, max(2, int(round(max_s / self.dt))) + 1))

    def delivered(self) -> bool:
        """Whether the controller gets this sample (False inside a host stall); call once
        per sample."""
        d = self.disturbance
        if d.stall_every_s <= 0.0:
            return True
        if self.stall_left == 0:
            self.stall_left = self._event_samples(d.stall_every_s, d.stall_max_s)
        if self.stall_left > 0:
            self.stall_left -= 1
            return False
        return True

    def sample(self) -> Sample:
        s = super().sample()
        if self.disturbance.velocity_noise > 0.0:
            s.velocity = s.velocity + self._rng.normal(
                0.0, self.disturbance.velocity_noise, s.velocity.shape)
        return s

    def _burst_command(self, volts: float) -> float:
        """The command that reaches the plant: inside a catch-up burst the one it holds."""
        d = self.disturbance
        if d.burst_every_s <= 0.0:
            return volts
        if self.burst_left == 0:
            self.burst_left = self._event_samples(d.burst_every_s, d.burst_max_s)
        if self.burst_left > 1:  # the answer to the burst's last sample gets through
            self.burst_left -= 1
            return self.held_command
        self.burst_left = 0
        self.held_command = volts
        return volts

    def advance(self, volts: float) -> None:
        d = self.disturbance
        volts = self._burst_command(volts)
        self._queue.append(self.rig.clamp(volts) if np.isfinite(volts) else 0.0)
        commanded = self._queue.popleft()
        interval = self.dt
        if d.jitter_s > 0.0:
            interval = float(np.clip(self.dt + self._rng.normal(0.0, d.jitter_s),
                                     0.25 * self.dt, 4.0 * self.dt))
        if d.actuator_lag_s > 0.0:
            self.applied = self.amplifier
            self.amplifier += (1.0 - math.exp(-interval / d.actuator_lag_s)) * (
                commanded - self.amplifier)
        else:
            self.applied = commanded
        if d.torque_noise > 0.0:
            self.rig.extra_torque = float(self._rng.normal(0.0, d.torque_noise))
        self.x = self.rig.step(self.x, self.applied, interval, self.substeps)
        self.steps += 1
        self.t += interval


# --- metrics ----------------------------------------------------------------------------------
@dataclass(frozen=True)
class Performance:
    """Figures of merit of one run (angles in deg, commands in V, times in s).

    Attributes
    ----------
    success : bool
        Every pendulum within ``TOLERANCE_DEG`` of its target from ``settle_s`` to the end,
        at least ``HOLD_S`` s, and no fault.
    settle_s : float or None
        Time from which every pendulum stays within tolerance to the end of the run.
    balance_s : float or None
        First entry into balance mode.
    peak_volts : float
        Largest ``|u|``.
    energy : float
        Integral of u^2 dt, V^2 s.
    smoothness : float or None
        RMS of the per-sample command change in balance mode, V.
    max_step_steady : float or None
        Largest per-sample ``|du|`` in the steady window, V.
    arm_excursion_deg : float
        Largest ``|arm angle|``.
    arm_return_s : float or None
        Time after the last entry into balance from which the arm stays within
        ``TOLERANCE_DEG`` of its zero to the end.
    rms_pendulum_deg, arm_error_deg, rms_volts : float or None
        Steady balance (the last ``STEADY_WINDOW_S`` s, when the run succeeded): RMS of the
        pendulum errors, RMS arm error from zero, RMS command.
    """

    success: bool
    settle_s: float | None
    balance_s: float | None
    peak_volts: float
    energy: float
    smoothness: float | None
    max_step_steady: float | None
    arm_excursion_deg: float
    arm_return_s: float | None
    rms_pendulum_deg: float | None
    arm_error_deg: float | None
    rms_volts: float | None

    def as_dict(self) -> dict[str, Any]:
        """JSON-ready dict."""
        return asdict(self)


def _rms(values: np.ndarray) -> float:
    return float(math.sqrt(np.mean(np.square(values)))) if values.size else 0.0


def _stays_from(t: np.ndarray, inside: np.ndarray) -> int | None:
    """Index from which ``inside`` holds to the end (None: not even the last sample)."""
    outside = np.flatnonzero(~inside)
    start = 0 if outside.size == 0 else int(outside[-1]) + 1
    return start if start < len(t) else None


def performance(t: Array, x: Array, volts: Array, modes: Sequence[str], target: Array,
                dt: float, tolerance_deg: float = TOLERANCE_DEG, hold_s: float = HOLD_S,
                steady_window_s: float = STEADY_WINDOW_S) -> Performance:
    """The figures of merit of a run from its samples.

    Parameters
    ----------
    t : (N,) array
        Sample times, s.
    x : (N, 2n) array
        True states, rad and rad/s, contract order.
    volts : (N,) array
        Command computed at each sample, V.
    modes : (N,) sequence of str
        Controller mode at each sample.
    target : (n - 1,) array
        Pendulum angles of the balance equilibrium, rad.
    dt : float
        Nominal sample period (energy integral), s.
    """
    t = np.asarray(t, dtype=float)
    x = np.asarray(x, dtype=float)
    volts = np.asarray(volts, dtype=float)
    modes = np.asarray(modes)
    n = len(np.atleast_1d(target)) + 1
    if t.size == 0:
        return Performance(False, None, None, 0.0, 0.0, None, None, 0.0, None, None, None,
                           None)
    errors = np.degrees(np.abs(wrap_angle(x[:, 1:n] - np.asarray(target, dtype=float))))
    worst = errors.max(axis=1)
    settle = _stays_from(t, worst <= tolerance_deg)
    faulted = bool(np.any(modes == 'fault'))
    held = float(t[-1] - t[settle]) if settle is not None else 0.0
    success = settle is not None and not faulted and held >= hold_s - 1e-9
    balance = np.flatnonzero(modes == 'balance')
    in_balance = modes == 'balance'
    du = np.diff(volts)
    both = in_balance[1:] & in_balance[:-1]
    smoothness = _rms(du[both]) if np.any(both) else None
    arm_deg = np.degrees(x[:, 0])
    arm_return = None
    entries = np.flatnonzero(in_balance[1:] & ~in_balance[:-1]) + 1
    if balance.size:
        last_entry = int(entries[-1]) if entries.size else int(balance[0])
        start = _stays_from(t[last_entry:], np.abs(arm_deg[last_entry:]) <= tolerance_deg)
        if start is not None:
            arm_return = float(t[last_entry + start] - t[last_entry])
    steady = {'max_step_steady': None, 'rms_pendulum_deg': None, 'arm_error_deg': None,
              'rms_volts': None}
    if success:
        window = t >= t[-1] - steady_window_s + 1e-12
        idx = np.flatnonzero(window)
        steady = {'max_step_steady': float(np.max(np.abs(du[idx[1:] - 1]))) if idx.size > 1
                  else 0.0,
                  'rms_pendulum_deg': _rms(errors[window]),
                  'arm_error_deg': _rms(arm_deg[window]),
                  'rms_volts': _rms(volts[window])}
    return Performance(
        success=bool(success), settle_s=float(t[settle]) if settle is not None else None,
        balance_s=float(t[balance[0]]) if balance.size else None,
        peak_volts=float(np.max(np.abs(volts))), energy=float(np.sum(volts ** 2) * dt),
        smoothness=smoothness, arm_excursion_deg=float(np.max(np.abs(arm_deg))),
        arm_return_s=arm_return, **steady)


# --- running cases ----------------------------------------------------------------------------
@dataclass(frozen=True)
class Case:
    """One simulated run: a rig config (flat values), a controller, a disturbance, a draw."""

    values: Mapping[str, Any]
    controller: str
    overrides: Mapping[str, Any]
    condition: str
    disturbance: Disturbance
    draw: int
    seed: int
    duration: float
    keep_trace: bool = False


@dataclass
class Outcome:
    """A case's result (the trace only when asked for)."""

    controller: str
    condition: str
    draw: int
    performance: Performance
    trace: dict[str, np.ndarray] | None = field(default=None, repr=False)


def case_configs(values: Mapping[str, Any], overrides: Mapping[str, Any], d: Disturbance,
                 seed: int) -> tuple[RigConfig, RigConfig]:
    """(controller's config, plant's config) of a case: the controller's ``overrides`` on the
    nominal model at the case's rate; the plant gets the model error and the encoder noise."""
    overrides = dict(overrides)
    if d.sample_rate_hz is not None:
        overrides['timing.sample_rate_hz'] = d.sample_rate_hz
    cfg = RigConfig({**values, **overrides})
    plant_changes: dict[str, Any] = {'sensing.seed': int(seed % (2 ** 31))}
    if d.encoder_noise_counts > 0.0:
        plant_changes['sensing.noise_std_rad'] = (
            d.encoder_noise_counts * 2.0 * math.pi / cfg.values['sensing.counts_per_rev'])
    if d.model_spread > 0.0:
        factors = perturbed_values(cfg, np.random.default_rng(seed), d.model_spread)
        plant_changes.update({k: cfg.values[k] * f for k, f in factors.items()})
    plant_cfg = cfg.with_values(**{k.replace('.', '__'): v for k, v in plant_changes.items()})
    return cfg, plant_cfg


def run_case(case: Case) -> Outcome:
    """Simulate one case from hanging rest and score it."""
    cfg, plant_cfg = case_configs(case.values, case.overrides, case.disturbance, case.seed)
    rig = cfg.rig()
    # The per-sample law on floats (the same commands as the reference, test/test_fast.py).
    controller = FastSwitchingController.from_controller(cfg.controller_core(rig))
    controller.enable(True)
    timing = cfg.timing()
    sim = DisturbedSimulator(plant_cfg.rig(), plant_cfg.sensing(), cfg.dt, cfg.initial_state(),
                             timing.command_delay_samples, timing.substeps, case.disturbance,
                             case.seed + 1)
    trace = run_closed_loop(sim, controller, case.duration, sim.delivered).arrays()
    perf = performance(trace['t'], trace['x'], trace['volts'], trace['mode'], cfg.target(),
                       cfg.dt)
    return Outcome(case.controller, case.condition, case.draw, perf,
                   trace if case.keep_trace else None)


def case_seed(seed: int, condition: str, draw: int) -> int:
    """Seed of draw ``draw`` of ``condition`` in a benchmark of ``seed``.

    A stream of its own per (seed, condition, draw): benchmarks of different seeds share no
    draw (with seed + 1000 (condition index) + draw, seeds 0, 3 and 7 had shared 93-97 of 100),
    and a condition's draws do not depend on which other conditions run.
    """
    tag = zlib.crc32(condition.encode())  # stable across processes, unlike hash()
    return int(np.random.SeedSequence([seed, tag, draw]).generate_state(1)[0])


def make_cases(values: Mapping[str, Any], controllers: Mapping[str, Mapping[str, Any]],
               conditions: Sequence[str], draws: int, seed: int, duration: float,
               nominal_duration: float) -> list[Case]:
    """Every case of a benchmark: per controller (name -> overrides) the nominal run, then
    ``draws`` draws of each condition (one for a deterministic condition).  Draw ``i`` of a
    condition gets the same seed for every controller, so controllers meet the same plants
    and noise."""
    for name, overrides in controllers.items():
        check_controller(name, overrides, values)
    unknown = [c for c in conditions if c not in CONDITIONS]
    if unknown:
        raise ScoreError(f'unknown condition {unknown[0]!r}; choose from '
                         + ', '.join(CONDITIONS))
    cases = []
    for name, overrides in controllers.items():
        cases.append(Case(values, name, overrides, 'nominal', Disturbance(), 0, seed,
                          nominal_duration, keep_trace=True))
        for cond in conditions:
            d = CONDITIONS[cond]
            for i in range(draws if d.random else 1):
                cases.append(Case(values, name, overrides, cond, d, i,
                                  case_seed(seed, cond, i), duration))
    return cases


def run_cases(cases: Sequence[Case], workers: int = 2) -> list[Outcome]:
    """Run cases, in ``workers`` processes when more than one."""
    if workers <= 1:
        return [run_case(c) for c in cases]
    with ProcessPoolExecutor(max_workers=workers) as pool:
        return list(pool.map(run_case, cases, chunksize=1))


def success_table(outcomes: Sequence[Outcome]) -> dict[str, dict[str, float]]:
    """condition -> controller -> success fraction (nominal included)."""
    table: dict[str, dict[str, list[bool]]] = {}
    for o in outcomes:
        table.setdefault(o.condition, {}).setdefault(o.controller, []).append(
            o.performance.success)
    return {cond: {name: sum(v) / len(v) for name, v in row.items()}
            for cond, row in table.items()}
