"""Shared fixtures: a leak check for tests that open ports, threads and processes."""
import os
import threading
import time

import pytest


def _open_fds() -> set[str]:
    return set(os.listdir('/proc/self/fd'))


@pytest.fixture
def no_leaks():
    """Fail the test if it leaves threads or file descriptors behind."""
    threads, fds = set(threading.enumerate()), _open_fds()
    yield
    deadline = time.monotonic() + 2.0  # a joined thread may take a moment to leave the list
    while set(threading.enumerate()) - threads and time.monotonic() < deadline:
        time.sleep(0.01)
    assert set(threading.enumerate()) - threads == set(), 'threads left running'
    assert _open_fds() - fds == set(), 'file descriptors left open'
