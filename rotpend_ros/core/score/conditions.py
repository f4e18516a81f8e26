"""The robustness table's rows: what the harness does to a run, under a name a shell takes.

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

from dataclasses import dataclass

from rotpend_ros.core.score.errors import unknown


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


@dataclass(frozen=True)
class Condition:
    """A row of the robustness table.

    Attributes
    ----------
    name : str
        The identifier a command line takes (``model_20``).
    label : str
        What the tables print (``model +-20 %``); it is also the tag of the condition's draw
        seeds (:func:`rotpend_ros.core.score.cases.case_seed`), so a label names its draws.
    disturbance : Disturbance
        What the harness does to the run.
    """

    name: str
    label: str
    disturbance: Disturbance


#: the nominal run's name (no disturbance; not a row of :data:`CONDITIONS`)
NOMINAL = 'nominal'

#: The robustness table's rows, in order: name -> condition.
CONDITIONS: dict[str, Condition] = {c.name: c for c in (
    Condition('model_30', 'model +-30 %', Disturbance(model_spread=0.3)),
    Condition('model_20', 'model +-20 %', Disturbance(model_spread=0.2)),
    Condition('model_10', 'model +-10 %', Disturbance(model_spread=0.1)),
    Condition('model_5', 'model +-5 %', Disturbance(model_spread=0.05)),
    Condition('encoder_noise', 'encoder noise 2 counts', Disturbance(encoder_noise_counts=2.0)),
    Condition('velocity_noise', 'velocity noise 0.5 rad/s', Disturbance(velocity_noise=0.5)),
    Condition('torque_noise', 'torque noise 0.02 N m', Disturbance(torque_noise=0.02)),
    Condition('actuator_lag', 'actuator lag 5 ms', Disturbance(actuator_lag_s=0.005)),
    Condition('delay_1', 'delay +1 sample', Disturbance(extra_delay=1)),
    Condition('delay_2', 'delay +2 samples', Disturbance(extra_delay=2)),
    Condition('delay_3', 'delay +3 samples', Disturbance(extra_delay=3)),
    Condition('rate_250', '250 Hz', Disturbance(sample_rate_hz=250.0)),
    Condition('jitter', 'jitter 0.3 ms', Disturbance(jitter_s=0.0003)),
    Condition('host_stalls', 'host stalls 4-70 ms each 1 s',
              Disturbance(stall_every_s=1.0, stall_max_s=0.07)),
    Condition('plant_bursts', 'plant bursts 4-70 ms each 1 s',
              Disturbance(burst_every_s=1.0, burst_max_s=0.07)),
)}


def condition(name: str) -> Condition:
    """The condition called ``name``.

    Raises
    ------
    ScoreError
        No condition has that name (the message names the closest).
    """
    if name not in CONDITIONS:
        raise unknown('condition', name, CONDITIONS)
    return CONDITIONS[name]


def label(name: str) -> str:
    """What the tables print for ``name`` (a condition or :data:`NOMINAL`)."""
    return CONDITIONS[name].label if name in CONDITIONS else name
