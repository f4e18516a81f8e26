"""Style is part of the build: flake8 (99 columns, setup.cfg) over the package and tests."""
import subprocess
import sys

import pytest

from repo_paths import REPO

pytestmark = pytest.mark.process


def test_flake8_is_clean():
    out = subprocess.run([sys.executable, '-m', 'flake8', 'rotpend_ros', 'test', 'launch',
                          'setup.py'], capture_output=True, text=True, cwd=REPO)
    assert out.returncode == 0, out.stdout + out.stderr
