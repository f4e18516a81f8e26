"""Style is part of the build: flake8 (99 columns, setup.cfg) over the package and tests."""
import subprocess
import sys


def test_flake8_is_clean():
    out = subprocess.run([sys.executable, '-m', 'flake8', 'rotpend_ros', 'test', 'launch',
                          'setup.py'], capture_output=True, text=True)
    assert out.returncode == 0, out.stdout + out.stderr
