"""tools/steal.py: the emulated hypervisor steal the hardware-path tests were tried under."""
import json
import subprocess
import sys

import pytest

from repo_paths import REPO

pytestmark = [pytest.mark.timeout(60), pytest.mark.process]


def steal(*args):
    done = subprocess.run([sys.executable, '-m', 'rotpend_ros.testing.steal', *args],
                          capture_output=True, text=True, cwd=REPO, timeout=50)
    return done.returncode, done.stdout.strip().splitlines(), done.stderr


def test_steal_runs_a_command_under_its_load_and_passes_its_exit_code_on():
    code, lines, err = steal('--share', '0.2', '--burst-ms', '5', '--max-ms', '20', '--',
                             sys.executable, '-c', 'import time, sys; time.sleep(1.5); '
                             'print("inner ran"); sys.exit(3)')
    assert code == 3, err
    assert lines[0] == 'inner ran'
    report = json.loads(lines[-1])
    assert report['exit_code'] == 3 and report['command'][0] == sys.executable
    assert len(report['cpus']) >= 1
    for figures in report['cpus'].values():
        # its own accounting: busy time over wall time, near the asked share (the bursts are
        # random, the sleeps end late and the real hypervisor stretches bursts on a loaded
        # host, hence the wide band)
        assert 0.05 <= figures['share'] <= 0.6, report
        assert figures['longest_burst_ms'] > 0.0, report


def test_steal_refuses_a_share_out_of_range():
    code, _, err = steal('--share', '1.5', '--duration', '0.1')
    assert code == 2 and '--share' in err
