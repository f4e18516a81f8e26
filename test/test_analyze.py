"""analyze: linear model, controllability, LQR and voltage headroom (in-process, process)."""
from __future__ import annotations

import json
import math
import os
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from rotpend_ros.core.control.lqr import is_controllable
from rotpend_ros.tools.analyze import main, parse_angle

ROOT = Path(__file__).resolve().parent.parent
PAPER = ROOT / 'config' / 'double_parallel.yaml'
STRONG = ROOT / 'config' / 'double_parallel_strong.yaml'
FLIP = np.diag([1.0, -1.0, -1.0, 1.0, -1.0, -1.0])


def table1_hanging_model() -> tuple[np.ndarray, np.ndarray]:
    """Paper 000 eq 30 from Table 1 (E1, F1, G1 as printed), paper sign convention."""
    j0, j1, j2, c0, c1, c2 = 0.06, 0.008, 0.002, 0.004, 0.0031, 0.00088
    m1, m2, l1, l2, big_l, g, km, kb, r = 0.25, 0.13, 0.24, 0.13, 0.172, 9.8, 0.005, 0.001, 2.0
    e = np.eye(6)
    e[3:, 3:] = [[j0 + (m1 + m2) * big_l ** 2, m1 * l1 * big_l, m2 * l2 * big_l],
                 [m1 * l1 * big_l, j1 + m1 * l1 ** 2, 0], [m2 * l2 * big_l, 0, j2 + m2 * l2 ** 2]]
    f = np.zeros((6, 6))
    f[:3, 3:] = np.eye(3)
    f[3, 3], f[4, 1], f[4, 4] = -(c0 + km * kb / r), -m1 * g * l1, -c1
    f[5, 2], f[5, 5] = -m2 * g * l2, -c2
    return np.linalg.solve(e, f), np.linalg.solve(e, [[0], [0], [0], [km / r], [0], [0]])


def run_json(capsys, *args: str) -> dict:
    assert main(list(args) + ['--json']) == 0
    return json.loads(capsys.readouterr().out)


@pytest.mark.unit
def test_json_gives_paper_eq30(capsys):
    report = run_json(capsys, '--config', str(PAPER), '--equilibrium', 'pi,pi')
    a_paper, b_paper = table1_hanging_model()
    a, b = np.array(report['A']), np.array(report['B'])
    np.testing.assert_allclose(a, FLIP @ a_paper @ FLIP, rtol=1e-9, atol=1e-9 * abs(a).max())
    np.testing.assert_allclose(b, FLIP @ b_paper, rtol=1e-9, atol=1e-9 * abs(b).max())


@pytest.mark.unit
def test_objective_equilibrium_report(capsys):
    report = run_json(capsys, '--config', str(PAPER), '--equilibrium', '0,pi')
    assert report['controllable'] is True
    a, b = np.array(report['A']), np.array(report['B'])
    assert is_controllable(a, b)
    open_loop = np.array(report['open_loop_eigenvalues'])
    assert open_loop.shape == (6, 2) and open_loop[:, 0].max() > 1.0
    k = np.array(report['K'])
    assert k.shape == (6,)
    closed = np.array(report['closed_loop_eigenvalues'])
    assert np.all(np.hypot(closed[:, 0], closed[:, 1]) < 1.0)  # discrete design: |z| < 1
    # The paper's weak motor: a 5 deg tilt of pendulum 1 needs far more than the limit.
    assert report['max_tilt_deg']['pendulum1'] < 5.0
    assert any('more voltage than' in w for w in report['warnings'])


@pytest.mark.unit
def test_strong_motor_takes_five_degrees(capsys):
    report = run_json(capsys, '--config', str(STRONG), '--equilibrium', '0,pi')
    assert report['max_tilt_deg']['pendulum1'] > 5.0
    assert report['warnings'] == []


@pytest.mark.unit
def test_max_tilt_is_where_the_peak_command_meets_the_limit(capsys):
    from rotpend_ros.core.studies.analysis import analyze, peak_command
    from rotpend_ros.core.config import RigConfig
    cfg = RigConfig.from_file(STRONG)
    result = analyze(cfg, [0.0, math.pi])
    tilt = math.radians(result.max_tilt_deg()[0])
    x0 = np.zeros(6)
    x0[1] = tilt
    assert peak_command(result.design, x0, 10.0) == pytest.approx(cfg.rig().voltage_limit)


@pytest.mark.unit
def test_text_and_furuta(capsys):
    assert main(['--config', str(ROOT / 'config' / 'furuta.yaml')]) == 0
    out = capsys.readouterr().out
    assert 'controllable: True' in out and 'K =' in out


@pytest.mark.unit
def test_bad_equilibrium_is_an_error(capsys):
    assert main(['--config', str(PAPER), '--equilibrium', '0.3,pi']) == 1
    assert 'not an equilibrium' in capsys.readouterr().err


@pytest.mark.unit
def test_parse_angle():
    assert parse_angle('-pi/2') == pytest.approx(-math.pi / 2)
    assert parse_angle('2*pi') == pytest.approx(2 * math.pi)
    assert parse_angle('0.25') == 0.25


@pytest.mark.process
def test_as_subprocess():
    env = dict(os.environ, PYTHONPATH=str(ROOT))
    out = subprocess.run([sys.executable, '-m', 'rotpend_ros.tools.analyze', '--config',
                          str(PAPER), '--equilibrium', '0,pi', '--json'],
                         capture_output=True, text=True, env=env, timeout=60, check=True)
    report = json.loads(out.stdout)
    assert report['controllable'] is True and len(report['K']) == 6
