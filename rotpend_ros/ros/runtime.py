"""The nodes' main(): init, spin until a signal, safe stop, exit without teardown."""
from __future__ import annotations

import gc
import os
import signal
import sys
from typing import Any, Callable, Iterable

import rclpy
from rclpy.executors import ExternalShutdownException, SingleThreadedExecutor
from rclpy.node import Node
from rclpy.signals import SignalHandlerOptions

from rotpend_ros.core.schema import ConfigError
from rotpend_ros.ros.dds import default_to_udp


def process_age_s() -> float | None:
    """Seconds since this process started (Linux /proc; None elsewhere): the start-up line's
    figure, imports and the node's construction included."""
    try:
        with open('/proc/self/stat', encoding='ascii') as stat:
            fields = stat.read().rsplit(')', 1)[1].split()  # after the command name
        with open('/proc/uptime', encoding='ascii') as uptime:
            now = float(uptime.read().split()[0])
        return now - int(fields[19]) / os.sysconf('SC_CLK_TCK')  # field 22: starttime
    except (OSError, ValueError, IndexError):
        return None


def make_executor(kind: str) -> Any:
    """EventsExecutor (default: lowest latency here) or the single-threaded executor."""
    if kind == 'events':
        from rclpy.experimental import EventsExecutor
        return EventsExecutor()
    return SingleThreadedExecutor()


class StopRequest:
    """SIGINT/SIGTERM as a flag the spin loop polls.

    rclpy's own handlers shut the context down from a signal, which deadlocks the rclpy 7.1
    EventsExecutor (its wake() waits on the spinning thread); polling a flag between
    ``spin_once`` calls stops both executors promptly and lets ``safe_stop`` run.
    """

    def __init__(self) -> None:
        self.signal: int | None = None
        for sig in (signal.SIGINT, signal.SIGTERM):
            signal.signal(sig, self._on_signal)

    def _on_signal(self, signum: int, frame: object) -> None:
        self.signal = signum

    @property
    def requested(self) -> bool:
        """True once a stop signal arrived."""
        return self.signal is not None


def spin_until_stopped(executor: Any, node: Node, stop: StopRequest) -> None:
    """Spin until a stop signal arrives or the context shuts down."""
    while not stop.requested and node.context.ok():
        executor.spin_once(timeout_sec=0.1)


def run(make_node: Callable[[], Node], args: Iterable[str] | None = None,
        executor_kind: Callable[[Node], str] = lambda node: 'events') -> int:
    """Jazzy main(): init, spin, clean shutdown; exit code 1 on invalid configuration.

    The node's ``safe_stop()`` (zero output) runs on every exit path, and the process then
    ends without the interpreter's teardown (:func:`exit_without_teardown`).
    """
    return run_nodes(lambda: [make_node()], args, lambda nodes: executor_kind(nodes[0]))


def run_nodes(make_nodes: Callable[[], list[Node]], args: Iterable[str] | None = None,
              executor_kind: Callable[[list[Node]], str] = lambda nodes: 'events') -> int:
    """:func:`run` for several nodes in one process: one context (one DDS participant), one
    executor spinning them all; each node's ``safe_stop()`` on every exit path."""
    default_to_udp()
    rclpy.init(args=args, signal_handler_options=SignalHandlerOptions.NO)
    stop = StopRequest()
    nodes: list[Node] = []
    executor = None
    code = 0
    try:
        # Start-up leaves ~130k objects (numpy, scipy, rclpy, imported by now); a full
        # collection walking them pauses every thread for ~60 ms under load, longer than a
        # command watchdog. Freeze them into the permanent generation: later collections only
        # see new objects. Before the node exists: the controller publishes its latched mode
        # in __init__, and a harness that arms the driver on it must not wait out a collection
        # before the first command. What the node's construction adds is frozen too (freeze
        # alone is cheap; the collection is what costs).
        gc.collect()
        gc.freeze()
        nodes = make_nodes()
        gc.freeze()
        kind = executor_kind(nodes)
        executor = make_executor(kind)
        age = process_age_s()
        for node in nodes:
            describe = getattr(node, 'describe', None)
            node.get_logger().info(f'started: {describe() + ", " if describe else ""}'
                                   f'{kind} executor'
                                   + (f'; up {age:.2f} s after the process start' if age
                                      else ''))
            executor.add_node(node)
        spin_until_stopped(executor, nodes[0], stop)
    except ConfigError as err:
        print(f'[{sys.argv[0]}] invalid parameters: {err}', file=sys.stderr, flush=True)
        code = 1
    except (KeyboardInterrupt, ExternalShutdownException):
        pass
    finally:
        for node in nodes:
            safe_stop = getattr(node, 'safe_stop', None)
            if safe_stop is not None:
                safe_stop()
        # Out of the executor before its handles go: destroying a node an EventsExecutor
        # still holds aborted driver_node once in ~20 shutdowns (malloc_consolidate).
        if executor is not None:
            for node in nodes:
                executor.remove_node(node)
            executor.shutdown()
        for node in nodes:
            node.destroy_node()
        rclpy.try_shutdown()
    exit_without_teardown(code)
    return code  # not reached


def exit_without_teardown(code: int) -> None:
    """End the process with ``code`` once the node is stopped and destroyed, skipping the
    interpreter's finalisation and the C++ static destructors after it.

    The output is zero, the link closed and the DDS entities destroyed (peers have seen the
    node leave) before this; what is skipped is only the freeing of memory the OS reclaims
    anyway. That teardown of rclpy's and Fast DDS's objects aborted driver_node in the soak
    (``malloc_consolidate(): unaligned fastbin chunk``, exit -6, after faulthandler had been
    finalised: past the Python code), turning a clean stop into a crash report.
    """
    for stream in (sys.stdout, sys.stderr):
        try:
            stream.flush()
        except (OSError, ValueError):
            pass  # a closed or broken pipe: nothing left to say there
    os._exit(code)
