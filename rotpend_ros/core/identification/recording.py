"""A recorded experiment (MCAP, as ``excite`` writes it) as an identification Trajectory.

``excite`` records joint_states and, on ``excite/command``, the command that answered each
sample (header.stamp = the sample's stamp, effort[0] = volts), so commands pair with samples
exactly by stamp; Float64 motor_command carries no stamp and cannot be paired reliably.
A sample the experiment did not answer keeps the previous command (the amplifier held it).
Samples are put on their uniform grid (stamps / median period); a few missing samples
(best-effort transport) are filled, angles linearly and the command held as the plant held
it (and flagged, so the fit leaves out the equations that depend on them), and a longer gap
(a stalled host) splits the run into segments, each fitted on its own equations.
"""
from __future__ import annotations

from pathlib import Path
from typing import Sequence

import numpy as np

from rotpend_ros.core.topics import JOINT_STATES
from rotpend_ros.core.messages.bag import BagError, iter_decoded, read_run
from rotpend_ros.core.identification.recorded import IdentificationError, Trajectory

EXCITE_TOPIC = 'excite/command'
JOINT_STATE_TYPE = 'sensor_msgs/msg/JointState'
#: longest run of missing samples filled in, samples
MAX_FILLED_GAP = 10
#: shortest stretch between longer gaps that is used, s
MIN_SEGMENT_S = 2.0


def _excite_commands(path: Path) -> tuple[np.ndarray, np.ndarray]:
    stamps, volts = [], []
    for topic, typ, _, msg in iter_decoded(path):
        if topic.endswith('/' + EXCITE_TOPIC) and typ == JOINT_STATE_TYPE and msg.effort:
            stamps.append(msg.header.stamp.sec + 1e-9 * msg.header.stamp.nanosec)
            volts.append(float(msg.effort[0]))
    return np.array(stamps), np.array(volts)


def trajectories_from_recording(path: str | Path, joint_names: Sequence[str],
                                delay_samples: int = 1, namespace: str | None = None
                                ) -> list[Trajectory]:
    """The run recorded in ``path`` for a plant with ``joint_names``, as uniform segments
    (split where more than :data:`MAX_FILLED_GAP` samples are missing; segments shorter than
    :data:`MIN_SEGMENT_S` are left out).

    Raises
    ------
    IdentificationError
        Not readable, no joint_states or excite/command, another plant's joints, too short.
    """
    path = Path(path)
    try:
        run = read_run(path, require=(JOINT_STATES,), namespace=namespace)
        stamps, volts = _excite_commands(path)
    except BagError as err:
        raise IdentificationError(str(err)) from None
    js = run.joint_states
    if len(stamps) == 0:
        raise IdentificationError(f'{path}: no {EXCITE_TOPIC} messages: record the experiment '
                                  'with `excite --record` (it pairs each command with its '
                                  'sample)')
    names = list(js.names)
    if sorted(names) != sorted(joint_names):
        raise IdentificationError(f'{path}: joints {names} were recorded, the config\'s plant '
                                  f'has {list(joint_names)}: a recording of another plant type')
    order = [names.index(j) for j in joint_names]
    # Each sample once (lockstep re-publishes the first one until it is answered).
    t, first = np.unique(js.stamp_s, return_index=True)
    q = js.position[first][:, order]
    answered = dict(zip(np.round(stamps, 9), volts))
    keys = np.round(t, 9)
    has = np.array([k in answered for k in keys])
    if has.sum() < 3:
        raise IdentificationError(f'{path}: only {int(has.sum())} samples with a command')
    span = slice(int(np.argmax(has)), len(has) - int(np.argmax(has[::-1])))
    t, q, keys, has = t[span], q[span], keys[span], has[span]
    # A sample the experiment did not answer (its process was late) left the previous
    # set-point on the amplifier: the command holds.
    last = np.maximum.accumulate(np.where(has, np.arange(len(has)), 0))
    u = np.array([answered[keys[i]] for i in last])
    segments = _on_grid(path, t, q, u, tuple(joint_names), delay_samples)
    if not segments:
        raise IdentificationError(f'{path}: no stretch of {MIN_SEGMENT_S} s without a gap of '
                                  f'more than {MAX_FILLED_GAP} samples: record again, or on a '
                                  'less loaded machine')
    return segments


def _on_grid(path: Path, t: np.ndarray, q: np.ndarray, u: np.ndarray,
             joint_names: tuple[str, ...], delay_samples: int) -> list[Trajectory]:
    dt = float(np.median(np.diff(t)))
    index = np.round((t - t[0]) / dt).astype(int)
    breaks = np.flatnonzero(np.diff(index) > MAX_FILLED_GAP + 1) + 1
    out = []
    for part, (a, b) in enumerate(zip([0, *breaks], [*breaks, len(t)])):
        idx = index[a:b] - index[a]
        if idx[-1] * dt < MIN_SEGMENT_S:
            continue
        grid = np.arange(idx[-1] + 1)
        q_grid = np.column_stack([np.interp(grid, idx, q[a:b, j]) for j in range(q.shape[1])])
        held = np.searchsorted(idx, grid, side='right') - 1  # the last command at or before
        name = path.name if len(breaks) == 0 else f'{path.name}[{part}]'
        filled = np.ones(len(grid), dtype=bool)
        filled[idx] = False
        out.append(Trajectory(t[a] + grid * dt, q_grid, u[a:b][held], joint_names,
                              source=name, delay_samples=delay_samples, filled=filled))
    return out
