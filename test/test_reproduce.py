"""Paper reproduction commands on short horizons: PNGs written, figures that can be checked."""
from __future__ import annotations

import json

import pytest

from rotpend_ros.tools import reproduce_000, reproduce_002


def last_json(capsys) -> dict:
    return json.loads(capsys.readouterr().out.strip().splitlines()[-1])


@pytest.mark.slow
def test_reproduce_000_short(tmp_path, capsys):
    assert reproduce_000.main(['--out', str(tmp_path), '--short']) == 0
    report = last_json(capsys)
    for png in report['png']:
        assert (tmp_path / png.split('/')[-1]).stat().st_size > 10_000
    fig = report['figures']
    nonlinear, linear = 'fig4 nonlinear (ERRATA term restored)', 'fig4 linear (eq 30)'
    # Small oscillation about hanging: periods near ERRATA's 1.19 s and 0.98 s (two coupled
    # modes beat, so a 4 s record measures each within a few per cent) ...
    assert fig[f'{nonlinear} pendulum1']['period_s'] == pytest.approx(1.19, rel=0.03)
    assert fig[f'{nonlinear} pendulum2']['period_s'] == pytest.approx(0.98, rel=0.05)
    # ... and the nonlinear model agrees with the linear model eq 30 there.
    for j in (1, 2):
        assert fig[f'{nonlinear} pendulum{j}']['period_s'] == pytest.approx(
            fig[f'{linear} pendulum{j}']['period_s'], rel=0.01)
    # Released 68/70 deg from upright: a large swing about hanging, slower than the small one
    # and decaying (viscous friction and the motor's back-EMF braking).
    big = fig['fig3 nonlinear (ERRATA term restored) pendulum1']
    assert big['amplitude_deg'] == pytest.approx(180 - 68, abs=0.5)
    assert big['period_s'] > 1.19 and big['amplitude_ratio_per_cycle'] < 1.0


@pytest.mark.unit
def test_reproduce_002_short(tmp_path, capsys):
    assert reproduce_002.main(['--out', str(tmp_path), '--short']) == 0
    report = last_json(capsys)
    assert len(report['png']) == 3
    for png in report['png']:
        assert (tmp_path / png.split('/')[-1]).stat().st_size > 10_000
    checks = report['checks']
    signs = {name: c['2k2k3-k1k4'] for name, c in checks.items()}
    assert signs['config'] > 0 and signs['negative'] < 0
    assert abs(signs['degenerate']) < 1e-12 * abs(signs['config'])
    for c in checks.values():
        for kind in ('max', 'min'):
            e = c[kind]
            # The refined numerical extremum has the paper's value and lies on its set, and
            # every near-extremal grid point does too.
            assert e['numerical'] == pytest.approx(e['paper'], rel=1e-9)
            assert e['location_residual'] < 1e-6
            assert e['grid_points_near'] > 0
            assert e['grid_worst_residual'] < 3 * e['grid_spacing']
    # ERRATA: on eq 12's printed line K_u2 takes its maximum, not the minimum.
    degenerate = checks['degenerate']
    assert degenerate['eq12_printed_line_k_u2'] == pytest.approx(degenerate['max']['paper'],
                                                                 rel=1e-9)
    # ERRATA: eq 15 is K K_u2, and only for uniform rods with L1 = 2 l1 (the config's rods).
    assert checks['config']['eq15']['uniform_rods']
    assert checks['config']['eq15']['relative_gap_to_K_Ku2'] < 1e-12
    assert checks['negative']['eq15']['relative_gap_to_K_Ku2'] > 0.1
