"""The one way to start a rig as processes: a simulated one (simulator_node + controller_node)
or the hardware path over emulated hardware (device_emulator, or the reference firmware under
simavr, + driver_node + controller_node) on a pty null-modem (serial, or CAN through slcan) or
on a CAN bus such as udp_multicast; from the source tree (``python -m``) or from a colcon
install tree (its executables: what ``ros2 run`` starts).  The processes are
testing/processes.NodeProcess; the observer that records the topics and calls the services is
testing/observer.Recorder. Arming is one rule for all (:meth:`EmulatedRig.arm`): a simulated
rig is reset and its controller enabled once its commands flow; a hardware-path one waits in
:func:`wait_driver_ready` (up, disarmed, commands flowing; a timing fault of a start on a
shared host cleared), then the controller's enable, then the driver's (:func:`arm_rig`,
:func:`arm_and_balance`).

Used by the tests, the campaigns and the benchmarks (``demo --via sim|serial|can|firmware``,
``bench``, ``bench_rigs_per_host``, ``startup``).
"""
from __future__ import annotations

import json
import os
import shutil
import signal
import sys
import time
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from rotpend_ros.core.device.wire_log import CommandRecord, read_wire_log
from rotpend_ros.testing.processes import (default_domain_id, executable, NodeProcess, ros_env,
                                           SOURCE_ROOT, wait_for)
from rotpend_ros.tools.pty_bridge import BridgeProcess

#: the links a rig can run on: the simulator, or a device on a link
VIAS = ('sim', 'serial', 'can', 'udp_multicast', 'firmware')
#: executable (``ros2 run`` name) -> module (``python -m``) of each child
MODULES = {'simulator_node': 'rotpend_ros.nodes.simulator_node',
           'controller_node': 'rotpend_ros.nodes.controller_node',
           'driver_node': 'rotpend_ros.nodes.driver_node',
           'device_emulator': 'rotpend_ros.tools.device_emulator'}


@dataclass
class EmulatedRigSetup:
    """What to start.

    Attributes
    ----------
    via : str
        'sim' (simulator_node in place of the device and the driver), 'serial' (pty pair),
        'can' (slcan over a pty pair), 'udp_multicast' (needs a private network namespace:
        testing page) or 'firmware' (the reference firmware under simavr on a serial pty
        pair, in place of device_emulator: testing/firmware_sim.py).
    config : str
        Rig params file.
    install : str or None
        A colcon install base (``.ws/install``) whose executables run, as ``ros2 run`` starts
        them; None: ``python -m`` from the source tree.
    namespace : str
        The rig's namespace (``-r __ns:=...`` for the nodes; '' the root).
    params : dict
        Extra ``-p key:=value`` for the nodes (the driver.* keys for the driver only) and
        ``--param`` for the emulator (the firmware takes only the params file).
    emulator_args : list of str
        Extra device_emulator options (fault injection).
    controller : bool
        Start controller_node too.
    rt_priority : int
        SCHED_FIFO priority of the driver's I/O thread, the emulator's loop and the bridge
        (0: normal scheduling).
    controller_rt : int
        SCHED_FIFO priority of the whole controller process under chrt (0: normal).
    driver_process_rt : int
        SCHED_FIFO priority of the whole driver process under chrt (0: normal): its executor
        and DDS threads too, which take the GIL the I/O thread needs (a normal-priority thread
        holding it, preempted by a busy process, stalls the real-time one).
    emulator_config : str or None
        The rig the device plays, when it differs from ``config`` (an off-model plant for
        identification: the driver and controller still read ``config``).
    device_rt : int or None
        SCHED_FIFO priority of the emulator and the bridge when it differs from
        ``rt_priority`` (they stand for the board and the cable: a stress run keeps them
        real-time while the driver runs without).
    netns : dict
        Child name ('emulator', 'driver', 'controller') -> network namespace to start it in
        (``ip netns exec``: the two-hosts run); the others start in this process's.
    env : dict
        Environment for every child on top of :func:`ros_env` (e.g. the discovery range).
    """

    via: str = 'serial'
    config: str = str(SOURCE_ROOT / 'config' / 'furuta.yaml')
    install: str | None = None
    namespace: str = ''
    params: dict[str, Any] = field(default_factory=dict)
    emulator_args: list[str] = field(default_factory=list)
    controller: bool = True
    rt_priority: int = 40
    controller_rt: int = 0
    driver_process_rt: int = 0
    multicast_group: str = '239.74.163.9'
    emulator_config: str | None = None
    device_rt: int | None = None
    netns: dict[str, str] = field(default_factory=dict)
    env: dict[str, str] = field(default_factory=dict)

    def __post_init__(self) -> None:
        if self.via not in VIAS:
            raise ValueError(f'EmulatedRigSetup: via {self.via!r}; use one of {", ".join(VIAS)}')

    @property
    def device_priority(self) -> int:
        """SCHED_FIFO priority of the emulator and the bridge (0: normal)."""
        return self.rt_priority if self.device_rt is None else self.device_rt


def chrt_prefix(priority: int) -> list[str]:
    """``chrt -f PRIORITY`` to start a whole process at SCHED_FIFO (empty for 0, or where
    chrt is missing)."""
    return ['chrt', '-f', str(priority)] if priority and shutil.which('chrt') else []


def _ros_value(value: Any) -> str:
    if isinstance(value, bool):
        return 'true' if value else 'false'
    if isinstance(value, (list, tuple)):
        return '[' + ','.join(_ros_value(v) for v in value) + ']'
    return str(value)


class EmulatedRig:
    """A rig's processes (device or simulator, driver, controller) on one link; a context
    manager.

    Parameters
    ----------
    setup : EmulatedRigSetup
        What to start.
    work_dir : Path
        Logs and the wire log go here.
    domain_id : int
        ROS_DOMAIN_ID of the children.
    """

    def __init__(self, setup: EmulatedRigSetup, work_dir: Path, domain_id: int) -> None:
        self.setup = setup
        self.work_dir = Path(work_dir)
        self.work_dir.mkdir(parents=True, exist_ok=True)
        install = Path(setup.install) if setup.install else None
        self.env = ros_env(install, domain_id, {'ROS_AUTOMATIC_DISCOVERY_RANGE': 'LOCALHOST',
                                                **setup.env})
        self.wire_log = self.work_dir / 'wire.log'
        self.bridge: BridgeProcess | None = None
        self.children: dict[str, NodeProcess] = {}

    # --- links -------------------------------------------------------------------------------
    def _link_params(self) -> tuple[dict[str, Any], list[str]]:
        """Driver parameters and device options of the chosen link."""
        via = self.setup.via
        if via == 'sim':
            return {}, []
        if via in ('serial', 'can', 'firmware'):
            self.bridge = BridgeProcess(self.env, self.setup.device_priority)
            host, device = self.bridge.paths
        if via in ('serial', 'firmware'):
            return ({'driver.transport': 'serial', 'driver.port': host},
                    ['--transport', 'serial', '--port', device])
        if via == 'can':
            return ({'driver.transport': 'can', 'driver.can_interface': 'slcan',
                     'driver.can_channel': host},
                    ['--transport', 'can', '--interface', 'slcan', '--channel', device])
        group = self.setup.multicast_group  # udp_multicast: python-can's default port
        return ({'driver.transport': 'can', 'driver.can_interface': 'udp_multicast',
                 'driver.can_channel': group, 'driver.can_bitrate': 0},
                ['--transport', 'can', '--interface', 'udp_multicast', '--channel', group,
                 '--bitrate', '0'])

    def emulator_params(self) -> list[str]:
        """``--param k=v`` of the setup's params: the device keeps the rig's rate
        (``timing.sample_rate_hz``) and whatever else of the rig the run changes."""
        return [f'--param={key}={_ros_value(value)}' for key, value in self.setup.params.items()]

    def ros_args(self, params: dict[str, Any]) -> list[str]:
        """``--ros-args [-r __ns:=NS] --params-file CONFIG -p k:=v ...``"""
        out = ['--ros-args']
        if self.setup.namespace:
            out += ['-r', f'__ns:={self.setup.namespace}']
        out += ['--params-file', self.setup.config]
        for key, value in params.items():
            out += ['-p', f'{key}:={_ros_value(value)}']
        return out

    def _program(self, name: str) -> list[str]:
        """How to start executable ``name``: the install tree's, or ``python -m``."""
        if self.setup.install:
            return [str(executable(Path(self.setup.install), name))]
        return [sys.executable, '-m', MODULES[name]]

    # --- processes ---------------------------------------------------------------------------
    def start(self, device: bool = True, nodes: bool = True) -> EmulatedRig:
        """Start the device (the emulator, the firmware, or with via 'sim' simulator_node),
        then the driver (and the controller); ``device`` False: the device later by
        :meth:`start_device` (a board powered late); ``nodes`` False: the link and the device
        only, the nodes later by :meth:`start_driver` (a timed start)."""
        try:
            driver_params, self._device_link = self._link_params()
            self._driver_params = {**driver_params, 'driver.rt_priority': self.setup.rt_priority,
                                   **self.setup.params}
            if device:
                self.start_device()
            if nodes:
                if self.setup.via != 'sim':
                    self.start_driver()
                if self.setup.controller:
                    self.start_controller()
        except BaseException:  # what started is stopped: a failed start leaves no process
            self.close()
            raise
        return self

    def start_device(self) -> NodeProcess:
        """Start the device on the link of :meth:`start`: the emulated board ('emulator'),
        the firmware under simavr ('firmware') or simulator_node ('simulator')."""
        via, config = self.setup.via, self.setup.emulator_config or self.setup.config
        if via == 'sim':
            return self._start('simulator', [*self._program('simulator_node'),
                                             *self.ros_args(self._node_params())])
        if via == 'firmware':
            return self._start_firmware(config)
        return self._start('emulator', [
            *self._program('device_emulator'), '--config', config, *self._device_link,
            '--log', str(self.wire_log), '--control-stdin',
            '--rt-priority', str(self.setup.device_priority), *self.emulator_params(),
            *self.setup.emulator_args],
            stdin=True)

    def _start_firmware(self, config: str) -> NodeProcess:
        """The reference firmware under simavr behind the device end (built from the source
        tree: the firmware sources are not installed); FirmwareSimError when it cannot be
        built."""
        from rotpend_ros.core.config import RigConfig
        from rotpend_ros.testing.firmware_sim import build, firmware_settings
        build(SOURCE_ROOT / 'build' / 'firmware', **firmware_settings(RigConfig.from_file(config)))
        env = {**self.env, 'PYTHONPATH': os.pathsep.join(
            p for p in (str(SOURCE_ROOT), self.env.get('PYTHONPATH')) if p)}
        port = self._device_link[self._device_link.index('--port') + 1]
        return self._start('firmware', [sys.executable, '-m', 'rotpend_ros.testing.firmware_sim',
                                        '--serve', port, '--config', config], env=env)

    def start_driver(self) -> NodeProcess:
        """(Re)start driver_node on the link of :meth:`start` (a restart after it exited)."""
        prefix = chrt_prefix(self.setup.driver_process_rt)
        return self._start('driver', [*prefix, *self._program('driver_node'),
                                      *self.ros_args(self._driver_params)])

    def _node_params(self) -> dict[str, Any]:
        """The setup's params but the driver's."""
        return {k: v for k, v in self.setup.params.items() if not k.startswith('driver.')}

    def _start(self, name: str, command: list[str], stdin: bool = False,
               env: dict[str, str] | None = None) -> NodeProcess:
        log, n = self.work_dir / f'{name}.log', 0
        while name in self.children and log.exists():  # a restart keeps the earlier log
            n += 1
            log = self.work_dir / f'{name}.{n}.log'
        namespace = self.setup.netns.get(name)
        if namespace:
            command = ['ip', 'netns', 'exec', namespace, *command]
        child = NodeProcess(command, env or self.env, log, stdin=stdin)
        self.children[name] = child
        return child

    def start_controller(self, config: str | None = None) -> NodeProcess:
        """(Re)start controller_node (on ``config``, default the setup's)."""
        prefix = chrt_prefix(self.setup.controller_rt)
        args = self.ros_args(self._node_params())
        if config is not None:
            args[args.index('--params-file') + 1] = str(config)
        return self._start('controller', [*prefix, *self._program('controller_node'), *args])

    def __enter__(self) -> EmulatedRig:
        return self.start()

    def __exit__(self, *exc: object) -> None:
        self.close()

    def close(self) -> dict[str, int]:
        """Stop every child (controller, driver, then the device) and the bridge; their exit
        codes by name."""
        codes = {}
        for name in ('controller', 'driver', 'simulator', 'emulator', 'firmware'):
            child = self.children.get(name)
            if child is not None:
                codes[name] = child.stop(signal.SIGTERM)
        if self.bridge is not None:
            self.bridge.close()
            self.bridge = None
        return codes

    def pids(self) -> dict[str, int]:
        """Process id of every child by name (CPU figures from /proc)."""
        return {name: child.popen.pid for name, child in self.children.items()}

    def arm(self, observer: Any, timeout_s: float = 30.0, attempts: int = 1) -> str:
        """Arm the rig through ``observer`` (a Recorder in its namespace), as an operator
        would: a simulated rig is reset and its controller enabled once its commands flow; a
        hardware-path rig by :func:`arm_rig`. Returns a note ('' or the faults cleared)."""
        if self.setup.via != 'sim':
            return arm_rig(observer, timeout_s, attempts)
        observer.wait_for(lambda r: len(r.data.command) > 10, timeout_s, 'commands flowing')
        observer.reset_simulator()
        observer.enable_controller(True)
        return ''

    def device_summary(self) -> dict[str, Any]:
        """The device's exit summary (the last JSON line of its log: the emulator's, or the
        simulated firmware's), {} when it printed none (still running, or the simulator)."""
        child = self.children.get('emulator') or self.children.get('firmware')
        lines = child.output().splitlines() if child is not None else []
        for line in reversed(lines):
            if line.startswith('{') and 'samples' in line:
                return json.loads(line)
        return {}

    def commands(self) -> list[CommandRecord]:
        """Commands the device received so far, with their arrival times."""
        return read_wire_log(str(self.wire_log))[0] if self.wire_log.exists() else []

    def events(self) -> list[tuple[float, str, str]]:
        """Device events so far (watchdog trips, faults injected, port opened)."""
        return read_wire_log(str(self.wire_log))[1] if self.wire_log.exists() else []


class EmulatedBoard:
    """device_emulator on a pty null-modem, no ROS: the board a rig process (or any link
    client) talks to over serial; a context manager.

    Parameters
    ----------
    work_dir : Path
        The emulator's log and wire log go here.
    config : str
        Rig params file the device plays.
    params : dict
        ``--param key=value`` of the emulator (the rig's rate, its watchdog).
    rt_priority : int
        SCHED_FIFO priority of the emulator and the bridge.
    """

    def __init__(self, work_dir: Path, config: str = str(SOURCE_ROOT / 'config' / 'furuta.yaml'),
                 params: dict[str, Any] | None = None, rt_priority: int = 40) -> None:
        self.work_dir = Path(work_dir)
        self.work_dir.mkdir(parents=True, exist_ok=True)
        self.wire_log = self.work_dir / 'wire.log'
        env = dict(os.environ)
        self.bridge = BridgeProcess(env, rt_priority)
        self.host_port, device = self.bridge.paths
        options = [f'--param={k}={_ros_value(v)}' for k, v in (params or {}).items()]
        self.emulator = NodeProcess([
            sys.executable, '-m', 'rotpend_ros.tools.device_emulator', '--config', config,
            '--transport', 'serial', '--port', device, '--log', str(self.wire_log),
            '--rt-priority', str(rt_priority), *options], env, self.work_dir / 'emulator.log')

    def wait_ready(self, timeout_s: float = 60.0) -> bool:
        """Wait until the emulator has opened its port (its imports take seconds on a busy
        host); False on timeout or if it exited."""
        return bool(wait_for(lambda: any(name == 'open' for _, name, _ in self.events())
                             or not self.emulator.running, timeout_s)) and \
            self.emulator.running

    def driver_values(self, config: str = str(SOURCE_ROOT / 'config' / 'furuta.yaml'),
                      **overrides: Any) -> dict[str, Any]:
        """The resolved parameter values of a driver on this board's host end."""
        from rotpend_ros.core.config import RigConfig
        return RigConfig.from_file(config, {'driver.transport': 'serial',
                                            'driver.port': self.host_port,
                                            **overrides}).resolved_values()

    def commands(self) -> list[CommandRecord]:
        """Commands the device received so far, with their CLOCK_MONOTONIC arrival times."""
        return read_wire_log(str(self.wire_log))[0] if self.wire_log.exists() else []

    def events(self) -> list[tuple[float, str, str]]:
        """Device events so far (watchdog trips, port opened)."""
        return read_wire_log(str(self.wire_log))[1] if self.wire_log.exists() else []

    def close(self) -> int:
        """Stop the emulator and the bridge; the emulator's exit code."""
        code = self.emulator.stop(signal.SIGTERM)
        self.bridge.close()
        return code

    def __enter__(self) -> EmulatedBoard:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()


def wait_balanced(observer: Any, hold_s: float, timeout_s: float,
                  limit_deg: float = 2.0, until_fault: bool = False) -> float | None:
    """Wait until the pendulum stayed within ``limit_deg`` for ``hold_s``; returns the time
    the run began, None on timeout (``until_fault``: or as soon as the driver faults)."""
    t0 = time.monotonic()

    def held() -> float | str | None:
        if until_fault and observer.driver_diag_after(t0).get('state') == 'fault':
            return 'fault'
        since = observer.balanced_since(limit_deg)
        return since if since is not None and time.monotonic() - since >= hold_s else None
    outcome = wait_for(held, timeout_s, 0.05)
    return None if outcome == 'fault' else outcome


#: How often :func:`arm_and_balance` arms again after a timing fault (each one reported)
TIMING_REARMS = 3


@dataclass
class BalanceRun:
    """What :func:`arm_and_balance` saw.

    Attributes
    ----------
    began : float or None
        Monotonic time the held balance began (None: none held).
    enabled_at : float
        Monotonic time of the last enable, s.
    rearmed_after : list of str
        The timing faults cleared, each followed by enable again.
    rearm_windows : list of (float, float)
        For each of them, the monotonic interval from its enable to its fault's report (a
        caller with host probes judges whether the host stalled inside it).
    refused : str
        The driver's answer when it refused to arm ('' when it armed).
    """

    began: float | None = None
    enabled_at: float = 0.0
    rearmed_after: list[str] = field(default_factory=list)
    rearm_windows: list[tuple[float, float]] = field(default_factory=list)
    refused: str = ''


def arm_and_balance(observer: Any, hold_s: float, timeout_s: float,
                    rearms: int = TIMING_REARMS) -> BalanceRun:
    """Enable the controller and the driver, wait for a balance held ``hold_s``.

    A fault of core.host.faults.TIMING_FAULTS meanwhile (a stall of a shared host: no
    command or no device frame within the driver's timeout) is cleared and the rig armed
    again, as an operator would, at most ``rearms`` times; any other fault ends the run.
    """
    from rotpend_ros.core.host.faults import TIMING_FAULTS
    run = BalanceRun()
    for attempt in range(1 + rearms):
        answer = enable_rig(observer)
        run.enabled_at = time.monotonic()
        if not answer.success:
            run.refused = answer.message
            return run
        run.began = wait_balanced(observer, hold_s, timeout_s, until_fault=True)
        reason = str(observer.driver_diag().get('fault_reason', ''))
        if run.began is not None or attempt == rearms or not reason.startswith(TIMING_FAULTS):
            return run
        run.rearmed_after.append(reason)
        run.rearm_windows.append((run.enabled_at, time.monotonic()))
        observer.clear_fault()
    return run


#: How often :func:`wait_driver_ready` clears a timing fault latched while the rig starts
START_CLEARS = 3


def wait_driver_ready(observer: Any, timeout_s: float, commands: int = 0,
                      clears: int = START_CLEARS) -> tuple[bool, list[str]]:
    """Wait until driver_node is up and disarmed with no fault latched, and (``commands``
    > 0) the observer has seen that many motor_commands (a driver armed before the
    controller's commands flow trips its watchdog).

    A fault of core.host.faults.TIMING_FAULTS latched while the processes start (a stall of
    a shared host: no device frame or no command for longer than the timeout) is cleared, as
    an operator would, at most ``clears`` times; any other fault is left latched and ends
    the wait. Returns (ready, the fault reasons cleared).
    """
    from rotpend_ros.core.host.faults import TIMING_FAULTS
    deadline = time.monotonic() + timeout_s
    cleared: list[str] = []

    def up() -> bool:
        with observer.lock:
            flowing = len(observer.data.command) >= commands
        return flowing and observer.driver_diag().get('state') in ('disarmed', 'fault')

    while wait_for(up, max(0.0, deadline - time.monotonic())):
        diag = observer.driver_diag()
        if diag.get('state') == 'disarmed':
            return True, cleared
        reason = str(diag.get('fault_reason', ''))
        if len(cleared) == clears or not reason.startswith(TIMING_FAULTS):
            return False, cleared
        cleared.append(reason)
        t_clear = time.monotonic()
        observer.clear_fault()
        # the next diagnostics (1 Hz) say disarmed, or the fault latched again
        wait_for(lambda: observer.driver_diag_after(t_clear).get('state') is not None,
                 min(3.0, max(0.0, deadline - time.monotonic())))
    return False, cleared


def enable_rig(observer: Any) -> Any:
    """Enable the controller, then arm the driver; the driver's answer (SetBool)."""
    observer.enable_controller(True)
    return observer.enable_driver(True)


def arm_rig(observer: Any, timeout_s: float = 30.0, attempts: int = 1) -> str:
    """Wait for the driver (:func:`wait_driver_ready`: commands flowing, a timing fault of the
    start cleared), then :func:`enable_rig`; a refusal (a fault a stall of a loaded machine
    latched meanwhile) is cleared and the arming tried again, ``attempts`` in all. Returns a
    note ('' or the faults that were cleared); TimeoutError when it did not arm."""
    ready, cleared = wait_driver_ready(observer, timeout_s, commands=10)
    if not ready:
        raise TimeoutError(f'driver_node not ready to arm: {observer.driver_diag()}')
    for attempt in range(attempts):
        answer = enable_rig(observer)
        if answer.success:
            return '; '.join(cleared)
        if attempt + 1 < attempts:
            cleared.append(answer.message)
            observer.clear_fault()
    raise TimeoutError(f'driver refused to arm: {answer.message}')


#: the device's exit-summary keys :func:`hil_summary` reports, and the firmware's own besides
DEVICE_KEYS = ('samples', 'commands', 'heartbeats', 'watchdog_trips', 'overruns',
               'pendulum_wrapped_deg')
FIRMWARE_KEYS = ('simulated_s', 'wall_s', 'real_time_factor',
                 'upright_within_2deg_for_1s_at_simulated_s', 'rx_overflows', 'crc_errors',
                 'refused_commands')


def hil_summary(diagnostics: dict[str, dict[str, str]], rig: EmulatedRig,
                cleared: str = '') -> dict[str, Any]:
    """Driver counters (its last diagnostics) and the device's exit summary (``rig`` closed):
    the emulator's ('emulator'), or the simulated firmware's ('firmware')."""
    driver = next((v for k, v in diagnostics.items() if k.endswith('driver_node')), {})
    keys = ('state', 'fault_reason', 'link', 'feedback_received', 'commands_received',
            'commands_sent', 'commands_rejected', 'commands_clamped', 'faults', 'overruns',
            'late_max_s', 'command_gap_max_s', 'feedback_gap_max_s', 'link_decode_errors',
            'seq_dropped')
    out: dict[str, Any] = {'driver': {k: driver.get(k) for k in keys}}
    if cleared:
        out['fault_cleared_before_enable'] = cleared
    device = rig.device_summary()
    if device:
        firmware = rig.setup.via == 'firmware'
        out['firmware' if firmware else 'emulator'] = {
            k: device.get(k) for k in (*DEVICE_KEYS, *(FIRMWARE_KEYS if firmware else ()))}
    return out


def run_swing_up(via: str, work_dir: Path, domain_id: int, hold_s: float = 3.0,
                 timeout_s: float = 60.0, params: dict[str, Any] | None = None,
                 rt_priority: int = 40) -> dict[str, Any]:
    """Start emulator + driver + controller, enable the driver, wait for a balance held
    ``hold_s`` with |wrapped pendulum| < 2 deg; returns the figures of the run."""
    setup = EmulatedRigSetup(via=via, params={'controller.executor': 'single_threaded',
                                              **(params or {})}, rt_priority=rt_priority)
    from rotpend_ros.testing.observer import Recorder  # rclpy only where a run needs it
    observer = Recorder(domain_id=domain_id)
    result: dict[str, Any] = {'via': via, 'balanced': False}
    try:
        with EmulatedRig(setup, work_dir, domain_id) as rig:
            t0 = time.monotonic()
            # The controller's commands, not only its latched mode (published while it
            # starts): a driver armed before they flow trips its command watchdog.
            ready, cleared = wait_driver_ready(observer, timeout_s, commands=20)
            ready = ready and bool(wait_for(lambda: observer.mode, 10.0))
            result['startup_s'] = round(time.monotonic() - t0, 3)
            if cleared:  # an operator's procedure: note why, clear, then arm
                result['fault_before_enable'] = '; '.join(cleared)
            if ready:
                run = arm_and_balance(observer, hold_s, timeout_s)
                result['enable'] = run.refused or 'armed'
                result['balanced'] = run.began is not None
                if run.rearmed_after:
                    result['timing_rearms'] = run.rearmed_after
                if run.began is not None:
                    result['swing_up_s'] = round(run.began - run.enabled_at, 3)
                    tail = [abs(a) for _, a in observer.pendulum_wrapped_deg(run.began)]
                    result['max_abs_pendulum_deg_while_held'] = round(max(tail), 3)
            diag = observer.driver_diag()
            result['driver'] = {k: diag.get(k) for k in (
                'state', 'fault_reason', 'feedback_received', 'commands_received',
                'commands_sent', 'overruns', 'late_max_s', 'link_decode_errors',
                'command_gap_max_s', 'feedback_gap_max_s', 'sample_rate_hz',
                'round_trip_p50_ms', 'round_trip_p99_ms')}
            result['wire_commands'] = len(rig.commands())
            result['exit_codes'] = rig.close()
    finally:
        observer.close()
    return result


def main(argv: list[str] | None = None) -> int:
    """``python -m rotpend_ros.testing.emulated_rig --via serial|can|udp_multicast``: one
    swing-up over emulated hardware; the last stdout line is JSON."""
    import argparse
    import tempfile
    parser = argparse.ArgumentParser(description=main.__doc__.split('\n')[0])
    parser.add_argument('--via', choices=('serial', 'can', 'udp_multicast'), default='serial')
    parser.add_argument('--hold', type=float, default=3.0)
    parser.add_argument('--timeout', type=float, default=60.0)
    parser.add_argument('--work-dir')
    parser.add_argument('--rt-priority', type=int, default=40,
                        help='SCHED_FIFO priority of the emulator, bridge and driver I/O')
    parser.add_argument('-p', '--param', action='append', default=[], metavar='KEY=VALUE',
                        help='extra parameter for every process (value parsed as YAML)')
    args = parser.parse_args(argv)
    import yaml
    params = {k: yaml.safe_load(v) for k, v in (p.split('=', 1) for p in args.param)}
    os.environ.setdefault('ROS_AUTOMATIC_DISCOVERY_RANGE', 'LOCALHOST')
    domain = default_domain_id()
    work = Path(args.work_dir or tempfile.mkdtemp(prefix='hil-'))
    result = run_swing_up(args.via, work, domain, args.hold, args.timeout, params=params,
                          rt_priority=args.rt_priority)
    print(json.dumps(result))
    return 0 if result['balanced'] else 1


if __name__ == '__main__':
    sys.exit(main())
