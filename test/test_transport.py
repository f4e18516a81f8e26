"""Transports over real libraries: pyserial (loop://, pty bridge) and python-can (virtual,
slcan on a pty bridge, udp_multicast in a private network namespace); the pty bridge itself."""
import json
import os
import shutil
import subprocess
import sys
import time
import tty
import uuid

import pytest
from can.interfaces.slcan import slcanBus

from repo_paths import REPO as REPO_ROOT
from rotpend_ros.core.link.ptybridge import PtyBridge
from rotpend_ros.core.link.transport import (
    BulkReadSlcanBus, CanTransport, check_can_interface, SerialTransport, TransportError)
from rotpend_ros.core.wire import (
    Command, encode_serial, Feedback, Heartbeat, SetpointMode, Status, WireConfig)
from rotpend_ros.testing.processes import wait_for
from rotpend_ros.tools.wire_echo import echo_process, link_args, ping

#: every test here moves bytes over a real (or virtual) link
pytestmark = [pytest.mark.usefixtures('no_leaks'), pytest.mark.timeout(60)]

WIRE3 = WireConfig(3, 32)
SAMPLES = [Feedback(7, (1, 2**32 - 1, 12345), Status.ENABLED, -250, 99),
           Command(8, True, -1200), Command(9, False, 32767, SetpointMode.DUTY_Q15),
           Heartbeat(10)]
SLCAN = {'interface': 'slcan', 'bitrate': 500000, 'sleep_after_open': 0}
REPO = str(REPO_ROOT)


def receive(transport, count, timeout_s=2.0):
    """Poll until ``count`` messages arrived (or a poll times out)."""
    got = []
    while len(got) < count:
        msgs = transport.poll(timeout_s)
        if not msgs:
            break
        got += msgs
    return got


def can_seq(msgs):
    return [type(m)(**{**m.__dict__, 'seq': m.seq & 0xFF}) for m in msgs]


# --- serial ------------------------------------------------------------------------------------

@pytest.mark.hil
def test_serial_loop_url_round_trip():
    with SerialTransport('loop://', wire=WIRE3) as port:
        for msg in SAMPLES:
            port.send(msg)
        assert receive(port, len(SAMPLES)) == SAMPLES
        assert port.poll(0.01) == []
        assert port.counters()['messages_sent'] == port.counters()['messages_received'] == 4


@pytest.mark.hil
def test_serial_over_pty_bridge_both_ways_and_bursts():
    with PtyBridge() as bridge, SerialTransport(bridge.paths[0], wire=WIRE3) as host, \
            SerialTransport(bridge.paths[1], wire=WIRE3) as device:
        for msg in SAMPLES:
            host.send(msg)
        assert receive(device, 4) == SAMPLES
        burst = [Feedback(s, (s, s + 1, s + 2), timestamp_us=s * 1000) for s in range(500)]
        for msg in burst:
            device.send(msg)
        assert receive(host, len(burst)) == burst
        assert host.decode_stats.errors == device.decode_stats.errors == 0


@pytest.mark.hil
def test_serial_resynchronises_after_line_garbage():
    with PtyBridge() as bridge, SerialTransport(bridge.paths[0]) as host, \
            SerialTransport(bridge.paths[1]) as device:
        bridge.inject(0, b'\x00\xa5\x5a\x01garbage' + encode_serial(Heartbeat(1))[:-1])
        device.send(Feedback(5, (1, 2)))
        assert receive(host, 1) == [Feedback(5, (1, 2))]
        assert host.decode_stats.bytes_discarded > 0 and host.decode_stats.errors > 0


@pytest.mark.hil
def test_serial_disconnect_raises_transport_error_then_reconnects():
    with PtyBridge() as bridge, SerialTransport(bridge.paths[0]) as host:
        device = SerialTransport(bridge.paths[1])
        device.send(Heartbeat(1))
        assert receive(host, 1) == [Heartbeat(1)]
        bridge.disconnect(0)
        with pytest.raises(TransportError, match='read'):
            host.poll(1.0)
        with pytest.raises(TransportError, match='write'):
            host.send(Heartbeat(2))
        host.close()
        with pytest.raises(TransportError, match='cannot open'):
            SerialTransport(bridge.paths[0])  # unplugged: the device path is gone
        bridge.reconnect(0)
        with SerialTransport(bridge.paths[0]) as again:
            device.send(Heartbeat(3))
            assert receive(again, 1) == [Heartbeat(3)]
        device.close()
        with pytest.raises(TransportError, match='closed'):
            device.send(Heartbeat(4))


@pytest.mark.hil
def test_serial_paused_link_drops_bytes_then_recovers():
    with PtyBridge() as bridge, SerialTransport(bridge.paths[0]) as host, \
            SerialTransport(bridge.paths[1]) as device:
        bridge.pause()
        device.send(Heartbeat(1))
        assert host.poll(0.2) == []
        bridge.resume()
        device.send(Heartbeat(2))
        assert receive(host, 1) == [Heartbeat(2)]
        assert bridge.bytes_dropped == len(encode_serial(Heartbeat(1)))


class _StalledOs:
    """The ``os`` the serial transport sees, its writes preceded by a stall of the writing
    thread (a loaded host descheduling it) of ``stall_s``."""

    def __init__(self, stall_s):
        self.stall_s = stall_s

    def __getattr__(self, name):
        return getattr(os, name)

    def write(self, fd, data):
        time.sleep(self.stall_s)
        return os.write(fd, data)


@pytest.mark.hil
def test_serial_write_survives_a_stall_of_the_writing_thread_longer_than_its_timeout(
        monkeypatch):
    """A stall of the writer is not a full port: pyserial's own write raised 'Write timeout'
    after a write that took every byte whenever the thread had stalled past the timeout."""
    from rotpend_ros.core.link import transport
    with PtyBridge() as bridge, SerialTransport(bridge.paths[0]) as host, \
            SerialTransport(bridge.paths[1], write_timeout_s=0.02) as device:
        monkeypatch.setattr(transport, 'os', _StalledOs(0.1))
        device.send(Feedback(5, (1, 2)))
        device.send(Heartbeat(6))
        monkeypatch.undo()
        assert receive(host, 2) == [Feedback(5, (1, 2)), Heartbeat(6)]


@pytest.mark.hil
def test_serial_write_times_out_on_a_port_nobody_drains():
    """A genuinely full output buffer still fails the send, within a bounded number of frames."""
    master, slave = os.openpty()
    tty.setraw(master)
    try:
        with SerialTransport(os.ttyname(slave), write_timeout_s=0.02) as port:
            with pytest.raises(TransportError, match='Write timeout'):
                for i in range(100_000):  # about 1.5 MB: far beyond any pty buffer
                    port.send(Feedback(i, (i, i)))
            assert 0 < port.messages_sent < 100_000
    finally:
        os.close(master)
        os.close(slave)


@pytest.mark.hil
def test_serial_open_missing_port_is_transport_error(tmp_path):
    with pytest.raises(TransportError, match='nonexistent'):
        SerialTransport(str(tmp_path / 'nonexistent'))


# --- the bridge --------------------------------------------------------------------------------

@pytest.mark.hil
def test_bridge_removes_links_and_survives_a_stalled_reader():
    bridge = PtyBridge(buffer_limit=1000).start()
    link_dir = os.path.dirname(bridge.paths[0])
    try:
        assert os.path.realpath(bridge.paths[1]) == bridge.device(1)
        frame = len(encode_serial(Feedback(0, (0, 0))))
        with SerialTransport(bridge.paths[0]) as writer:
            for i in range(2000):  # 30 kB nobody reads: side 1's pty fills, the bridge drops
                writer.send(Feedback(i, (i, i)))
            assert wait_for(lambda: bridge.bytes_forwarded[1] + bridge.bytes_dropped
                            + bridge.backlog(1) == 2000 * frame)
            assert bridge.backlog(1) <= 1000 and bridge.bytes_dropped > 10_000
            with SerialTransport(bridge.paths[1]) as late_reader:  # opening flushes the pty
                assert wait_for(lambda: bridge.backlog(1) == 0)
                writer.send(Heartbeat(77))
                got = receive(late_reader, 1000 // frame + 2, timeout_s=0.5)
        # What reaches the late reader is at most the bridge's own backlog, then the new frame.
        assert got[-1] == Heartbeat(77) and len(got) - 1 <= 1000 // frame + 1
    finally:
        bridge.close()
    bridge.close()  # idempotent
    assert not os.path.exists(link_dir)


# --- CAN ----------------------------------------------------------------------------------------

@pytest.mark.hil
def test_can_virtual_bus_round_trip():
    channel = f'rotpend-{uuid.uuid4().hex}'
    with CanTransport('virtual', channel, wire=WIRE3) as host, \
            CanTransport('virtual', channel, wire=WIRE3) as device:
        for msg in SAMPLES:
            host.send(msg)
        assert receive(device, 4) == can_seq(SAMPLES)
        device.send(SAMPLES[0])
        assert receive(host, 1) == can_seq(SAMPLES[:1])
        assert host.poll(0.01) == []
        assert device.decode_stats.frames_in == 4 + 3  # the Feedback is 4 frames


@pytest.mark.hil
def test_can_unknown_interface_is_named():
    with pytest.raises(ValueError, match="'nosuchcan'.*slcan.*virtual"):
        CanTransport('nosuchcan', 'can0')
    check_can_interface('socketcan')  # known even where the kernel lacks it


@pytest.mark.hil
def test_can_open_failure_is_transport_error(tmp_path):
    with pytest.raises(TransportError, match='slcan'):
        CanTransport(channel=str(tmp_path / 'missing'), **SLCAN)


@pytest.mark.hil
def test_can_slcan_over_pty_bridge():
    with PtyBridge() as bridge, \
            CanTransport(channel=bridge.paths[0], wire=WIRE3, **SLCAN) as host, \
            CanTransport(channel=bridge.paths[1], wire=WIRE3, **SLCAN) as device:
        for msg in SAMPLES:
            host.send(msg)
        assert receive(device, 4) == can_seq(SAMPLES)
        burst = [Feedback(s % 65536, (s, s, s), current_ma=s) for s in range(300)]
        for msg in burst:
            device.send(msg)
        assert receive(host, len(burst)) == can_seq(burst)
        # Each bus's set-up lines (C, S6, empty, O) reached its peer and were ignored.
        assert host.rx_errors == device.rx_errors == 0
        assert host.decode_stats.errors == device.decode_stats.errors == 0


#: lines as an adapter sends them: frames of every length, extended, remote, an error (BEL), an
#: empty acknowledgement (CR)
SLCAN_STREAM = (b't1230\rt4568DEADBEEF01020304\rT1234567F2A0B1\r\a\rr7FF0\r'
                b't00A3010203\rT1FFFFFFF0\r' * 3)


def _read_stream(bus_class, chunks):
    """The frames a bus of ``bus_class`` reads from ``chunks`` written one by one to a pty."""
    master, slave = os.openpty()
    tty.setraw(slave)
    try:
        bus = bus_class(channel=os.ttyname(slave), sleep_after_open=0)
        try:
            frames = []
            for chunk in chunks:
                os.write(master, chunk)
                # wait where a line may have ended; otherwise only look (a partial line)
                wait = 0.05 if b'\r' in chunk or b'\a' in chunk else 0.0
                while (msg := bus.recv(timeout=wait)) is not None:
                    frames.append((msg.arbitration_id, msg.is_extended_id, msg.is_remote_frame,
                                   bytes(msg.data)))
            return frames
        finally:
            bus.shutdown()
    finally:
        os.close(master)
        os.close(slave)


@pytest.mark.hil
@pytest.mark.parametrize('split', ['whole', 'bytewise', 'mid-line'])
def test_bulk_read_slcan_bus_reads_what_python_can_reads(split):
    stream = SLCAN_STREAM
    chunks = {'whole': [stream], 'bytewise': [stream[i:i + 1] for i in range(len(stream))],
              'mid-line': [stream[:7], stream[7:30], stream[30:]]}[split]
    expected = _read_stream(slcanBus, chunks)
    assert len(expected) == 18  # six frames (the BEL and CR lines are no frames), three times
    assert _read_stream(BulkReadSlcanBus, chunks) == expected


@pytest.mark.hil
def test_bulk_read_slcan_bus_waits_for_a_whole_line():
    master, slave = os.openpty()
    tty.setraw(slave)
    bus = BulkReadSlcanBus(channel=os.ttyname(slave), sleep_after_open=0)
    try:
        os.write(master, b't1232AB')
        assert bus.recv(timeout=0.05) is None  # half a line: nothing yet, and nothing lost
        os.write(master, b'CD\rt124')
        msg = bus.recv(timeout=0.5)
        assert (msg.arbitration_id, bytes(msg.data)) == (0x123, b'\xab\xcd')
        os.write(master, b'0\r')
        assert bus.recv(timeout=0.5).arbitration_id == 0x124
        os.write(master, b't1250\r')
        time.sleep(0.05)  # on the line: a zero timeout takes it (the driver's drain does this)
        assert bus.recv(timeout=0).arbitration_id == 0x125
        assert bus.recv(timeout=0) is None
    finally:
        bus.shutdown()
        os.close(master)
        os.close(slave)


@pytest.mark.hil
def test_can_slcan_survives_garbage_lines():
    with PtyBridge() as bridge, CanTransport(channel=bridge.paths[0], **SLCAN) as host, \
            CanTransport(channel=bridge.paths[1], **SLCAN) as device:
        bridge.inject(0, b'tXYZ1\r')  # malformed frame line: python-can raises ValueError
        device.send(Heartbeat(1))
        assert receive(host, 1) == [Heartbeat(1)]
        bridge.inject(0, b'\xff\xfe\r')  # not ASCII: python-can's line buffer would stay stuck
        assert host.poll(0.2) == []
        device.send(Heartbeat(2))
        assert receive(host, 1) == [Heartbeat(2)]
        assert host.rx_errors == 2


@pytest.mark.hil
def test_can_slcan_disconnect_raises_transport_error():
    with PtyBridge() as bridge, CanTransport(channel=bridge.paths[1], **SLCAN) as device:
        host = CanTransport(channel=bridge.paths[0], **SLCAN)
        bridge.disconnect(0)
        with pytest.raises(TransportError, match='receive'):
            host.poll(1.0)
        with pytest.raises(TransportError, match='send'):
            host.send(Heartbeat(1))
        host.close()  # quiet although the port is gone
        device.send(Heartbeat(2))  # the peer's bytes are dropped by the unplugged bridge
        assert wait_for(lambda: bridge.bytes_dropped > 0)


def _unshare_works() -> tuple[bool, str]:
    if shutil.which('unshare') is None or shutil.which('ip') is None:
        return False, 'unshare or ip not installed'
    probe = subprocess.run(['unshare', '-n', 'true'], capture_output=True, text=True)
    return probe.returncode == 0, probe.stderr.strip()


@pytest.mark.netns
def test_can_udp_multicast_across_processes_in_private_netns(tmp_path):
    ok, why = _unshare_works()
    if not ok:
        pytest.skip(f'cannot create a network namespace here: {why}')
    py = sys.executable
    link = ('--can-interface udp_multicast --can-channel 239.74.163.2 '
            '--can-option port=43113 --channels 3 --counter-bits 24')
    echo_out, ping_out = tmp_path / 'echo.json', tmp_path / 'ping.json'
    script = ('ip link set lo up; ip link set lo multicast on; ip route add 224.0.0.0/4 dev lo; '
              f'{py} -m rotpend_ros.tools.wire_echo echo --count 50 --timeout 5 {link} '
              f'> {echo_out} & '
              f'{py} -m rotpend_ros.tools.wire_echo ping --count 50 {link} > {ping_out}; wait')
    done = subprocess.run(['unshare', '-n', 'sh', '-c', script], capture_output=True, text=True,
                          cwd=REPO, timeout=50, env={**os.environ, 'PYTHONPATH': REPO})
    assert done.returncode == 0, done.stderr
    ping, echo = json.loads(ping_out.read_text()), json.loads(echo_out.read_text())
    assert ping['count'] == 50 and ping['lost'] == 0
    assert echo['answered'] == 50 and echo['decode_errors'] == 0


# --- across processes over a pty bridge ----------------------------------------------------------

@pytest.mark.hil
@pytest.mark.parametrize('kind', ['serial', 'slcan'])
def test_echo_device_in_another_process(kind):
    with PtyBridge() as bridge:
        if kind == 'serial':
            host = SerialTransport(bridge.paths[0])
        else:
            host = CanTransport(channel=bridge.paths[0], **SLCAN)
        with host, echo_process(link_args(kind, bridge.paths[1]), count=100) as device:
            times = ping(host, 100, 2.0)
            out, _ = device.communicate(timeout=10)
    assert None not in times
    assert json.loads(out)['answered'] == 100


@pytest.mark.hil
def test_bench_wire_prints_figures_and_a_json_line(capsys):
    from rotpend_ros.benchmarks import bench_wire
    assert bench_wire.main(['--frames', '300', '--pings', '20']) == 0
    lines = capsys.readouterr().out.splitlines()
    figures = json.loads(lines[-1])
    assert figures['serial_decode_3ch32_garbage']['decoded'] == 300
    assert figures['can_decode_3ch32']['decoded'] == 300
    assert figures['rtt_serial']['lost'] == figures['rtt_slcan']['lost'] == 0
    assert any(line.startswith('rtt_slcan') and 'p50' in line for line in lines)


@pytest.mark.hil
def test_bench_wire_reports_a_failed_link_and_measures_the_other(capsys, monkeypatch):
    from rotpend_ros.benchmarks import bench_wire
    measured = bench_wire.bench_round_trip

    def serial_fails(kind, count):
        if kind == 'serial':
            raise TransportError("serial write to '/tmp/x' failed: Write timeout")
        return measured(kind, count)

    monkeypatch.setattr(bench_wire, 'bench_round_trip', serial_fails)
    assert bench_wire.main(['--frames', '100', '--pings', '20']) == 0
    lines = capsys.readouterr().out.splitlines()
    figures = json.loads(lines[-1])
    assert 'Write timeout' in figures['rtt_serial']['error']
    assert any(line.startswith('rtt_serial: not measured: serial write') for line in lines)
    assert figures['rtt_slcan']['lost'] == 0


@pytest.mark.process
def test_core_modules_never_import_rclpy():
    code = ('import sys; import rotpend_ros.core.wire, rotpend_ros.core.measure.encoder, '
            'rotpend_ros.core.link.transport, rotpend_ros.core.link.ptybridge; '
            "sys.exit('rclpy' in sys.modules)")
    assert subprocess.run([sys.executable, '-c', code], cwd=REPO,
                          env={**os.environ, 'PYTHONPATH': REPO}).returncode == 0
