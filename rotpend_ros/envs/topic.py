"""The gymnasium environment over the topics: step a running simulator_node or driver_node.

Same observation, action, reward, termination and success as
:class:`~rotpend_ros.envs.rotary.RotaryPendulumEnv` (scored on the published, measured state:
there is no true state on a rig), so a policy trained on the core simulation runs on the DDS
path unchanged.  ``step`` publishes the action on ``motor_command`` and waits for the next
``joint_states``:

* ``lockstep=True`` (simulator with ``simulator.lockstep: true``): the simulator advances one
  sample per command, so an episode is the core simulation's, sample for sample (tested);
  choose ``simulator.lockstep_timeout`` above the policy's thinking time.
* ``lockstep=False`` (real time, a simulator or a driver): the observation is the first sample
  stamped after the command was sent; the policy must answer within a sample period.

``reset`` calls the simulator's ``reset`` service (back to its ``simulator.initial_state``);
with ``reset_service=None`` (a driver: nobody can hang the pendulum back for you) it only waits
for a fresh sample.  A driver must be armed first (``driver_node/enable``, within its command
watchdog of a step: it arms only for a live commander).  No controller_node may run in the
namespace: it would publish motor_command too.  A sample that does not come
within ``timeout`` truncates the episode with ``info['timed_out']``.
"""
from __future__ import annotations

import math
import time
from typing import Any, Callable

import gymnasium as gym
import numpy as np
import rclpy
from rclpy.context import Context
from rclpy.executors import SingleThreadedExecutor
from sensor_msgs.msg import JointState
from std_msgs.msg import Float64
from std_srvs.srv import Trigger

from rotpend_ros.core.topics import JOINT_STATES, MOTOR_COMMAND
from rotpend_ros.core.measure.joint_map import JointMap
from rotpend_ros.envs.rotary import RotaryPendulumEnv
from rotpend_ros.ros.contract import SENSOR_QOS


class TopicPendulumEnv(RotaryPendulumEnv):
    """Steps a rig over joint_states / motor_command (see the module docstring).

    Parameters
    ----------
    rig : str, path or RigConfig
        The config the simulator or driver runs (for sizes, limits, weights and timing).
    task : {'swing_up', 'balance'}
    namespace : str
        The rig's namespace ('' or e.g. '/rig1').
    lockstep : bool
        The simulator runs in lockstep mode (else real time).
    reset_service : str or None
        Trigger service that resets the plant ('reset' for simulator_node), or None.
    timeout : float
        Longest wait for a sample or the reset service, s.
    **kwargs
        ``episode_seconds``, ``success_hold_s``, ``tolerance_deg`` of RotaryPendulumEnv.
    """

    def __init__(self, rig: Any = 'furuta', task: str = 'swing_up', namespace: str = '',
                 lockstep: bool = False, reset_service: str | None = 'reset',
                 timeout: float = 5.0, **kwargs: Any) -> None:
        allowed = {'episode_seconds', 'success_hold_s', 'tolerance_deg'}
        if set(kwargs) - allowed:
            raise ValueError(f'{sorted(set(kwargs) - allowed)}: not options of the topic '
                             'environment (model, noise and start are the running node\'s)')
        if not (math.isfinite(timeout) and timeout > 0.0):
            raise ValueError(f'timeout {timeout!r}: needs a positive number of seconds')
        super().__init__(rig, task, **kwargs)
        self.lockstep = lockstep
        self.timeout = timeout
        self.rig = self.cfg.rig()
        self.delayed = self.cfg.values['timing.command_delay_samples'] > 0
        self.joint_map = JointMap(self.cfg.plant().joint_names)
        self.commands_clamped = 0
        self.commands_rejected = 0
        self.context = Context()
        rclpy.init(context=self.context)
        self.node = rclpy.create_node('gym_env', namespace=namespace, context=self.context)
        self.executor = SingleThreadedExecutor(context=self.context)
        self.executor.add_node(self.node)
        self.received = 0
        self.latest: tuple[int, np.ndarray] | None = None  # (stamp ns, state)
        self.node.create_subscription(JointState, JOINT_STATES, self._on_state, SENSOR_QOS)
        self.command_pub = self.node.create_publisher(Float64, MOTOR_COMMAND, SENSOR_QOS)
        self.reset_client = (self.node.create_client(Trigger, reset_service)
                             if reset_service else None)
        self._stamp0 = 0
        self._x: np.ndarray | None = None

    # --- gymnasium API ---------------------------------------------------------------------
    def reset(self, *, seed: int | None = None, options: dict[str, Any] | None = None
              ) -> tuple[np.ndarray, dict[str, Any]]:
        """Reset the simulator (if a reset service is given) and wait for a fresh sample."""
        gym.Env.reset(self, seed=seed)
        self._begin()
        self.timed_out = False
        # A command sent before the node matched our publisher would be lost.
        if not self._wait(lambda: self.command_pub.get_subscription_count() > 0):
            raise TimeoutError(f'nobody subscribes to '
                               f'{self.node.resolve_topic_name("motor_command")} within '
                               f'{self.timeout} s: is the simulator or driver running?')
        if self.reset_client is not None:
            self._call_reset()
        count, after = self.received, self._now_ns()
        if self.lockstep:
            # The simulator waits for a command: 0 V moves it one sample from its initial state.
            self.command_pub.publish(Float64(data=0.0))
        if not self._wait(lambda: self.received > count and (
                self.lockstep or self.latest[0] >= after)):  # received > count: latest set
            raise TimeoutError(f'no joint_states within {self.timeout} s on '
                               f'{self.node.resolve_topic_name("joint_states")}')
        self._stamp0, self._x = self.latest
        self._record(0.0, self._x)
        return self._observation(), self._info()

    def step(self, action: Any) -> tuple[np.ndarray, float, bool, bool, dict[str, Any]]:
        """Publish ``action`` (V) on motor_command and wait for the next joint_states."""
        if self._x is None:
            raise RuntimeError('call reset() before step()')
        volts = self._volts(action)
        if not math.isfinite(volts):
            self.commands_rejected += 1
            volts = 0.0
        elif self.rig.clamp(volts) != volts:
            self.commands_clamped += 1
            volts = self.rig.clamp(volts)
        self.pending = volts
        last_stamp, sent = self.latest[0], self._now_ns()
        self.command_pub.publish(Float64(data=volts))
        got = self._wait(lambda: self.latest[0] > (last_stamp if self.lockstep else sent))
        # (latest is set: reset() waited for a sample)
        if not got:
            self.timed_out = True
        self._x = self.latest[1]
        reward, terminated, truncated = self._score(
            (self.latest[0] - self._stamp0) * 1e-9, self._x)
        truncated = truncated or not got
        info = self._info()
        if terminated or truncated:
            info['summary'] = self._summary()
        return self._observation(), reward, terminated, truncated, info

    def close(self) -> None:
        """Zero command, then leave the DDS graph."""
        if self.context.ok():
            self.command_pub.publish(Float64(data=0.0))
            self.executor.shutdown()
            self.node.destroy_node()
            rclpy.try_shutdown(context=self.context)

    # --- helpers ---------------------------------------------------------------------------
    def _on_state(self, msg: JointState) -> None:
        x = self.joint_map.state(msg)
        if x is not None:
            stamp = msg.header.stamp.sec * 1_000_000_000 + msg.header.stamp.nanosec
            self.latest = (stamp, x)
            self.received += 1

    def _now_ns(self) -> int:
        return self.node.get_clock().now().nanoseconds

    def _wait(self, condition: Callable[[], bool]) -> bool:
        """Spin until ``condition`` holds (True) or the timeout passes (False)."""
        deadline = time.monotonic() + self.timeout
        while not condition():
            remaining = deadline - time.monotonic()
            if remaining <= 0.0:
                return False
            self.executor.spin_once(timeout_sec=min(remaining, 0.1))
        return True

    def _call_reset(self) -> None:
        name = self.reset_client.srv_name
        if not self.reset_client.wait_for_service(timeout_sec=self.timeout):
            raise TimeoutError(f'no reset service {name} within {self.timeout} s')
        future = self.reset_client.call_async(Trigger.Request())
        self.executor.spin_until_future_complete(future, timeout_sec=self.timeout)
        if not future.done() or not future.result().success:
            raise RuntimeError(f'reset service {name} did not succeed')

    def _observation(self) -> np.ndarray:
        n = self.n
        return self._encode(self._x[:n], self._x[n:], self.delayed)

    def _info(self) -> dict[str, Any]:
        return {'t': self._t[-1] if self._t else 0.0, 'state': self._x.copy(),
                'held_s': self.held_s,
                'is_success': self.held_s >= self.success_hold_s - 1e-9,
                'commands_clamped': self.commands_clamped,
                'commands_rejected': self.commands_rejected, 'timed_out': self.timed_out}
