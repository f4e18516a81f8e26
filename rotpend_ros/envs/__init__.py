"""gymnasium environments of the three rigs (optional: needs ``pip install gymnasium``).

    import gymnasium as gym
    import rotpend_ros.envs  # registers the ids below
    env = gym.make('rotpend_ros/Furuta-v0', task='balance', randomise=0.1)

    from rotpend_ros.envs.topic import TopicPendulumEnv  # over the topics (needs rclpy)
    env = TopicPendulumEnv('furuta', lockstep=True)

    envs = gym.make_vec('rotpend_ros/Furuta-v0', num_envs=8, task='balance',
                        vectorization_mode='vector_entry_point')  # plants stepped together

Ids: ``rotpend_ros/Furuta-v0``, ``rotpend_ros/DoubleParallel-v0`` (paper 000's own weak motor),
``rotpend_ros/DoubleParallelStrong-v0``, ``rotpend_ros/DoubleSerial-v0``; keyword arguments are
those of :class:`~rotpend_ros.envs.rotary.RotaryPendulumEnv` (and ``num_envs`` for
:class:`~rotpend_ros.envs.vector.RotaryPendulumVectorEnv`).
"""
try:
    import gymnasium
except ImportError as err:  # an optional dependency: say which
    raise ImportError('rotpend_ros.envs needs gymnasium (optional dependency: '
                      'pip install gymnasium==1.4.0)') from err

from rotpend_ros.envs.policy import ControllerPolicy
from rotpend_ros.envs.rotary import RotaryPendulumEnv
from rotpend_ros.envs.vector import RotaryPendulumVectorEnv

#: gymnasium id -> rig config name
RIGS = {'rotpend_ros/Furuta-v0': 'furuta',
        'rotpend_ros/DoubleParallel-v0': 'double_parallel',
        'rotpend_ros/DoubleParallelStrong-v0': 'double_parallel_strong',
        'rotpend_ros/DoubleSerial-v0': 'double_serial'}

for _id, _rig in RIGS.items():
    if _id not in gymnasium.registry:
        gymnasium.register(id=_id, entry_point='rotpend_ros.envs.rotary:RotaryPendulumEnv',
                           vector_entry_point='rotpend_ros.envs.vector:RotaryPendulumVectorEnv',
                           kwargs={'rig': _rig}, disable_env_checker=False)

__all__ = ['ControllerPolicy', 'RotaryPendulumEnv', 'RotaryPendulumVectorEnv', 'RIGS']
