"""Recording to MCAP: the record executable, the core reader, the plot tool.

Messages published by an in-test node are recorded by the installed `record` process and read back
with `rosbags` (an independent reader) and with rotpend_ros.core.messages.bag; files written by
BagWriter from messages serialised by rosbags test the reader and its errors without ROS.
"""
import io
import re
import signal
import time
from pathlib import Path

import numpy as np
import pytest
from mcap.reader import NonSeekingReader
from rosbags.highlevel import AnyReader
from rosbags.typesys import Stores, get_types_from_msg, get_typestore

from rotpend_ros.core.messages.bag import (BagError, BagWriter, continuous_time, read_run,
                                           topic_summary)
from rotpend_ros.core.messages.msgdef import (SEPARATOR, DefinitionError, dependencies,
                                              full_definition, header_stamp_ns, starts_with_header)
from rotpend_ros.tools import plot
from rotpend_ros.testing.emulated_rig import wait_for
from rotpend_ros.testing.processes import NodeProcess, executable, ros_env
from rotpend_ros.tools.record import progress_counts

pytestmark = pytest.mark.timeout(120)

TYPES = {'joint_states': 'sensor_msgs/msg/JointState', 'motor_command': 'std_msgs/msg/Float64',
         'controller/mode': 'std_msgs/msg/String',
         'diagnostics': 'diagnostic_msgs/msg/DiagnosticArray',
         'clock': 'rosgraph_msgs/msg/Clock', 'extra': 'std_msgs/msg/Int32'}


def typestore_from_definitions():
    """rosbags' own types, built only from the schema texts our recorder writes."""
    store = get_typestore(Stores.EMPTY)
    for name in TYPES.values():
        store.register(get_types_from_msg(full_definition(name), name))
    return store


# --- message definitions ----------------------------------------------------------------------
@pytest.mark.unit
def test_definitions_follow_rosbag2s_layout_and_parse_in_rosbags():
    text = full_definition('sensor_msgs/msg/JointState')
    sections = text.split(SEPARATOR)
    assert 'string[] name' in sections[0] and 'float64[] effort' in sections[0]
    assert [s.splitlines()[0] for s in sections[1:]] == ['MSG: std_msgs/Header',
                                                         'MSG: builtin_interfaces/Time']
    diag = full_definition('diagnostic_msgs/msg/DiagnosticArray')
    assert diag.count('MSG: ') == 4  # Header, Time, DiagnosticStatus, KeyValue, each once
    assert dependencies('byte OK=0\nKeyValue[] values\nstring<=5 s\n', 'diagnostic_msgs') == \
        ['diagnostic_msgs/KeyValue']
    assert starts_with_header(text) and not starts_with_header(full_definition(TYPES['clock']))
    store = typestore_from_definitions()
    msg = store.types['sensor_msgs/msg/JointState']
    assert [f for f in msg.__dataclass_fields__ if f != '__msgtype__'] == \
        ['header', 'name', 'position', 'velocity', 'effort']
    with pytest.raises(DefinitionError, match='no definition of nonexistent_msgs/msg/Foo'):
        full_definition('nonexistent_msgs/msg/Foo')
    with pytest.raises(DefinitionError, match='not a message type name'):
        full_definition('JointState')


@pytest.mark.unit
def test_header_stamp_read_from_cdr_in_both_byte_orders():
    store = typestore_from_definitions()
    Time = store.types['builtin_interfaces/msg/Time']
    Header = store.types['std_msgs/msg/Header']
    JointState = store.types['sensor_msgs/msg/JointState']
    msg = JointState(Header(Time(12, 345), 'f'), ['a'], np.array([1.0]), np.array([]),
                     np.array([]))
    for little in (True, False):
        cdr = bytes(store.serialize_cdr(msg, JointState.__msgtype__, little_endian=little))
        assert header_stamp_ns(cdr) == 12_000_000_345
    assert header_stamp_ns(b'\x00\x01') is None


# --- core reader on files written by BagWriter -------------------------------------------------
def write_known_file(path, n=200, namespace='/rig1'):
    """A run of n samples serialised by rosbags; returns what was written."""
    store = typestore_from_definitions()
    T = store.types
    Time, Header = T['builtin_interfaces/msg/Time'], T['std_msgs/msg/Header']
    t0 = 1_800_000_000_000_000_000
    expected = {'position': [], 'volts': [], 'stamp_ns': [], 'modes': []}
    with open(path, 'wb') as f:
        w = BagWriter(f, chunk_size=4096)  # small chunks: a cut file keeps most of them
        for base in ('joint_states', 'motor_command', 'controller/mode'):
            w.channel(f'{namespace}/{base}', TYPES[base])
        w.channel('/clock', TYPES['clock'])

        def put(base, msg, at):
            topic = '/clock' if base == 'clock' else f'{namespace}/{base}'
            w.write(topic, bytes(store.serialize_cdr(msg, TYPES[base])), at)

        put('controller/mode', T[TYPES['controller/mode']]('idle'), t0)
        expected['modes'].append('idle')
        for i in range(n):
            stamp = 1000 * 1_000_000_000 + i * 2_000_000
            pos = np.array([0.01 * i, np.pi - 0.001 * i])
            js = T[TYPES['joint_states']](
                Header(Time(stamp // 1_000_000_000, stamp % 1_000_000_000), ''),
                ['arm', 'pendulum'], pos, pos * 2.0, np.array([0.1 * i, 0.0]))
            put('joint_states', js, t0 + 1000 + i * 2_000_000)
            put('clock', T[TYPES['clock']](Time(stamp // 1_000_000_000,
                                                stamp % 1_000_000_000)), t0 + 1500 + i * 2_000_000)
            put('motor_command', T[TYPES['motor_command']](0.5 * i), t0 + 2000 + i * 2_000_000)
            expected['position'].append(pos)
            expected['volts'].append(0.5 * i)
            expected['stamp_ns'].append(stamp)
            if i == n // 2:
                put('controller/mode', T[TYPES['controller/mode']]('swing_up'),
                    t0 + 2500 + i * 2_000_000)
                expected['modes'].append('swing_up')
        w.finish()
    return expected


@pytest.mark.unit
def test_core_reader_gives_the_written_values_as_arrays(tmp_path):
    path = tmp_path / 'known.mcap'
    exp = write_known_file(path)
    run = read_run(path, require=('joint_states', 'motor_command', 'controller/mode', 'clock'))
    js = run.joint_states
    assert js.names == ['arm', 'pendulum'] and js.position.shape == (200, 2)
    np.testing.assert_array_equal(js.position, np.array(exp['position']))
    np.testing.assert_array_equal(js.velocity, 2.0 * np.array(exp['position']))
    np.testing.assert_allclose(js.stamp_s, np.array(exp['stamp_ns']) * 1e-9, rtol=0, atol=1e-9)
    np.testing.assert_allclose(run.clock.clock_s, js.stamp_s, rtol=0, atol=1e-9)
    np.testing.assert_array_equal(run.motor_command.volts, exp['volts'])
    assert run.mode.text == exp['modes']
    assert run.mode.at(js.receive_s[[0, -1]]) == ['idle', 'swing_up']
    assert np.all(np.diff(js.receive_s) > 0)
    assert run.topics['/rig1/joint_states'] == ('sensor_msgs/msg/JointState', 200)
    assert topic_summary(path)['/rig1/motor_command'] == ('std_msgs/msg/Float64', 200)
    # rosbags sees the same, and header stamps are the publish times
    with AnyReader([path]) as reader:
        conn = next(c for c in reader.connections if c.topic == '/rig1/joint_states')
        first = next(reader.messages(connections=[conn]))
        assert reader.deserialize(first[2], conn.msgtype).header.stamp.sec == 1000
    assert read_run(path, namespace='rig1').joint_states.position.shape == (200, 2)
    # each command was written just after its sample: it answers that sample
    np.testing.assert_array_equal(run.command_per_sample(), exp['volts'])


@pytest.mark.unit
def test_sample_time_goes_on_across_a_simulator_reset():
    stamps = np.array([5.0, 5.002, 5.004, 0.0, 0.002, 0.002, 0.004])  # reset, then a repeat
    np.testing.assert_allclose(continuous_time(stamps),
                               [0, 0.002, 0.004, 0.006, 0.008, 0.008, 0.010], atol=1e-12)
    assert len(continuous_time(np.array([1.0]))) == 1


@pytest.mark.unit
def test_missing_corrupt_and_truncated_files_raise_clear_errors(tmp_path):
    path = tmp_path / 'known.mcap'
    write_known_file(path)
    data = path.read_bytes()
    with pytest.raises(BagError, match='no such file'):
        read_run(tmp_path / 'absent.mcap')
    (tmp_path / 'text.mcap').write_text('hello')
    with pytest.raises(BagError, match='not an MCAP file'):
        read_run(tmp_path / 'text.mcap')
    (tmp_path / 'empty.mcap').write_bytes(b'')
    for allow in (False, True):
        with pytest.raises(BagError, match='empty file'):
            read_run(tmp_path / 'empty.mcap', allow_truncated=allow)
    cut = tmp_path / 'cut.mcap'
    cut.write_bytes(data[:len(data) // 2])
    with pytest.raises(BagError, match='truncated MCAP'):
        read_run(cut)
    partial = read_run(cut, allow_truncated=True)
    assert partial.truncated and 10 < len(partial.joint_states) < 200
    np.testing.assert_array_equal(partial.joint_states.position[:, 0],
                                  0.01 * np.arange(len(partial.joint_states)))
    bad = bytearray(data)
    middle = len(data) // 3
    bad[middle:middle + 64] = bytes(64)  # zeros inside a compressed chunk
    (tmp_path / 'bad.mcap').write_bytes(bytes(bad))
    with pytest.raises(BagError, match='corrupt MCAP'):
        read_run(tmp_path / 'bad.mcap')
    with pytest.raises(BagError, match=r'no messages on diagnostics \(the file has: '):
        read_run(path, require=('joint_states', 'diagnostics'))
    with pytest.raises(BagError, match="unknown topic 'joint_state'"):
        read_run(path, require=('joint_state',))
    with pytest.raises(BagError, match='no messages on joint_states'):
        read_run(path, namespace='/rig2')


@pytest.mark.unit
def test_plot_tool_overlays_files_and_refuses_a_bad_one(tmp_path, capsys):
    a, b = tmp_path / 'sim.mcap', tmp_path / 'rig.mcap'
    write_known_file(a)
    write_known_file(b, n=150)
    out = tmp_path / 'overlay.png'
    assert plot.main([str(a), str(b), '--out', str(out), '--align', 'swing_up']) == 0
    assert out.read_bytes()[:8] == b'\x89PNG\r\n\x1a\n'
    tr = plot.trace(read_run(b), 'rig', align='swing_up')
    assert tr.mode_t[1] == pytest.approx(0.0) and tr.t[0] < 0
    (tmp_path / 'junk.mcap').write_bytes(b'junk')
    assert plot.main([str(tmp_path / 'junk.mcap'), '--out', str(tmp_path / 'x.png')]) == 1
    assert 'junk.mcap: not an MCAP file' in capsys.readouterr().err
    assert not (tmp_path / 'x.png').exists()


# --- the record executable against an in-test publisher ----------------------------------------
class Publishers:
    """An rclpy node of the test's own (own Context) publishing the contract topics."""

    def __init__(self, namespace):
        import rclpy
        from diagnostic_msgs.msg import DiagnosticArray
        from rclpy.node import Node
        from rosgraph_msgs.msg import Clock
        from sensor_msgs.msg import JointState
        from std_msgs.msg import Float64, Int32, String

        from rotpend_ros.ros.contract import LATCHED_QOS, SENSOR_QOS
        self.rclpy = rclpy
        self.context = rclpy.Context()
        rclpy.init(context=self.context)
        self.node = Node('record_test_publisher', namespace=namespace, context=self.context)
        n = self.node
        self.msgs = {'JointState': JointState, 'Float64': Float64, 'String': String,
                     'DiagnosticArray': DiagnosticArray, 'Clock': Clock, 'Int32': Int32}
        self.pubs = {
            'joint_states': n.create_publisher(JointState, 'joint_states', 10),
            'motor_command': n.create_publisher(Float64, 'motor_command', SENSOR_QOS),
            'controller/mode': n.create_publisher(String, 'controller/mode', LATCHED_QOS),
            'diagnostics': n.create_publisher(DiagnosticArray, '/diagnostics', 10),
            'clock': n.create_publisher(Clock, '/clock', 10),
            'extra': n.create_publisher(Int32, 'extra', 10),
        }

    def matched(self):
        return all(p.get_subscription_count() > 0 for p in self.pubs.values())

    def sample(self, i):
        """Publish sample i on every stream topic (and diagnostics every 50th)."""
        m = self.msgs
        js = m['JointState']()
        js.header.stamp.sec, js.header.stamp.nanosec = 100 + i // 500, (i % 500) * 2_000_000
        js.name = ['arm', 'pendulum']
        js.position, js.velocity, js.effort = [0.001 * i, 3.0], [0.5, -0.5], [0.01 * i, 0.0]
        self.pubs['joint_states'].publish(js)
        self.pubs['motor_command'].publish(m['Float64'](data=0.25 * i))
        clock = m['Clock']()
        clock.clock.sec, clock.clock.nanosec = js.header.stamp.sec, js.header.stamp.nanosec
        self.pubs['clock'].publish(clock)
        self.pubs['extra'].publish(m['Int32'](data=i))
        if i % 50 == 0:
            self.pubs['diagnostics'].publish(m['DiagnosticArray']())

    def close(self):
        self.node.destroy_node()
        self.rclpy.try_shutdown(context=self.context)


def counts_seen(proc):
    """The last progress line's counts, {name: n}."""
    return progress_counts(proc.output())


@pytest.fixture
def recording(installed, ros_domain, tmp_path):
    """Start `record` in /rig1 (with the named topic `extra`) and an in-test publisher."""
    out = tmp_path / 'run.mcap'
    pub = Publishers('/rig1')
    pub.pubs['controller/mode'].publish(pub.msgs['String'](data='idle'))  # before the recorder
    proc = NodeProcess([str(executable(installed, 'record')), '--out', str(out), '--topics',
                        'extra', '--ros-args', '-r', '__ns:=/rig1'],
                       ros_env(installed, ros_domain), tmp_path / 'record.log')
    try:
        assert wait_for(pub.matched, 30.0), proc.output()
        yield pub, proc, out
    finally:
        proc.stop()
        pub.close()


def read_with_rosbags(path):
    """{topic: [(log_ns, message)]} by rosbags, with the file's own definitions."""
    out = {}
    with AnyReader([Path(path)]) as reader:
        for conn, t, raw in reader.messages():
            out.setdefault(conn.topic, []).append((t, reader.deserialize(raw, conn.msgtype)))
        hashes = {c.topic: reader.typestore.hash_rihs01(c.msgtype) for c in reader.connections}
    return out, hashes


@pytest.mark.dds
def test_record_then_sigint_gives_a_complete_file_rosbags_reads_value_for_value(recording):
    pub, proc, out = recording
    n = 300
    for i in range(n):
        pub.sample(i)
        time.sleep(0.002)  # pacing of a 500 Hz stream, not synchronisation
    want = {'rig1/joint_states': n, 'rig1/motor_command': n, 'clock': n, 'rig1/extra': n,
            'diagnostics': n // 50, 'rig1/controller/mode': 1}
    seen = wait_for(lambda: counts_seen(proc) == want and counts_seen(proc), 30.0)
    assert seen == want, proc.output()
    proc.popen.send_signal(signal.SIGINT)
    assert proc.popen.wait(20) == 0, proc.output()
    msgs, hashes = read_with_rosbags(out)
    assert {t: len(v) for t, v in msgs.items()} == {'/' + k: v for k, v in want.items()}
    js = [m for _, m in msgs['/rig1/joint_states']]
    np.testing.assert_array_equal([m.position[0] for m in js], 0.001 * np.arange(n))
    assert [m.header.stamp.nanosec for m in js[:3]] == [0, 2_000_000, 4_000_000]
    assert [m.data for _, m in msgs['/rig1/motor_command']] == [0.25 * i for i in range(n)]
    assert [m.data for _, m in msgs['/rig1/extra']] == list(range(n))
    assert msgs['/rig1/controller/mode'][0][1].data == 'idle'  # latched, published earlier
    # The schemas we wrote hash (rosbags' RIHS01) to what the ROS graph reported per topic.
    from mcap.reader import make_reader
    with open(out, 'rb') as f:
        summary = make_reader(f).get_summary()
        first = next(make_reader(f).iter_messages(topics=['/rig1/joint_states']))[2]
    for ch in summary.channels.values():
        assert ch.metadata['topic_type_hash'] == hashes[ch.topic], ch.topic
        assert 'reliability:' in ch.metadata['offered_qos_profiles']
    assert first.publish_time == 100 * 1_000_000_000  # header stamp
    with open(out, 'rb') as f:  # a linear read of every record, each chunk's CRC checked
        assert sum(1 for _ in NonSeekingReader(f, validate_crcs=True).iter_messages()) == \
            sum(want.values())
    assert abs(first.log_time - time.time_ns()) < 120e9  # receive time, UNIX
    # The core reader on the same file.
    run = read_run(out, require=('joint_states', 'motor_command', 'controller/mode', 'clock'))
    np.testing.assert_array_equal(run.joint_states.effort[:, 0], 0.01 * np.arange(n))
    np.testing.assert_array_equal(run.motor_command.volts, 0.25 * np.arange(n))
    assert run.mode.text == ['idle'] and len(run.clock) == n and len(run.diagnostics) == n // 50
    text = proc.output()
    assert re.search(r'/rig1/joint_states +sensor_msgs/msg/JointState +300 msgs', text), text


@pytest.mark.dds
@pytest.mark.parametrize('sig', [signal.SIGINT, signal.SIGTERM])
def test_a_recording_cut_while_messages_flow_is_finalised(recording, sig):
    pub, proc, out = recording
    i = 0
    while counts_seen(proc).get('rig1/joint_states', 0) < 100:
        pub.sample(i)
        i += 1
        time.sleep(0.001)
        assert i < 30000, proc.output()
    proc.popen.send_signal(sig)  # while the stream goes on
    while proc.running and i < 60000:
        pub.sample(i)
        i += 1
        time.sleep(0.001)
    assert proc.popen.wait(20) == 0, proc.output()
    msgs, _ = read_with_rosbags(out)
    values = [m.data for _, m in msgs['/rig1/extra']]
    assert len(values) >= 100 and values == sorted(values)
    summary = re.search(r'/rig1/extra +std_msgs/msg/Int32 +(\d+) msgs', proc.output())
    assert summary and int(summary.group(1)) == len(values)
    assert len(read_run(out).joint_states) == len(msgs['/rig1/joint_states'])


@pytest.mark.process
def test_record_refuses_bad_options_with_a_message(installed, ros_domain, tmp_path):
    exists = tmp_path / 'exists.mcap'
    exists.write_bytes(b'')
    env = ros_env(installed, ros_domain)
    for args, message in ((['--out', str(exists)], 'exists (give --overwrite'),
                          (['--out', str(tmp_path / 'a.mcap'), '--duration', '-1'],
                           '--duration must be positive')):
        proc = NodeProcess([str(executable(installed, 'record'))] + args, env,
                           tmp_path / 'bad.log')
        assert proc.popen.wait(60) == 2
        proc.stop()
        assert message in proc.output()
    assert not (tmp_path / 'a.mcap').exists()
    assert executable(installed, 'plot').is_file()


@pytest.mark.dds
def test_duration_stops_the_recorder_by_itself(installed, ros_domain, tmp_path):
    out = tmp_path / 'short.mcap'
    proc = NodeProcess([str(executable(installed, 'record')), '--out', str(out),
                        '--duration', '0.5', '--quiet', '--topics', 'nobody/publishes'],
                       ros_env(installed, ros_domain), tmp_path / 'short.log')
    assert proc.popen.wait(60) == 0, proc.output()
    proc.stop()
    assert 'record: wrote' in proc.output()
    assert re.search('/nobody/publishes +not recorded: never appeared', proc.output())
    with pytest.raises(BagError, match='no messages on joint_states'):
        read_run(out)
    assert io.BytesIO(out.read_bytes()).read(8) == b'\x89MCAP0\r\n'


@pytest.mark.process
def test_recording_simulator_and_controller_in_lockstep(installed, ros_domain, tmp_path):
    """The real nodes: joint_states stamps and /clock are the same simulated instants, the
    commands follow the samples, the controller's latched mode is there."""
    from rotpend_ros.core.config import RigConfig
    from rotpend_ros.testing.processes import installed_config
    config = installed_config(installed, 'furuta')
    dt = RigConfig.from_file(config).dt
    env = ros_env(installed, ros_domain)
    out = tmp_path / 'lockstep.mcap'
    rec = NodeProcess([str(executable(installed, 'record')), '--out', str(out)], env,
                      tmp_path / 'record.log')
    params = ['--ros-args', '--params-file', str(config), '-p', 'simulator.lockstep:=true',
              '-p', 'simulator.lockstep_timeout:=5.0']

    def start(name):
        return NodeProcess([str(executable(installed, name))] + params, env,
                           tmp_path / f'{name}.log')
    # The controller first, and the simulator only once the recorder holds the controller's
    # latched mode: the recorder has then matched the controller's participant.  A lockstep
    # run is over in about a second, and in CI the recorder once discovered the controller
    # only after the run (856 samples, no command recorded).
    nodes = [start('controller_node')]
    try:
        assert wait_for(lambda: counts_seen(rec).get('controller/mode', 0) > 0, 60.0), \
            rec.output()
        nodes.append(start('simulator_node'))
        assert wait_for(lambda: counts_seen(rec).get('clock', 0) > 500
                        and counts_seen(rec).get('motor_command', 0) > 500, 60.0), rec.output()
    finally:
        codes = [p.stop() for p in nodes]
        rec_code = rec.stop()
    assert codes == [0, 0] and rec_code == 0, rec.output()
    run = read_run(out, require=('joint_states', 'motor_command', 'controller/mode', 'clock'))
    js = run.joint_states
    assert js.names == ['arm', 'pendulum'] and len(js) > 500
    steps = np.diff(js.stamp_s) / dt
    # Simulated time, never back; repeated while the simulator waits for the first command,
    # and a best-effort reader may skip a sample.
    assert np.all(steps >= 0) and np.count_nonzero(steps) > 0.9 * len(steps)
    np.testing.assert_allclose(steps, np.round(steps), atol=1e-6)
    common = np.intersect1d(np.round(js.stamp_s / dt), np.round(run.clock.clock_s / dt))
    assert len(common) > 0.9 * len(js)
    assert len(run.motor_command) > 0.9 * len(js)
    # by receive time: a command seen after the next sample goes to that one (about 12 % here)
    assert np.count_nonzero(np.isfinite(run.command_per_sample())) > 0.7 * len(js)
    assert 'idle' in run.mode.text or 'swing_up' in run.mode.text
    assert 'record: wrote' in rec.output()


@pytest.mark.dds
def test_a_killed_recorder_leaves_a_file_the_reader_calls_truncated(recording):
    pub, proc, out = recording
    i = 0
    while counts_seen(proc).get('rig1/joint_states', 0) < 50:
        pub.sample(i)
        i += 1
        time.sleep(0.002)
        assert i < 15000, proc.output()
    proc.popen.send_signal(signal.SIGKILL)  # no chance to finish the file
    proc.popen.wait(20)
    with pytest.raises(BagError, match='truncated MCAP .* no footer'):
        read_run(out)
    try:  # what the complete chunks hold, if any: never a traceback
        partial = read_run(out, allow_truncated=True)
        assert partial.truncated
    except BagError as err:
        assert 'no messages on joint_states' in str(err)
