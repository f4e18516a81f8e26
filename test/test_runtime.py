"""The nodes' main(): the start-up line's age of the process."""
import time

import pytest

from rotpend_ros.ros.runtime import process_age_s

pytestmark = pytest.mark.unit


def test_the_process_age_grows_with_the_wall_clock():
    first = process_age_s()
    assert first is not None and 0.0 < first < 24 * 3600.0  # this pytest process
    time.sleep(0.25)
    grown = process_age_s() - first
    assert 0.2 <= grown <= 5.0, grown  # /proc/uptime has 10 ms steps; a stall may add
