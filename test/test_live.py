"""live_node beside simulator_node + controller_node, watched by Foxglove WebSocket viewers
(rotpend_ros/testing/foxglove_client.py): the rate, a swing-up's modes, the transforms, the
URDF; two viewers, one that drops its connection, one that never reads."""
import re
import time

import numpy as np
import pytest
from scipy.spatial.transform import Rotation

from rotpend_ros.core.config import RigConfig, urdf_for
from rotpend_ros.core.messages.msgdef import header_stamp_ns
from rotpend_ros.core.model.kinematics import urdf_joints
from rotpend_ros.testing.foxglove_client import FoxgloveViewer
from rotpend_ros.testing.observer import Recorder
from rotpend_ros.testing.processes import (NodeProcess, executable, installed_config, ros_env,
                                           wait_for)

pytestmark = pytest.mark.timeout(90)

CONTRACT = ['/joint_states', '/motor_command', '/controller/mode', '/diagnostics']
ALL = CONTRACT + ['/tf', '/robot_description']
RATE_HZ = 500.0


def rss_kib(pid):
    """Resident set size of a process, KiB (/proc)."""
    for line in open(f'/proc/{pid}/status'):
        if line.startswith('VmRSS:'):
            return int(line.split()[1])
    raise AssertionError(f'no VmRSS for {pid}')


def expected_rotation(joint, value):
    """The child frame's rotation from the URDF's origin rpy and axis (scipy, not the node's
    own quaternion code)."""
    rot = Rotation.from_euler('xyz', joint.rpy)
    if joint.joint_type != 'fixed':
        rot = rot * Rotation.from_rotvec(np.asarray(joint.axis) * value)
    return rot


def start(installed, domain, tmp_path, name, *params):
    args = ['--ros-args', '--params-file', str(installed_config(installed, 'furuta'))]
    for p in params:
        args += ['-p', p]
    return NodeProcess([str(executable(installed, name))] + args, ros_env(installed, domain),
                       tmp_path / f'{name}.log')


@pytest.mark.dds
def test_live_serves_the_running_rig_to_foxglove_viewers(installed, ros_domain, tmp_path):
    """Rate within 1 % (stamps over a window), idle -> swing_up -> balance, /tf matching
    joint_states, the URDF; two viewers; an aborted one; a stuck one (RSS bounded)."""
    procs = [start(installed, ros_domain, tmp_path, 'simulator_node',
                   f'timing.sample_rate_hz:={RATE_HZ}'),
             start(installed, ros_domain, tmp_path, 'controller_node',
                   'controller.autostart:=false'),
             start(installed, ros_domain, tmp_path, 'live', 'live.port:=0')]
    live = procs[2]
    viewers = []
    # The rig's own samples are those an rclpy subscriber with a deep queue sees (the
    # simulator skips samples itself after a stall: the viewers cannot get those); it arms
    # the rig too, as make demo does.
    rig = Recorder(depth=1000, executor='events')
    try:
        line = wait_for(lambda: re.search(r'Foxglove WebSocket on (ws://[\d.]+:\d+)',
                                          live.output()), 30.0)
        assert line, live.output()
        url = line.group(1)
        # Three viewers at once: the slow topics (which a viewer lagging behind 500 Hz could
        # lose from its queue), the samples and transforms, and the samples alone.
        slow = FoxgloveViewer(url)
        a, b = FoxgloveViewer(url), FoxgloveViewer(url)
        viewers += [slow, a, b]
        assert a.subprotocol in ('foxglove.websocket.v1', 'foxglove.sdk.v1')
        slow.subscribe(['/controller/mode', '/diagnostics', '/robot_description'])
        a.subscribe(['/joint_states', '/tf', '/motor_command'])
        b.subscribe(['/joint_states'])

        # The URDF arrives on subscription: the rig's, as urdf_for generates it.
        slow.wait_for(lambda v: v.received('/robot_description'), 10.0, 'the URDF')
        urdf = slow.decode('/robot_description',
                           slow.received('/robot_description')[0].payload).data
        cfg = RigConfig.from_file(installed_config(installed, 'furuta'))
        assert urdf == urdf_for(cfg)

        # Swing-up: the controller is enabled as make demo does; the viewer sees every mode.
        try:
            rig.wait_for(lambda r: len(r.data.command) > 10, 30.0, 'commands flowing')
            # live has the controller's latched mode: the swing-up starts after that
            slow.wait_for(lambda v: v.received('/controller/mode'), 20.0, 'the mode')
            rig.reset_simulator()
            rig.enable_controller(True)
            a.wait_for(lambda v: len(v.received('/joint_states')) > 100, 10.0,
                       'joint_states')
            rig.wait_flowing(1, 10.0)
            n0 = {v: len(v.received('/joint_states')) for v in (a, b)}
            a.wait_for(lambda v: len(v.received('/joint_states')) > n0[a] + 1000, 10.0,
                       '1000 samples')
            last = max(header_stamp_ns(m.payload) for m in a.received('/joint_states'))
            assert wait_for(lambda: rig.data.state_t[-1] >= last * 1e-9 - 1e-6, 10.0), \
                'the observer has the window\'s last samples too'
            with rig.lock:
                published = np.unique(rig.data.state_t)
        finally:
            rig.close()
            rig = None
        # The rate over that window from the samples' own stamps, for both viewers.
        for v in (a, b):
            got = np.unique([header_stamp_ns(m.payload)
                             for m in v.received('/joint_states')[n0[v]:]]) * 1e-9
            lo, hi = max(got[0], published[0]) - 1e-6, min(got[-1], published[-1]) + 1e-6
            got, sent = (x[(x >= lo) & (x <= hi)] for x in (got, published))
            span = got[-1] - got[0]
            rate, rig_rate = (len(got) - 1) / span, (len(sent) - 1) / span
            assert span > 1.5, span
            print(f'viewer rate {rate:.2f} Hz, the rig {rig_rate:.2f} Hz, over {span:.2f} s')
            assert abs(rate / rig_rate - 1.0) < 0.01, (rate, rig_rate)
            assert rig_rate > 0.9 * RATE_HZ, rig_rate  # the window is a running rig's
        slow.wait_for(lambda v: 'balance' in [v.decode('/controller/mode', m.payload).data
                                              for m in v.received('/controller/mode')],
                      20.0, 'balance')
        modes = [slow.decode('/controller/mode', m.payload).data
                 for m in slow.received('/controller/mode')]
        changes = [m for k, m in enumerate(modes) if k == 0 or m != modes[k - 1]]
        assert changes[-3:] == ['idle', 'swing_up', 'balance'], modes
        assert a.received('/motor_command')

        # /tf: one transform per URDF joint at a sample's stamp, as that sample's angles say.
        tfs = a.received('/tf')
        assert len(tfs) > 50
        wanted = {m.log_time for m in tfs}
        states = {header_stamp_ns(m.payload): a.decode('/joint_states', m.payload)
                  for m in a.received('/joint_states') if m.log_time in wanted}
        joints = {j.child: j for j in urdf_joints(urdf)}
        tfs = a.received('/tf')
        assert len(tfs) > 50
        matched = 0
        for m in tfs:
            msg = a.decode('/tf', m.payload)
            stamp = msg.transforms[0].timestamp.seconds * 10**9 + msg.transforms[0].timestamp.nanos
            state = states.get(stamp)
            if state is None:
                continue
            matched += 1
            position = dict(zip(state.name, state.position))
            assert [(t.parent_frame_id, t.child_frame_id) for t in msg.transforms] == [
                ('base_link', 'arm_link'), ('arm_link', 'pendulum_link')]
            for t in msg.transforms:
                joint = joints[t.child_frame_id]
                got = Rotation.from_quat([t.rotation.x, t.rotation.y, t.rotation.z,
                                          t.rotation.w])
                want = expected_rotation(joint, position[joint.name])
                assert (got.inv() * want).magnitude() < 1e-9
                assert np.allclose([t.translation.x, t.translation.y, t.translation.z],
                                   joint.xyz, atol=1e-12)
        assert matched > 0.9 * len(tfs)

        # A viewer that drops its TCP connection: live carries on for the others.
        c = FoxgloveViewer(url)
        c.subscribe(ALL)
        c.wait_for(lambda v: len(v.received('/joint_states')) > 50, 10.0, 'viewer c')
        c.abort()

        # A viewer that never reads, while another re-subscribes to the URDF: every copy is
        # queued for the stuck one too, and its queue stays at live.client_backlog (1024)
        # messages (the re-subscribing viewer's too). 4000 copies (12 MB) fill both queues;
        # after two rounds, another must cost nothing.
        stuck = FoxgloveViewer(url, read=False)
        viewers.append(stuck)
        stuck.subscribe(ALL)
        flood = FoxgloveViewer(url, keep=[])
        viewers.append(flood)

        def copies_of_the_urdf(count):
            for k in range(count):
                flood.unsubscribe(flood.subscribe(['/robot_description']))
                if k % 20 == 0:
                    time.sleep(0.001)
            n = len(a.received('/joint_states'))  # and live still serves the others
            a.wait_for(lambda v: len(v.received('/joint_states')) > n + 250, 10.0,
                       'samples beside the stuck viewer')
            return rss_kib(live.popen.pid)
        rss = [rss_kib(live.popen.pid)] + [copies_of_the_urdf(4000) for _ in range(3)]
        assert live.running, live.output()
        assert rss[3] - rss[2] < 6 * 1024 and rss[3] - rss[0] < 24 * 1024, \
            f'live RSS {rss} KiB with a viewer that never reads'
        own = [s for m in slow.received('/diagnostics')
               for s in slow.decode('/diagnostics', m.payload).status if s.name == '/live_node']
        assert own, 'live_node publishes its diagnostics (and serves them)'
        values = {kv.key: kv.value for kv in own[-1].values}
        assert int(values['joint_states_received']) > 2000 and int(values['viewers']) >= 3
        print(f'live RSS with a stuck viewer: {rss} KiB; its diagnostics {values}')
    finally:
        if rig is not None:
            rig.close()
        for v in viewers:
            v.close()
        codes = [p.stop() for p in reversed(procs)]
    assert codes[0] == 0, live.output()


@pytest.mark.process
def test_live_refuses_an_unknown_key_and_a_bad_host(installed, ros_domain, tmp_path):
    """Like every node: exit 1 naming the key."""
    for param, key in (('live.bogus:=1', 'live.bogus'), ('live.host:=localhost', 'live.host')):
        proc = start(installed, ros_domain, tmp_path, 'live', param)
        code = proc.stop(timeout=30.0) if wait_for(lambda: not proc.running, 30.0) else -1
        assert code == 1 and key in proc.output(), proc.output()
