"""Read a recorded run (MCAP, ros2msg schemas, CDR messages) into numpy arrays.

Pure Python on the ``mcap`` and ``mcap-ros2-support`` libraries (no rclpy), so identification
and plotting work on any machine that has the file.  Times are seconds: ``receive_s`` is the
recorder's receive time (MCAP log time, UNIX epoch), ``stamp_s`` the message's header stamp
(sample instant: UNIX time in real time, simulated time in lockstep).
"""
from __future__ import annotations

import struct
from dataclasses import dataclass, field
from pathlib import Path
from typing import IO, Any, Iterable, Iterator, Mapping, Sequence

import numpy as np
import zstandard
from mcap.exceptions import EndOfFile, McapError
from mcap.reader import NonSeekingReader, SeekingReader
from mcap.writer import CompressionType, Writer
from mcap_ros2.decoder import DecoderFactory

from rotpend_ros.core.topics import CONTROLLER_MODE, JOINT_STATES, MOTOR_COMMAND
from rotpend_ros.core.messages.cdr import JointStateDecoder, JointStateFields
from rotpend_ros.core.messages.msgdef import full_definition, header_stamp_ns, starts_with_header

MAGIC = b'\x89MCAP0\r\n'

#: topic base name -> message type, for the contract topics read_run understands
CONTRACT_TYPES = {
    JOINT_STATES: 'sensor_msgs/msg/JointState',
    MOTOR_COMMAND: 'std_msgs/msg/Float64',
    CONTROLLER_MODE: 'std_msgs/msg/String',
    'diagnostics': 'diagnostic_msgs/msg/DiagnosticArray',
    'clock': 'rosgraph_msgs/msg/Clock',
}


class _Stamp:
    __slots__ = ('sec', 'nanosec')

    def __init__(self, sec: int, nanosec: int) -> None:
        self.sec, self.nanosec = sec, nanosec


class _Header:
    __slots__ = ('stamp', 'frame_id')

    def __init__(self, stamp: _Stamp, frame_id: str) -> None:
        self.stamp, self.frame_id = stamp, frame_id


class JointStateMessage:
    """A decoded JointState with the attributes of the ROS message (``header.stamp.sec``,
    ``name``, ``position``, ...), from core/messages/cdr's decoder."""

    __slots__ = ('header', 'name', 'position', 'velocity', 'effort')

    def __init__(self, f: JointStateFields) -> None:
        self.header = _Header(_Stamp(f.sec, f.nanosec), f.frame_id)
        self.name, self.position = list(f.name), list(f.position)
        self.velocity, self.effort = list(f.velocity), list(f.effort)


class _Decoders(DecoderFactory):
    """mcap_ros2's decoders, JointState's by core/messages/cdr: the generic decoder took 170 us a
    message, most of ``identify``'s time on a few minutes of 500 Hz runs; the layout-cached
    one a few us. Same values (both read the CDR bytes as they are)."""

    def decoder_for(self, message_encoding: str, schema: Any) -> Any:
        if (message_encoding == 'cdr' and schema is not None
                and schema.name == CONTRACT_TYPES[JOINT_STATES]):
            decoder = JointStateDecoder()
            return lambda data: JointStateMessage(decoder.decode(data))
        return super().decoder_for(message_encoding, schema)


# What a damaged file can make the mcap reader or its decompressors raise (CRC mismatches are
# ValueError, short reads struct.error or EndOfFile, bad chunk data zstd's or lz4's errors).
_DAMAGE = (McapError, ValueError, struct.error, EOFError, IndexError, KeyError,
           zstandard.ZstdError, RuntimeError)


class BagError(Exception):
    """A recording that cannot be read as asked: the message names the file and the problem."""


@dataclass
class JointStates:
    """joint_states: N samples of n joints."""

    stamp_s: np.ndarray          # header stamp, s
    receive_s: np.ndarray        # receive time, s (UNIX)
    names: list[str]
    position: np.ndarray         # N x n, rad
    velocity: np.ndarray         # N x n, rad/s
    effort: np.ndarray           # N x n, N m

    def __len__(self) -> int:
        return len(self.stamp_s)

    def time_s(self) -> np.ndarray:
        """Sample time from the first sample, s, on the stamps' clock, never going back.

        Lockstep stamps are simulated time, which a simulator ``reset`` sets back to zero;
        there (and at any other step back) the time goes on by the median sample period.
        """
        return continuous_time(self.stamp_s)


def continuous_time(stamp_s: np.ndarray) -> np.ndarray:
    """Stamps (s) made relative to the first and continued across steps back (resets)."""
    stamp_s = np.asarray(stamp_s, dtype=float)
    if len(stamp_s) < 2:
        return np.zeros(len(stamp_s))
    step = np.diff(stamp_s)
    forward = step[step > 0]
    period = float(np.median(forward)) if len(forward) else 0.0
    return np.concatenate(([0.0], np.cumsum(np.where(step < 0, period, step))))


@dataclass
class Commands:
    """motor_command (volts)."""

    receive_s: np.ndarray
    volts: np.ndarray

    def __len__(self) -> int:
        return len(self.receive_s)


@dataclass
class Modes:
    """controller/mode strings."""

    receive_s: np.ndarray
    text: list[str]

    def __len__(self) -> int:
        return len(self.receive_s)

    def at(self, t: np.ndarray) -> list[str]:
        """The mode in force at each receive time in ``t`` ('' before the first)."""
        idx = np.searchsorted(self.receive_s, np.asarray(t), side='right') - 1
        return [self.text[i] if i >= 0 else '' for i in idx]


@dataclass
class ClockTrace:
    """/clock (simulated time, lockstep only)."""

    receive_s: np.ndarray
    clock_s: np.ndarray

    def __len__(self) -> int:
        return len(self.receive_s)


@dataclass
class Run:
    """One recording: the contract topics as arrays, and every topic's message count."""

    path: Path
    joint_states: JointStates
    motor_command: Commands
    mode: Modes
    clock: ClockTrace
    diagnostics: list[tuple[float, dict[str, dict[str, str]]]] = field(default_factory=list)
    topics: dict[str, tuple[str, int]] = field(default_factory=dict)  # name -> (type, count)
    truncated: bool = False

    def command_per_sample(self) -> np.ndarray:
        """The command that answered each joint_states sample (V), NaN where none did.

        A controller answers the latest sample it has; so does this mapping: each command
        belongs to the last sample received before it, and a sample answered more than once
        keeps the last answer.  Receive times are the recorder's, and a sample and the
        previous sample's answer come from two processes: the recorder can see them in either
        order, and then that answer is attributed one sample late and the sample before it
        gets NaN (11-12 % of the samples in two lockstep recordings on this loaded machine).
        Commands carry no stamp, so nothing better can be read from the file.
        """
        js, cmd = self.joint_states, self.motor_command
        out = np.full(len(js), np.nan)
        if not len(js) or not len(cmd):
            return out
        order = np.argsort(js.receive_s, kind='stable')
        k = np.searchsorted(js.receive_s[order], cmd.receive_s, side='right') - 1
        ok = k >= 0
        out[order[k[ok]]] = cmd.volts[ok]  # later commands overwrite earlier ones
        return out


@dataclass
class TopicStats:
    """What a :class:`BagWriter` wrote on one topic."""

    type_name: str
    count: int = 0
    first_ns: int = 0
    last_ns: int = 0

    @property
    def rate_hz(self) -> float:
        """Mean message rate between the first and the last message (0 below two)."""
        span = (self.last_ns - self.first_ns) * 1e-9
        return (self.count - 1) / span if self.count > 1 and span > 0 else 0.0


class BagWriter:
    """Serialised (CDR) messages into an MCAP file with ros2msg schemas, as rosbag2 writes.

    Messages are written as received, never re-encoded.  The publish time of a message whose
    type starts with a ``std_msgs/Header`` is its header stamp, otherwise its log time.
    Chunks are zstd-compressed and small (256 KiB: a few seconds of a 500 Hz loop), so a
    recorder killed without warning loses little; :meth:`finish` writes the index and footer.
    """

    def __init__(self, stream: IO[bytes], library: str = 'rotpend_ros record',
                 chunk_size: int = 256 * 1024) -> None:
        self._stream = stream
        self._writer = Writer(stream, chunk_size=chunk_size, compression=CompressionType.ZSTD)
        self._writer.start(profile='ros2', library=library)
        self._schemas: dict[str, int] = {}
        self._definitions: dict[str, str] = {}
        self._channels: dict[str, int] = {}
        self._stamped: dict[str, bool] = {}
        self.stats: dict[str, TopicStats] = {}
        self.finished = False

    def schema(self, type_name: str, definition: str | None = None) -> str:
        """Register the ros2msg schema of ``type_name`` once; returns its definition text.

        Raises
        ------
        rotpend_ros.core.messages.msgdef.DefinitionError
            No .msg definition found (when ``definition`` is not given).
        """
        if type_name not in self._schemas:
            text = full_definition(type_name) if definition is None else definition
            self._schemas[type_name] = self._writer.register_schema(
                name=type_name, encoding='ros2msg', data=text.encode())
            self._definitions[type_name] = text
        return self._definitions[type_name]

    def has_channel(self, topic: str) -> bool:
        """True once :meth:`channel` registered ``topic``."""
        return topic in self._channels

    def channel(self, topic: str, type_name: str,
                metadata: Mapping[str, str] | None = None) -> None:
        """Register a topic (its schema first if needed); ``metadata`` as rosbag2 writes it
        (``offered_qos_profiles``, ``topic_type_hash``)."""
        definition = self.schema(type_name)
        self._channels[topic] = self._writer.register_channel(
            topic=topic, message_encoding='cdr', schema_id=self._schemas[type_name],
            metadata=dict(metadata or {'offered_qos_profiles': ''}))
        self._stamped[topic] = starts_with_header(definition)
        self.stats.setdefault(topic, TopicStats(type_name))

    def write(self, topic: str, data: bytes, log_ns: int) -> None:
        """One CDR message received at ``log_ns`` (UNIX ns) on a registered topic."""
        stats = self.stats[topic]
        publish_ns = header_stamp_ns(data) if self._stamped[topic] else None
        self._writer.add_message(channel_id=self._channels[topic], log_time=log_ns,
                                 data=data, publish_time=log_ns if publish_ns is None
                                 else publish_ns, sequence=stats.count & 0xFFFFFFFF)
        if stats.count == 0:
            stats.first_ns = log_ns
        stats.count += 1
        stats.last_ns = log_ns

    def flush(self) -> None:
        """Hand what is written so far (header, schemas, complete chunks) to the OS, so a
        recorder killed without warning leaves a file that ends only in the open chunk."""
        self._stream.flush()

    def finish(self, ros_distro: str = 'jazzy') -> None:
        """Write rosbag2's ``rosbag2`` metadata record (``ROS_DISTRO``), the summary, index and
        footer; the file is complete afterwards."""
        if not self.finished:
            self._writer.add_metadata('rosbag2', {'ROS_DISTRO': ros_distro})
            self._writer.finish()
            self.finished = True


def check_file(path: Path) -> None:
    """BagError unless ``path`` exists and looks like a complete MCAP file."""
    if not path.exists():
        raise BagError(f'{path}: no such file')
    if path.is_dir():
        raise BagError(f'{path}: is a directory, not an MCAP file')
    size = path.stat().st_size
    with open(path, 'rb') as f:
        head = f.read(len(MAGIC))
        if size and head != MAGIC:
            raise BagError(f'{path}: not an MCAP file (it does not start with the MCAP magic)')
        f.seek(max(0, size - len(MAGIC)))
        tail = f.read(len(MAGIC))
    if size == 0:
        raise BagError(f'{path}: empty file (the recorder wrote nothing: killed at once?)')
    if size < 2 * len(MAGIC) or tail != MAGIC:
        raise BagError(f'{path}: truncated MCAP ({size} bytes, no footer): the recorder did '
                       'not finish the file (killed?); read_run(..., allow_truncated=True) '
                       'recovers the complete chunks')


def _truncated(path: Path, allow_truncated: bool) -> bool:
    """False for a complete file; True for a truncated one if allowed; BagError otherwise."""
    try:
        check_file(path)
    except BagError as err:
        if allow_truncated and 'truncated MCAP' in str(err):
            return True
        raise
    return False


def iter_decoded(path: str | Path, topics: Iterable[str] | None = None,
                 allow_truncated: bool = False) -> Iterator[tuple[str, str, int, Any]]:
    """Yield (topic, type, log_time_ns, message) of a file, in log-time order.

    Raises
    ------
    BagError
        Missing, not MCAP, truncated (unless ``allow_truncated``) or corrupt.
    """
    path = Path(path)
    truncated = _truncated(path, allow_truncated)
    wanted = None if topics is None else list(topics)
    try:
        with open(path, 'rb') as f:
            cls = NonSeekingReader if truncated else SeekingReader
            reader = cls(f, validate_crcs=True, decoder_factories=[_Decoders()])
            try:
                for schema, channel, message, decoded in reader.iter_decoded_messages(
                        topics=wanted, log_time_order=not truncated):
                    yield channel.topic, schema.name, message.log_time, decoded
            except EndOfFile:
                # A truncated file ends in the middle of a record: keep what came before.
                if not truncated:
                    raise
    except BagError:
        raise
    except _DAMAGE as err:
        raise BagError(f'{path}: corrupt MCAP ({type(err).__name__}: {err})') from None


def _pick(topics: dict[str, tuple[str, int]], base: str, namespace: str | None) -> str | None:
    """The recorded name of contract topic ``base`` (under ``namespace`` if given)."""
    want_type = CONTRACT_TYPES[base]
    if namespace is not None:
        names = ['/' + '/'.join(p for p in (namespace.strip('/'), base) if p)]
        if base in ('clock', 'diagnostics'):  # absolute by convention
            names.append('/' + base)
        return next((n for n in names if n in topics and topics[n][0] == want_type), None)
    candidates = [n for n, (typ, _) in topics.items()
                  if typ == want_type and (n == '/' + base or n.endswith('/' + base))]
    if len(candidates) > 1:
        exact = '/' + base
        if exact in candidates:
            return exact
        raise BagError(f'several {base} topics ({", ".join(sorted(candidates))}): '
                       'name the rig with namespace=')
    return candidates[0] if candidates else None


def topic_summary(path: str | Path) -> dict[str, tuple[str, int]]:
    """{topic: (type, message count)} from the file's summary section."""
    path = Path(path)
    check_file(path)
    try:
        with open(path, 'rb') as f:
            summary = SeekingReader(f).get_summary()
    except _DAMAGE as err:
        raise BagError(f'{path}: corrupt MCAP ({type(err).__name__}: {err})') from None
    if summary is None:
        raise BagError(f'{path}: MCAP without a summary section')
    counts = summary.statistics.channel_message_counts if summary.statistics else {}
    out = {}
    for cid, ch in summary.channels.items():
        schema = summary.schemas.get(ch.schema_id)
        out[ch.topic] = (schema.name if schema else '', int(counts.get(cid, 0)))
    return out


def read_run(path: str | Path, require: Sequence[str] = ('joint_states',),
             namespace: str | None = None, allow_truncated: bool = False) -> Run:
    """A recording's contract topics as numpy arrays.

    Parameters
    ----------
    path
        The MCAP file.
    require
        Contract topic base names (``joint_states``, ``motor_command``, ``controller/mode``,
        ``clock``, ``diagnostics``) that must hold at least one message.
    namespace
        The rig's namespace when the file holds several rigs (``/rig1``); otherwise the topics
        are found by their base name and type.
    allow_truncated
        Read a file the recorder did not finish (killed) up to its last complete chunk, instead
        of raising.

    Raises
    ------
    BagError
        Missing, not MCAP, truncated, corrupt, or a required topic missing or empty.
    """
    path = Path(path)
    for name in require:
        if name not in CONTRACT_TYPES:
            raise BagError(f'unknown topic {name!r} in require (one of '
                           f'{", ".join(CONTRACT_TYPES)})')
    rows: dict[str, list[tuple[int, Any]]] = {}
    types: dict[str, str] = {}
    truncated = _truncated(path, allow_truncated)
    for topic, typ, log_ns, msg in iter_decoded(path, allow_truncated=allow_truncated):
        types[topic] = typ
        rows.setdefault(topic, []).append((log_ns, msg))
    topics = {t: (types[t], len(rows[t])) for t in rows}
    names = {base: _pick(topics, base, namespace) for base in CONTRACT_TYPES}
    missing = [b for b in require if names[b] is None]
    if missing:
        have = ', '.join(f'{t} ({typ}, {n})' for t, (typ, n) in sorted(topics.items()))
        raise BagError(f'{path}: no messages on {", ".join(missing)} '
                       f'(the file has: {have or "no messages at all"})')

    def of(base: str) -> list[tuple[int, Any]]:
        return rows.get(names[base], []) if names[base] else []

    return Run(path=path, joint_states=_joint_states(path, of('joint_states')),
               motor_command=Commands(*_columns(of('motor_command'), lambda m: m.data)),
               mode=_modes(of('controller/mode')),
               clock=ClockTrace(*_columns(of('clock'), lambda m: _stamp(m.clock))),
               diagnostics=[(ns * 1e-9, {s.name: {kv.key: kv.value for kv in s.values}
                                         for s in m.status}) for ns, m in of('diagnostics')],
               topics=topics, truncated=truncated)


def _stamp(t: Any) -> float:
    return t.sec + 1e-9 * t.nanosec


def _columns(rows: list[tuple[int, Any]], get: Any) -> tuple[np.ndarray, np.ndarray]:
    rx = np.array([ns for ns, _ in rows], dtype=np.int64) * 1e-9
    return rx, np.array([get(m) for _, m in rows], dtype=float)


def _modes(rows: list[tuple[int, Any]]) -> Modes:
    return Modes(np.array([ns for ns, _ in rows], dtype=np.int64) * 1e-9,
                 [m.data for _, m in rows])


def _joint_states(path: Path, rows: list[tuple[int, Any]]) -> JointStates:
    if not rows:
        empty = np.zeros((0, 0))
        return JointStates(np.zeros(0), np.zeros(0), [], empty, empty, empty)
    names = list(rows[0][1].name)
    n = len(names)
    arrays: dict[str, np.ndarray] = {k: np.full((len(rows), n), np.nan)
                                     for k in ('position', 'velocity', 'effort')}
    for i, (_, m) in enumerate(rows):
        if list(m.name) != names:
            raise BagError(f'{path}: joint_states message {i} names {list(m.name)}, the first '
                           f'named {names}: one rig per topic')
        for key, arr in arrays.items():
            values = getattr(m, key)
            if len(values) == n:
                arr[i] = values
            elif len(values):
                raise BagError(f'{path}: joint_states message {i} has {len(values)} {key} '
                               f'values for {n} joints')
    stamp = np.array([_stamp(m.header.stamp) for _, m in rows])
    rx = np.array([ns for ns, _ in rows], dtype=np.int64) * 1e-9
    return JointStates(stamp, rx, names, arrays['position'], arrays['velocity'],
                       arrays['effort'])
