"""The soak: its pure figures on synthetic data with known answers."""
import numpy as np
import pytest

from rotpend_ros.core.device.wire_log import CommandRecord
from rotpend_ros.core.studies.soak import (balance_report, disturbances, GraphEvents, growth,
                                           wire_minutes)

DT = 0.002


@pytest.mark.unit
def test_disturbances_are_seeded_spaced_and_keep_clear_of_restarts():
    a = disturbances(600.0, seed=4, restart_every_s=180.0)
    assert a == disturbances(600.0, seed=4, restart_every_s=180.0)
    assert a != disturbances(600.0, seed=5, restart_every_s=180.0)
    restarts = [d.t for d in a if d.kind == 'restart']
    assert restarts == [180.0, 360.0, 540.0]
    impulses = [d for d in a if d.kind == 'impulse']
    gaps = np.diff([0.0] + [d.t for d in impulses])
    assert gaps.min() >= 10.0 - 1e-9 and len(impulses) >= 20
    assert all(0.003 <= abs(d.value) <= 0.008 for d in impulses)
    assert {np.sign(d.value) for d in impulses} == {-1.0, 1.0}
    assert not any(0 <= d.t - r < 10.0 for d in impulses for r in restarts)
    assert [d.t for d in a] == sorted(d.t for d in a)
    with pytest.raises(ValueError, match='positive duration'):
        disturbances(0.0, 1)


@pytest.mark.unit
def test_wire_minutes_count_late_and_missed_samples_per_minute():
    t = list(np.arange(0.0, 120.0, DT))
    del t[1000:1005]      # 5 samples missing in minute 0: one gap of 6 periods
    del t[40000:40001]    # one in minute 1 (index shifted by the first cut)
    cmds = [CommandRecord(x, i, True, 1) for i, x in enumerate(t)]
    rows = wire_minutes(cmds, 0.0, 120.0, DT)
    assert len(rows) == 2
    assert rows[0]['late'] == 1 and rows[0]['missed'] == 5
    assert rows[0]['gap_max_ms'] == pytest.approx(12.0)
    assert rows[1]['late'] == 1 and rows[1]['missed'] == 1
    assert (rows[0]['over_3'], rows[1]['over_3']) == (1, 0)  # 12 ms > 3 samples; 4 ms is not
    assert rows[0]['commands'] + rows[1]['commands'] == len(t)
    assert len(wire_minutes(cmds, 0.0, 120.02, DT)) == 2, 'a short last bin joins the last'
    # a disarmed stretch (ENABLE=0 Commands at the heartbeat period) is not late
    off = [CommandRecord(x, i, not 30.0 <= x < 33.0, 1) for i, x in enumerate(t)
           if not 30.0 <= x < 33.0 or round(x / DT) % 10 == 0]
    assert wire_minutes(off, 0.0, 120.0, DT)[0]['late'] == 1


@pytest.mark.unit
def test_balance_report_recoveries_and_time_held():
    t = np.arange(0.0, 30.0, 0.01)
    deg = np.zeros_like(t)
    deg[(t >= 10.0) & (t < 11.5)] = 10.0     # an impulse at 10 s, back in band at 11.5 s
    deg[(t >= 20.0)] = 40.0                   # one at 20 s that it never recovers from
    deg[(t >= 5.0) & (t < 5.5)] = 3.0         # a wobble before the first disturbance
    rep = balance_report(t, deg, [0.0, 10.0, 20.0], 30.0)
    assert rep.disturbances == 3 and rep.recoveries == 2
    assert rep.recovery_s == [0.0, 1.5, None]
    # in band after the recoveries: 10 s - 0.5 s wobble, and 8.5 s
    assert rep.held_pct == pytest.approx(100.0 * (9.5 + 8.5) / (10.0 + 8.5), abs=0.1)


@pytest.mark.unit
def test_growth_is_end_minus_start_per_process():
    start = {'driver': {'rss_kb': 100000, 'fds': 40}, 'gone': {'rss_kb': 1, 'fds': 1}}
    end = {'driver': {'rss_kb': 101500, 'fds': 40}}
    assert growth(start, end) == {'driver': {'rss_kb': 1500, 'fds': 0}}


# --- a 40 s soak over serial (processes) -----------------------------------------------------

@pytest.mark.hil
@pytest.mark.timeout(300)
def test_soak_40_s_no_fd_growth_rss_below_5_mb_every_disturbance_recovered(
        tmp_path, ros_domain):
    # The soak's subject is recovery from taps and restarts, not the timing checks: relaxed.
    import json
    from hil_rate import hil_config
    from rotpend_ros.campaigns.soak import main
    out, png = tmp_path / 'soak.json', tmp_path / 'soak.png'
    # two taps (11.3 and 23.9 s with seed 1) and a restart at 30 s, 10 s to catch again
    assert main(['--duration', '40', '--restart-every', '30', '--seed', '1', '--json',
                 str(out), '--plot', str(png), '--work-dir', str(tmp_path / 'rig'),
                 '--config', str(hil_config(tmp_path, relaxed=True))]) == 0
    report = json.loads(out.read_text())
    assert report['impulses'] >= 2 and report['restarts'] == 1, report
    procs = {'hil_serial': {'emulator', 'driver', 'controller'},
             'sim': {'simulator', 'controller'}}
    assert set(report['rigs']) == set(procs)
    for rig, rep in report['rigs'].items():
        assert set(rep['growth']) == procs[rig]
        for name, grown in rep['growth'].items():
            assert grown['fds'] == 0, (rig, name, rep['resources_start'], rep['resources_end'])
            assert grown['rss_kb'] < 5 * 1024, (rig, name, grown)
        assert rep['recoveries'] == rep['disturbances'], (rig, rep['recovery_s'])
        assert all(code == 0 for code in rep['exit_codes'].values()), rep['exit_codes']
        assert len(rep['rearm_reasons']) == rep['operator_rearms']
        assert rep['discovery']['left'] == 0, rep['discovery']  # no peer lost meanwhile
    assert report['rigs']['sim']['impulses_seen'] == str(report['impulses'])
    assert png.stat().st_size > 10000


@pytest.mark.unit
def test_plant_simulator_impulse_is_the_emulators():
    """One place for the tap's physics: the emulator delegates to PlantSimulator."""
    import os
    from rotpend_ros.core.config import RigConfig
    cfg = RigConfig.from_file(os.path.join(os.path.dirname(os.path.dirname(
        os.path.abspath(__file__))), 'config', 'furuta.yaml'))
    sim, emu = cfg.plant_simulator(), cfg.device_emulator()
    for s in (sim, emu.sim):
        s.x[:] = [0.1, 3.0, 0.0, 0.0]
    sim.impulse(-0.005)
    emu.impulse(-0.005)
    np.testing.assert_allclose(sim.x, emu.sim.x, rtol=0, atol=1e-15)
    assert sim.x[3] < 0


@pytest.mark.unit
def test_graph_events_count_joins_and_leaves_after_the_baseline():
    events = GraphEvents.empty()
    events.poll(0.0, ['/a', '/b', '/obs'])          # the baseline: nothing counted
    events.poll(1.0, ['/a', '/b', '/obs'])
    events.poll(2.0, ['/a', '/obs'])                 # /b lost
    events.poll(3.0, ['/a', '/b', '/obs', '/c'])     # /b re-found, /c new
    summary = events.summary()
    assert (summary['joined'], summary['left']) == (2, 1)
    assert summary['events'] == [(2.0, '-/b'), (3.0, '+/b'), (3.0, '+/c')]
