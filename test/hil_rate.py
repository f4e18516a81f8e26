"""The sample rate of the multi-process hardware-path tests (emulator, driver_node, controller
and the test's observer as separate processes over a pty or a network namespace).

These 2-vCPU VMs are shared: in CI the hypervisor took 15-45 % of the CPU for minutes at a
time (/proc/stat steal), and such a rig at the default 500 Hz needs about 1.4 CPUs
(the observer 38 %, emulator 34 %, controller 32 %, driver 31 %), so its loops overran half
their periods and the watchdogs tripped on the host, not on the software. At 250 Hz the same
processes need about 1.07 CPUs. The rate is a parameter of every node and of the device;
these tests are of the paths and of the watchdogs' logic, and derive every bound from the
rate they run (``CFG.dt``). The 500 Hz default runs over the same paths in ``make demo``,
``make bench``, one multi-process swing-up (test_run_swing_up_helper_reports_figures), the
in-process driver-loop tests (test_driver_core), the driver test of test_rosout, and the DDS
tests.
"""
from pathlib import Path

from repo_paths import REPO
from rotpend_ros.core.config import read_params_file, RigConfig
from rotpend_ros.core.identification.study import write_params_file

FURUTA = REPO / 'config' / 'furuta.yaml'
HIL_RATE_HZ = 250
#: -p / --param of every process of such a rig
HIL_PARAMS = {'timing.sample_rate_hz': HIL_RATE_HZ}
#: the rig those processes run, as the tests' bounds see it
HIL_CFG = RigConfig.from_file(FURUTA, HIL_PARAMS)
#: the timing checks of a test that is not about them, the driver's and the device's own
#: command watchdog (100 ms by default): a host stall of up to 200 ms does not fault the rig
RELAXED_TIMEOUTS = {'driver.watchdog_timeout': 0.2, 'driver.stale_timeout': 0.2,
                    'emulator.watchdog_timeout': 0.2}


def hil_config(directory: Path, base: Path = FURUTA, relaxed: bool = False) -> Path:
    """``base`` at the tests' hardware-path rate, as a params file in ``directory`` (for the
    tools that take ``--config``); ``relaxed``: with :data:`RELAXED_TIMEOUTS` too."""
    path = Path(directory) / f'{Path(base).stem}_{HIL_RATE_HZ}hz.yaml'
    extra = {**HIL_PARAMS, **(RELAXED_TIMEOUTS if relaxed else {})}
    write_params_file({**read_params_file(str(base)), **extra}, path,
                      f'{Path(base).name} at {HIL_RATE_HZ} Hz: the hardware-path tests\' rate '
                      '(test/hil_rate.py)')
    return path
