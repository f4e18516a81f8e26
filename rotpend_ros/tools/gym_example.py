"""gym_example: the package's own controller as a policy in the gymnasium environment.

    python -m rotpend_ros.tools.gym_example [--rig furuta] [--task swing_up] [--episodes 3]
        [--randomise 0.1] [--seed 0]
    python -m rotpend_ros.tools.gym_example --via topics --lockstep [--namespace /rig1]
        (a running simulator_node, no controller_node; real time without --lockstep)

Runs seeded episodes of ``rotpend_ros/<Rig>-v0`` with :class:`~rotpend_ros.envs.policy.
ControllerPolicy` (swing-up + LQR, designed on the nominal model) and prints one JSON object
per episode (return, success, the BalanceSummary) and a last line with the success rate.
Needs the optional dependency gymnasium.
"""
from __future__ import annotations

import argparse
import json
import sys
from typing import Sequence


def run_episode(env, policy, seed: int) -> dict:
    """One episode; returns its return, length, success and summary."""
    observation, info = env.reset(seed=seed)
    policy.reset()
    total, steps = 0.0, 0
    while True:
        observation, reward, terminated, truncated, info = env.step(policy(observation))
        total += reward
        steps += 1
        if terminated or truncated:
            break
    return {'seed': seed, 'return': round(total, 4), 'steps': steps,
            'terminated': terminated, 'is_success': bool(info['is_success']),
            'final_mode': policy.mode, 'summary': info['summary']}


def main(argv: Sequence[str] | None = None) -> int:
    """Entry point; returns 0 when every episode succeeded, 1 otherwise (2: bad arguments)."""
    parser = argparse.ArgumentParser(prog='gym_example', description=__doc__.split('\n')[0])
    parser.add_argument('--rig', default='furuta', help='config name or params file')
    parser.add_argument('--task', default='swing_up', choices=('swing_up', 'balance'))
    parser.add_argument('--episodes', type=int, default=3)
    parser.add_argument('--seconds', type=float, default=None, help='episode length, s')
    parser.add_argument('--randomise', type=float, default=0.0,
                        help='model randomisation spread (0.1: parameters +-10 %%)')
    parser.add_argument('--seed', type=int, default=0)
    parser.add_argument('--hold', type=float, default=None,
                        help='seconds within 2 deg that count as success')
    parser.add_argument('--via', choices=('core', 'topics'), default='core',
                        help='core simulation, or a running simulator/driver over the topics')
    parser.add_argument('--lockstep', action='store_true', help='topics: lockstep simulator')
    parser.add_argument('--namespace', default='', help='topics: the rig\'s namespace')
    parser.add_argument('--no-reset', action='store_true',
                        help='topics: no reset service (a driver)')
    args = parser.parse_args(argv)
    try:
        from rotpend_ros.envs import ControllerPolicy, RotaryPendulumEnv
        if args.via == 'core':
            env = RotaryPendulumEnv(args.rig, task=args.task, episode_seconds=args.seconds,
                                    randomise=args.randomise, success_hold_s=args.hold)
        else:
            from rotpend_ros.envs.topic import TopicPendulumEnv
            env = TopicPendulumEnv(args.rig, task=args.task, namespace=args.namespace,
                                   lockstep=args.lockstep,
                                   reset_service=None if args.no_reset else 'reset',
                                   episode_seconds=args.seconds, success_hold_s=args.hold,
                                   timeout=20.0)
    except (ImportError, ValueError) as err:  # ConfigError is a ValueError
        print(f'gym_example: {err}', file=sys.stderr)
        return 2
    policy = ControllerPolicy(env.cfg)
    try:
        results = [run_episode(env, policy, args.seed + i) for i in range(args.episodes)]
    except TimeoutError as err:
        print(f'gym_example: {err}', file=sys.stderr)
        return 2
    finally:
        env.close()
    for result in results:
        print(json.dumps(result))
    rate = sum(r['is_success'] for r in results) / max(1, len(results))
    print(json.dumps({'rig': args.rig, 'task': args.task, 'via': args.via,
                      'episodes': len(results),
                      'success_rate': rate}))
    return 0 if rate == 1.0 else 1


if __name__ == '__main__':
    sys.exit(main())
