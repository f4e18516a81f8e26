"""A recorded experiment (MCAP, as ``excite`` writes it) as an identification Trajectory.

``excite`` records joint_states and, on ``excite/command``, the command that answered each
sample (header.stamp = the sample's stamp, effort[0] = volts), so commands pair with samples
exactly by stamp; Float64 motor_command carries no stamp and cannot be paired reliably.
A sample the experiment did not answer keeps the previous command (the amplifier held it).
Samples are put on their uniform grid (stamps / median period); a few missing samples
(best-effort transport) are filled, angles linearly and the command held as the plant held
it, and a longer gap is refused with its place and length.
"""
from __future__ import annotations

from pathlib import Path
from typing import Sequence

import numpy as np

from rotpend_ros.core.bag import BagError, iter_decoded, read_run
from rotpend_ros.core.identification.trajectory import IdentificationError, Trajectory

EXCITE_TOPIC = 'excite/command'
JOINT_STATE_TYPE = 'sensor_msgs/msg/JointState'
#: longest run of missing samples filled in, samples
MAX_FILLED_GAP = 10


def _excite_commands(path: Path) -> tuple[np.ndarray, np.ndarray]:
    stamps, volts = [], []
    for topic, typ, _, msg in iter_decoded(path):
        if topic.endswith('/' + EXCITE_TOPIC) and typ == JOINT_STATE_TYPE and msg.effort:
            stamps.append(msg.header.stamp.sec + 1e-9 * msg.header.stamp.nanosec)
            volts.append(float(msg.effort[0]))
    return np.array(stamps), np.array(volts)


def trajectory_from_recording(path: str | Path, joint_names: Sequence[str],
                              delay_samples: int = 1, namespace: str | None = None
                              ) -> Trajectory:
    """The run recorded in ``path`` for a plant with ``joint_names``.

    Raises
    ------
    IdentificationError
        Not readable, no joint_states or excite/command, another plant's joints, a gap in
        the samples too long to fill, too short.
    """
    path = Path(path)
    try:
        run = read_run(path, require=('joint_states',), namespace=namespace)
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
    return _on_grid(path, t, q, u, tuple(joint_names), delay_samples)


def _on_grid(path: Path, t: np.ndarray, q: np.ndarray, u: np.ndarray,
             joint_names: tuple[str, ...], delay_samples: int) -> Trajectory:
    dt = float(np.median(np.diff(t)))
    index = np.round((t - t[0]) / dt).astype(int)
    steps = np.diff(index)
    if np.any(steps > MAX_FILLED_GAP + 1):
        k = int(np.argmax(steps))
        raise IdentificationError(f'{path}: {steps[k] - 1} samples missing at '
                                  f'{t[k] - t[0]:.3f} s (at most {MAX_FILLED_GAP} are filled): '
                                  'record again, or on a less loaded machine')
    grid = np.arange(index[-1] + 1)
    t_grid = t[0] + grid * dt
    q_grid = np.column_stack([np.interp(grid, index, q[:, j]) for j in range(q.shape[1])])
    held = np.searchsorted(index, grid, side='right') - 1  # the last command at or before
    return Trajectory(t_grid, q_grid, u[held], joint_names, source=path.name,
                      delay_samples=delay_samples)
