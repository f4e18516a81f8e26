"""score of a trained policy (`--policy`): a file's policy runs the benchmark's cases like a
controller, from a start near upright when it balances only."""
import json
import pickle
import sys
import zipfile

import numpy as np
import pytest

from rotpend_ros.core.config import RigConfig
from rotpend_ros.core.control.policy import LinearPolicy, observation, PolicyController
from rotpend_ros.core.control.policy import PolicyError
from rotpend_ros.envs import RotaryPendulumEnv
from rotpend_ros.envs.sb3 import SB3Policy
from rotpend_ros.ros.paths import config_file
from rotpend_ros.tools import score as score_tool

CFG = RigConfig.from_file(config_file('furuta.yaml'))


def lqr_policy(cfg: RigConfig = CFG) -> LinearPolicy:
    """The configured balance gain as a linear policy on the environments' observation:
    near upright sin q = q (arm and pendulum near 0), the rates as they are, and the pending
    command (its last entry, scaled by the voltage limit) with the delay gain."""
    k = cfg.controller_core().balance
    n, volts = cfg.n_dof, float(cfg.values['actuator.voltage_limit'])
    return LinearPolicy(np.concatenate([-k.k_state[:n], np.zeros(n), -k.k_state[n:],
                                        [-k.k_delay * volts]]), 0.0, 'balance')


@pytest.mark.slow
def test_a_linear_policy_is_scored_like_a_controller_from_a_balance_start(tmp_path, capsys):
    lqr, idle = tmp_path / 'lqr.npz', tmp_path / 'idle.npz'
    lqr_policy().save(lqr)
    LinearPolicy(np.zeros(7), 0.0, 'balance').save(idle)  # 0 V: the pendulum falls
    out = tmp_path / 's.json'
    assert score_tool.main(['--policy', str(lqr), '--policy', str(idle), '--start', 'balance',
                            '--controller', 'configured', '--condition', 'delay_1',
                            '--duration', '6', '--nominal-duration', '6', '--workers', '1',
                            '--out', str(out)]) == 0
    text = capsys.readouterr().out
    assert 'start: at rest, every pendulum 3 deg from upright (balance only' in text
    header = next(line for line in text.splitlines() if 'configured' in line)
    assert header.split() == ['configured', 'lqr', 'idle']
    report = json.loads(out.read_text())
    nominal = report['rigs']['furuta']['nominal']
    assert nominal['configured']['success'] and nominal['lqr']['success']
    assert not nominal['idle']['success']
    assert report['rigs']['furuta']['success']['delay_1'] == {
        'configured': 1.0, 'lqr': 1.0, 'idle': 0.0}
    assert report['policies'] == {'lqr': str(lqr), 'idle': str(idle)}
    runs = report['runs']['furuta']
    assert [r[:2] for r in runs] == [[c, k] for c in ('configured', 'lqr', 'idle')
                                     for k in ('nominal', 'delay_1')]


@pytest.mark.unit
def test_the_policy_sees_the_environments_observation():
    env = RotaryPendulumEnv('furuta', task='balance')
    obs, info = env.reset(seed=3)
    seen = []
    controller = PolicyController(lambda o: seen.append(o) or np.array([0.5]), CFG.n_dof,
                                  float(CFG.values['actuator.voltage_limit']), True)
    s = env.sim.sample()
    assert controller.update(np.concatenate([s.position, s.velocity]), CFG.dt) == 0.5
    np.testing.assert_array_equal(seen[0], obs)  # nothing pending at the start
    obs, *_ = env.step(np.array([0.5]))
    s = env.sim.sample()
    controller.update(np.concatenate([s.position, s.velocity]), CFG.dt)
    np.testing.assert_array_equal(seen[1], obs)  # the pending 0.5 V as the environment has it
    assert controller.mode.value == 'balance'
    assert observation(np.zeros(2), np.array([0.0, 1e3]), 6.0, 12.0)[-2:].tolist() == [
        100.0, 0.5]  # rates clipped, the pending command scaled


@pytest.mark.unit
@pytest.mark.parametrize('args, message', [
    (['--policy', '{lqr}'], "policy 'lqr' balances only (task balance): add --start balance"),
    (['--policy', '{dir}/p.txt', '--start', 'balance'], 'a policy file is .npz'),
    (['--policy', '{dir}/none.npz', '--start', 'balance'], 'not a readable .npz file'),
    (['--policy', '{dir}/bare.npz', '--start', 'balance'], "no field 'weights' (fields: bias)"),
    (['--policy', '{dir}/sac.zip', '--start', 'balance'],
     'a stable-baselines3 model, and stable-baselines3 is not installed'),
    (['--policy', '{dir}/other.zip', '--start', 'balance'],
     "names no stable-baselines3 algorithm ('mylib.policies')"),
])
def test_a_policy_file_score_cannot_take_is_a_one_line_error(args, message, tmp_path,
                                                             capsys, monkeypatch):
    lqr_policy().save(tmp_path / 'lqr.npz')
    np.savez(tmp_path / 'bare.npz', bias=1.0)
    (tmp_path / 'p.txt').write_text('weights')
    for name, module in (('sac.zip', 'stable_baselines3.sac.policies'),
                         ('other.zip', 'mylib.policies')):
        with zipfile.ZipFile(tmp_path / name, 'w') as z:  # what SB3's save writes first
            z.writestr('data', json.dumps({'policy_class': {'__module__': module}}))
    monkeypatch.setitem(sys.modules, 'stable_baselines3', None)  # not installed, whatever is
    args = [a.format(lqr=tmp_path / 'lqr.npz', dir=tmp_path) for a in args]
    assert score_tool.main(args + ['--out', str(tmp_path / 's.json')]) == 1
    err = capsys.readouterr().err
    assert message in err and 'Traceback' not in err and err.count('\n') == 1, err


@pytest.mark.unit
def test_policies_travel_to_workers_by_value_or_by_path(tmp_path):
    policy = lqr_policy()
    policy.save(tmp_path / 'p.npz')
    loaded = LinearPolicy.load(tmp_path / 'p.npz')
    again = pickle.loads(pickle.dumps(loaded))
    obs = np.linspace(-1.0, 1.0, 7)
    assert again(obs) == policy(obs) and again.task == 'balance'
    sb3 = SB3Policy(tmp_path / 'm.zip')
    sb3._model = object()  # a loaded model stays in its process
    assert pickle.loads(pickle.dumps(sb3)).__dict__ == {'path': str(tmp_path / 'm.zip'),
                                                        '_model': None}
    with pytest.raises(PolicyError, match="'task' is 'walk'"):
        np.savez(tmp_path / 'w.npz', weights=np.zeros(7), task='walk')
        LinearPolicy.load(tmp_path / 'w.npz')
