"""The one observer (rotpend_ros/testing/observer.Recorder) against an in-test publisher node
(its own Context, no process): several rigs' namespaces kept apart, a deep queue that keeps a
burst, the diagnostics history, and a service call answered under the EventsExecutor."""
import time

import pytest

pytestmark = [pytest.mark.dds, pytest.mark.timeout(90)]


class Rigs:
    """Publishes joint_states and motor_command in /rig0 and /rig1, the diagnostics, and
    serves /rig0/reset."""

    def __init__(self):
        import rclpy
        from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus, KeyValue
        from rclpy.executors import SingleThreadedExecutor
        from rclpy.node import Node
        from sensor_msgs.msg import JointState
        from std_msgs.msg import Float64
        from std_srvs.srv import Trigger

        from rotpend_ros.ros.contract import SENSOR_QOS, STATE_PUB_QOS
        self.rclpy, self.JointState, self.Float64 = rclpy, JointState, Float64
        self.Diag, self.Status, self.KeyValue = DiagnosticArray, DiagnosticStatus, KeyValue
        self.context = rclpy.Context()
        rclpy.init(context=self.context)
        self.node = Node('observer_test_rigs', context=self.context)
        self.states = {ns: self.node.create_publisher(JointState, f'{ns}/joint_states',
                                                      STATE_PUB_QOS) for ns in RIGS}
        self.commands = {ns: self.node.create_publisher(Float64, f'{ns}/motor_command',
                                                        SENSOR_QOS) for ns in RIGS}
        self.diag = self.node.create_publisher(DiagnosticArray, '/diagnostics', 10)
        self.resets = 0

        def reset(request, response):
            self.resets += 1
            response.success = True
            return response
        self.node.create_service(Trigger, '/rig0/reset', reset)
        self.executor = SingleThreadedExecutor(context=self.context)
        self.executor.add_node(self.node)

    def matched(self):
        pubs = [*self.states.values(), *self.commands.values(), self.diag]
        return all(p.get_subscription_count() > 0 for p in pubs)

    def sample(self, ns, i, pendulum):
        msg = self.JointState(name=['arm', 'pendulum'], position=[0.0, pendulum],
                              velocity=[0.0, 0.0], effort=[0.0, 0.0])
        msg.header.stamp.sec, msg.header.stamp.nanosec = 10 + i // 1000, (i % 1000) * 1_000_000
        self.states[ns].publish(msg)
        self.commands[ns].publish(self.Float64(data=0.01 * i))

    def status(self, name, samples):
        self.diag.publish(self.Diag(status=[self.Status(
            name=name, values=[self.KeyValue(key='samples', value=str(samples))])]))

    def close(self):
        self.executor.shutdown(timeout_sec=1.0)
        self.node.destroy_node()
        self.rclpy.try_shutdown(context=self.context)


RIGS = ('/rig0', '/rig1')


def test_one_observer_keeps_two_rigs_apart_with_a_deep_queue_and_the_diagnostics_history(
        ros_domain):
    from rotpend_ros.testing.observer import Recorder
    rigs = Rigs()
    rec = Recorder(RIGS, domain_id=ros_domain, depth=1000, executor='events',
                   diagnostics_history=True)
    shallow = Recorder(RIGS, domain_id=ros_domain)  # the loop's own QoS: depth 1
    try:
        deadline = time.monotonic() + 30.0
        while not rigs.matched() or any(p.get_subscription_count() < 2
                                        for p in rigs.states.values()):
            assert time.monotonic() < deadline, 'the observers never matched the publishers'
            time.sleep(0.05)
        # matched both ways: a writer that knows the reader before the reader knows it
        # sends samples the reader drops
        while not all(d.state_t and d.command_rx for r in (rec, shallow)
                      for d in r.recordings.values()):
            assert time.monotonic() < deadline, 'no sample reached both observers'
            for ns in RIGS:
                rigs.sample(ns, 0, 0.0)
            time.sleep(0.01)
        rec.forget()
        shallow.forget()
        n = 300
        # Both observers busy (their callbacks wait for the lock) while a rig streams at
        # 1 kHz: what reaches an observer waits in its queue.
        with rec.lock, shallow.lock:
            for i in range(n):
                rigs.sample('/rig0', i, 3.0)
                rigs.sample('/rig1', i, -1.0)
                time.sleep(0.001)  # the pacing of a 1 kHz rig, not synchronisation
        for k in range(3):
            rigs.status('/rig0/simulator_node', 100 * k)
        rec.wait_for(lambda r: all(len(d.state_t) >= n and len(d.command_rx) >= n
                                   for d in r.recordings.values()), 20.0, 'every sample')
        shallow.wait_for(lambda r: r.data.state_t, 10.0, 'the depth-1 observer\'s sample')
        with shallow.lock:
            kept = len(shallow.data.state_t)
        assert kept < n // 2, f'a depth-1 queue kept {kept} of {n}: the burst was not queued'
        rec.wait_for(lambda r: len(r.data.diagnostics_history) == 3, 10.0, 'three statuses')
        with rec.lock:
            r0, r1 = rec.recordings['/rig0'], rec.recordings['/rig1']
            assert rec.data is r0, 'the first namespace is the observer\'s own'
            assert len(r0.state_t) == len(r1.state_t) == n
            assert len(r0.command_rx) == len(r1.command_rx) == n
            assert r0.state_t[:2] == [10.0, 10.001] and r0.state_t[-1] == pytest.approx(10.299)
            assert {p[1] for p in r0.position} == {3.0} and {p[1] for p in r1.position} == {-1.0}
            assert r0.names == ['arm', 'pendulum'] and r1.command[-1] == pytest.approx(2.99)
            assert [v['samples'] for _, _, v in r0.diagnostics_history] == ['0', '100', '200']
            assert r0.diagnostics['/rig0/simulator_node'] == {'samples': '200'}
            assert not r1.diagnostics_history, 'the absolute /diagnostics go to the first'
        # a service in the observer's own namespace, its answer delivered by the EventsExecutor
        stop = False
        import threading

        def serve():
            while not stop:
                rigs.executor.spin_once(timeout_sec=0.05)
        server = threading.Thread(target=serve, daemon=True)
        server.start()
        try:
            assert rec.reset_simulator().success and rigs.resets == 1
        finally:
            stop = True
            server.join(5.0)
        rec.forget()
        assert all(not d.state_t for d in rec.recordings.values())
        with pytest.raises(TimeoutError, match='5 samples and commands of /rig0, /rig1'):
            rec.wait_flowing(5, 0.3)
    finally:
        shallow.close()
        rec.close()
        rigs.close()


def test_an_observer_with_no_namespace_or_an_unknown_executor_is_a_clear_error(ros_domain):
    from rotpend_ros.testing.observer import Recorder
    with pytest.raises(ValueError, match='namespaces is empty'):
        Recorder([], domain_id=ros_domain)
    with pytest.raises(ValueError, match="executor 'multi'"):
        Recorder(domain_id=ros_domain, executor='multi')
