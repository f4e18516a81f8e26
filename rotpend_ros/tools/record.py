"""`ros2 run rotpend_ros record --out run.mcap`: record the contract topics to an MCAP file.

Records joint_states, motor_command, controller/mode, /diagnostics and /clock (and any topic
named with --topics, its type taken from the ROS graph) exactly as received (serialised CDR,
never re-encoded) with rosbag2's ros2msg schemas, so ``ros2 bag info``, Foxglove and
PlotJuggler open the file as is.  Relative names resolve in the node's namespace
(``--ros-args -r __ns:=/rig1``).  Log time = receive time (UNIX); publish time = header stamp
where the type has a header.  A progress line on stderr about once a second; SIGINT (Ctrl-C),
SIGTERM or --duration finish the file cleanly; a summary at the end.
"""
from __future__ import annotations

import argparse
import importlib
import os
import re
import signal
import sys
import threading
import time
from pathlib import Path
from typing import Any, Callable, Sequence

import rclpy
import yaml
from rclpy.executors import SingleThreadedExecutor
from rclpy.node import Node
from rclpy.qos import (DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy)
from rclpy.signals import SignalHandlerOptions
from rclpy.utilities import remove_ros_args

from rotpend_ros.core.topics import (CLOCK, CONTROLLER_MODE, DIAGNOSTICS, JOINT_STATES,
                                     MOTOR_COMMAND)
from rotpend_ros.core.messages.bag import BagWriter
from rotpend_ros.core.messages.msgdef import DefinitionError, split_type

# Best effort never makes a reliable publisher wait for the recorder (a best-effort reader
# matches a reliable writer); the deep queue absorbs bursts while the recorder writes a chunk.
STREAM_QOS = QoSProfile(depth=1000, history=HistoryPolicy.KEEP_LAST,
                        reliability=ReliabilityPolicy.BEST_EFFORT,
                        durability=DurabilityPolicy.VOLATILE)
#: controller/mode is reliable + transient local (the contract): the current mode on start
LATCHED_QOS = QoSProfile(depth=1, reliability=ReliabilityPolicy.RELIABLE,
                         durability=DurabilityPolicy.TRANSIENT_LOCAL)
DIAGNOSTICS_QOS = QoSProfile(depth=100, reliability=ReliabilityPolicy.RELIABLE,
                             durability=DurabilityPolicy.VOLATILE)

#: (name, type, QoS) recorded by default
DEFAULT_TOPICS = (
    (JOINT_STATES, 'sensor_msgs/msg/JointState', STREAM_QOS),
    (MOTOR_COMMAND, 'std_msgs/msg/Float64', STREAM_QOS),
    (CONTROLLER_MODE, 'std_msgs/msg/String', LATCHED_QOS),
    (DIAGNOSTICS, 'diagnostic_msgs/msg/DiagnosticArray', DIAGNOSTICS_QOS),
    (CLOCK, 'rosgraph_msgs/msg/Clock', STREAM_QOS),
)


def message_class(type_name: str) -> Any:
    """The Python class of ``pkg/msg/Type``.

    Raises
    ------
    DefinitionError
        The interface package is not installed.
    """
    pkg, name = split_type(type_name)
    try:
        return getattr(importlib.import_module(f'{pkg}.msg'), name)
    except (ImportError, AttributeError):
        raise DefinitionError(f'message type {type_name} is not installed '
                              f'(no Python module {pkg}.msg.{name})') from None


def _duration(d: Any) -> dict[str, int]:
    sec, nsec = divmod(int(d.nanoseconds), 1_000_000_000)
    return {'sec': sec, 'nsec': nsec}


def offered_qos_yaml(profiles: Sequence[QoSProfile]) -> str:
    """The publishers' QoS as rosbag2 stores it (``offered_qos_profiles`` channel metadata)."""
    return yaml.safe_dump([{
        'history': p.history.short_key, 'depth': int(p.depth),
        'reliability': p.reliability.short_key, 'durability': p.durability.short_key,
        'deadline': _duration(p.deadline), 'lifespan': _duration(p.lifespan),
        'liveliness': p.liveliness.short_key,
        'liveliness_lease_duration': _duration(p.liveliness_lease_duration),
        'avoid_ros_namespace_conventions': bool(p.avoid_ros_namespace_conventions),
    } for p in profiles], sort_keys=False)


def adapted_qos(offers: Sequence[QoSProfile]) -> QoSProfile:
    """rosbag2's rule for a named topic: reliable / transient local only if every publisher
    offers it, so the recorder matches them all."""
    reliable = bool(offers) and all(p.reliability == ReliabilityPolicy.RELIABLE for p in offers)
    latched = bool(offers) and all(p.durability == DurabilityPolicy.TRANSIENT_LOCAL
                                   for p in offers)
    return QoSProfile(depth=100, reliability=ReliabilityPolicy.RELIABLE if reliable
                      else ReliabilityPolicy.BEST_EFFORT,
                      durability=DurabilityPolicy.TRANSIENT_LOCAL if latched
                      else DurabilityPolicy.VOLATILE)


class RecordNode(Node):
    """Subscribes raw (CDR) to each topic and hands every message to a :class:`BagWriter`."""

    def __init__(self, writer: BagWriter, extra_topics: Sequence[str],
                 progress: Callable[[str], None] | None = None) -> None:
        super().__init__('rotpend_record')
        self.writer = writer
        self.progress = progress
        self.started = time.monotonic()
        self.topics: dict[str, str] = {}          # resolved name -> type
        self.pending: list[str] = []              # named topics not yet in the graph
        for name, type_name, qos in DEFAULT_TOPICS:
            self._subscribe(self.resolve_topic_name(name), type_name, qos)
        for name in extra_topics:
            resolved = self.resolve_topic_name(name)
            if resolved not in self.topics and resolved not in self.pending:
                self.pending.append(resolved)
        self._find_pending()
        writer.flush()  # the header and schemas are on disk from the start
        steady = rclpy.clock.Clock(clock_type=rclpy.clock.ClockType.STEADY_TIME)
        self.create_timer(0.5, self._find_pending, clock=steady)
        self.create_timer(1.0, self._report, clock=steady)

    def _subscribe(self, topic: str, type_name: str, qos: QoSProfile) -> None:
        try:
            cls = message_class(type_name)
            self.writer.schema(type_name)
        except DefinitionError as err:
            self.get_logger().error(f'not recording {topic}: {err}')
            return
        self.topics[topic] = type_name
        self.create_subscription(cls, topic, self._callback(topic, type_name), qos, raw=True)

    def _callback(self, topic: str, type_name: str) -> Callable[[bytes], None]:
        writer = self.writer

        def on_message(data: bytes) -> None:
            now = time.time_ns()
            if not writer.has_channel(topic):
                writer.channel(topic, type_name, self._channel_metadata(topic))
            writer.write(topic, data, now)
        return on_message

    def _channel_metadata(self, topic: str) -> dict[str, str]:
        """offered_qos_profiles and topic_type_hash of the topic's publishers (rosbag2's)."""
        infos = self.get_publishers_info_by_topic(topic)
        meta = {'offered_qos_profiles': offered_qos_yaml([i.qos_profile for i in infos])}
        hashes = {(i.topic_type_hash.version, i.topic_type_hash.value) for i in infos}
        if len(hashes) == 1:
            version, value = hashes.pop()
            if version > 0:
                meta['topic_type_hash'] = f'RIHS{version:02d}_{bytes(value).hex()}'
        return meta

    def _find_pending(self) -> None:
        """Subscribe to named topics as soon as the graph knows their type."""
        if not self.pending:
            return
        graph = dict(self.get_topic_names_and_types())
        for topic in list(self.pending):
            types = graph.get(topic)
            if not types:
                continue
            self.pending.remove(topic)
            if len(types) > 1:
                self.get_logger().error(f'not recording {topic}: several types {types}')
                continue
            offers = [i.qos_profile for i in self.get_publishers_info_by_topic(topic)]
            self._subscribe(topic, types[0], adapted_qos(offers))

    def counts(self) -> dict[str, int]:
        """Messages written per topic so far."""
        return {t: (self.writer.stats[t].count if t in self.writer.stats else 0)
                for t in self.topics}

    def _report(self) -> None:
        self.writer.flush()  # once a second: a SIGKILL then loses only the open chunk
        if self.progress is None:
            return
        parts = [f'{t.lstrip("/")} {n}' for t, n in self.counts().items()]
        waiting = f'  (waiting for {", ".join(self.pending)})' if self.pending else ''
        self.progress(f'{PROGRESS_PREFIX}{time.monotonic() - self.started:6.1f} s: '
                      + ', '.join(parts) + waiting)


PROGRESS_PREFIX = 'recording '


def progress_counts(text: str) -> dict[str, int]:
    """Messages per topic in the last progress line of a recorder's output (its log)."""
    lines = [ln for ln in text.splitlines() if ln.startswith(PROGRESS_PREFIX) and ': ' in ln]
    if not lines:
        return {}
    return {k: int(v) for k, v in re.findall(r'([\w/]+) (\d+)', lines[-1].split(': ', 1)[1])}


def summary_lines(writer: BagWriter, topics: dict[str, str], out: Path,
                  seconds: float, cpu_s: float, never_seen: Sequence[str] = ()) -> list[str]:
    """The end-of-run table: messages and mean rate per topic, and the recorder's CPU time."""
    lines = [f'record: wrote {out} ({out.stat().st_size / 1024:.1f} KiB, {seconds:.1f} s, '
             f'recorder CPU {cpu_s:.1f} s = {100 * cpu_s / max(seconds, 1e-9):.0f} % of a core)']
    for topic, type_name in topics.items():
        s = writer.stats.get(topic)
        count, rate = (s.count, s.rate_hz) if s else (0, 0.0)
        lines.append(f'  {topic:32s} {type_name:38s} {count:8d} msgs {rate:9.1f} Hz')
    for topic in never_seen:
        lines.append(f'  {topic:32s} not recorded: never appeared in the ROS graph')
    return lines


def parse(argv: Sequence[str]) -> argparse.Namespace:
    """Command-line options (ROS arguments already removed)."""
    ap = argparse.ArgumentParser(prog='record', description=__doc__.splitlines()[0])
    ap.add_argument('--out', type=Path, required=True, help='MCAP file to write')
    ap.add_argument('--duration', type=float, help='stop after this many seconds')
    ap.add_argument('--topics', nargs='+', default=[], metavar='TOPIC',
                    help='more topics to record (type from the ROS graph)')
    ap.add_argument('--overwrite', action='store_true', help='replace an existing --out file')
    ap.add_argument('--quiet', action='store_true', help='no progress line')
    a = ap.parse_args(list(argv))
    if a.duration is not None and not a.duration > 0:
        ap.error(f'--duration must be positive, got {a.duration}')
    if a.out.exists() and not a.overwrite:
        ap.error(f'{a.out} exists (give --overwrite to replace it)')
    if a.out.is_dir():
        ap.error(f'{a.out} is a directory')
    return a


def main(argv: Sequence[str] | None = None) -> int:
    """Entry point: record until SIGINT, SIGTERM or --duration; exit 0 with a complete file."""
    args = list(sys.argv[1:] if argv is None else argv)
    opts = parse(remove_ros_args(['record'] + args)[1:])
    stop = threading.Event()

    def on_signal(signum: int, frame: object) -> None:
        stop.set()

    previous = {s: signal.signal(s, on_signal) for s in (signal.SIGINT, signal.SIGTERM)}
    rclpy.init(args=['record'] + args, signal_handler_options=SignalHandlerOptions.NO)
    opts.out.parent.mkdir(parents=True, exist_ok=True)
    tty = sys.stderr.isatty()

    def progress(line: str) -> None:
        if not opts.quiet:
            sys.stderr.write(('\r' + line + '\033[K') if tty else line + '\n')
            sys.stderr.flush()

    started, cpu_started = time.monotonic(), time.process_time()
    with open(opts.out, 'wb') as stream:
        writer = BagWriter(stream)
        node = RecordNode(writer, opts.topics, progress)
        # Not rclpy's EventsExecutor (7.1.6): spinning this node it delivered no message at all
        # (tried twice here, 1000 published per topic; cause not found: a one-subscription
        # raw best-effort script did receive). SingleThreadedExecutor delivers every one.
        executor = SingleThreadedExecutor()
        executor.add_node(node)
        print(f'record: recording to {opts.out} '
              f'({", ".join(node.topics) or "nothing"}); Ctrl-C to stop', file=sys.stderr,
              flush=True)
        deadline = None if opts.duration is None else started + opts.duration
        try:
            while not stop.is_set() and rclpy.ok():
                if deadline is not None and time.monotonic() >= deadline:
                    break
                executor.spin_once(timeout_sec=0.1)
        finally:
            for s in previous:  # a second Ctrl-C must not cut the file while it is finished
                signal.signal(s, signal.SIG_IGN)
            topics, never_seen = dict(node.topics), list(node.pending)
            executor.shutdown()
            node.destroy_node()
            writer.finish(os.environ.get('ROS_DISTRO', 'jazzy'))
    if tty and not opts.quiet:
        sys.stderr.write('\n')
    rclpy.try_shutdown()
    lines = summary_lines(writer, topics, opts.out, time.monotonic() - started,
                          time.process_time() - cpu_started, never_seen)
    print('\n'.join(lines))
    return 0


if __name__ == '__main__':
    raise SystemExit(main())
