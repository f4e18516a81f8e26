"""The gymnasium environment over the topics, against simulator_node as a process over DDS:
in lockstep an episode is the core environment's sample for sample, and the package's own
controller swings the Furuta up through it; in real time it keeps pace with the samples."""
import json

import numpy as np
import pytest

from rotpend_ros.envs import RotaryPendulumEnv
from rotpend_ros.envs.topic import TopicPendulumEnv
from rotpend_ros.tools import gym_example
from rotpend_ros.testing.processes import NodeProcess, executable, installed_config, ros_env

pytestmark = pytest.mark.timeout(180)  # simulator or HIL processes

# Lockstep with a timeout far above any scheduling stall (as test_nodes_dds).
LOCKSTEP = ('simulator.lockstep:=true', 'simulator.lockstep_timeout:=5.0')


@pytest.fixture
def simulator(installed, ros_domain, tmp_path, request):
    params = getattr(request, 'param', LOCKSTEP)
    args = ['--ros-args', '--params-file', str(installed_config(installed, 'furuta'))]
    for p in params:
        args += ['-p', p]
    proc = NodeProcess([str(executable(installed, 'simulator_node'))] + args,
                       ros_env(installed, ros_domain), tmp_path / 'simulator_node.log')
    yield proc
    assert proc.stop() == 0, proc.output()


@pytest.mark.dds
def test_lockstep_episode_is_the_core_simulation_sample_for_sample(simulator):
    env = TopicPendulumEnv('furuta', lockstep=True, timeout=20.0)
    core = RotaryPendulumEnv('furuta', init_noise=0.0)
    try:
        rng = np.random.default_rng(0)
        actions = rng.uniform(-10.0, 10.0, (150, 1))
        for episode in range(2):  # the second after a reset over the service
            obs, info = env.reset()
            want, _ = core.reset(seed=episode)
            want, *_ = core.step(np.zeros(1))  # reset in lockstep: one sample at 0 V
            assert np.array_equal(obs, want)
            for action in actions:
                obs, reward, terminated, truncated, info = env.step(action)
                want, want_reward, *_ = core.step(action)
                assert np.array_equal(obs, want)
                assert not info['timed_out']
            assert np.isfinite(reward)
    finally:
        env.close()


@pytest.mark.dds
def test_package_controller_swings_up_over_the_topics(simulator, capsys):
    """tools/gym_example with --via topics: ControllerPolicy through the DDS path."""
    code = gym_example.main(['--via', 'topics', '--lockstep', '--task', 'swing_up',
                             '--episodes', '1', '--seconds', '4.5', '--hold', '2.0'])
    lines = [json.loads(line) for line in capsys.readouterr().out.splitlines()]
    episode, total = lines
    assert code == 0, episode
    assert episode['is_success'] and episode['final_mode'] == 'balance'
    assert not episode['terminated'] and episode['summary']['time_to_settle_s'] < 3.0
    assert total['via'] == 'topics' and total['success_rate'] == 1.0


@pytest.mark.dds
@pytest.mark.parametrize('simulator', [()], indirect=True)
def test_real_time_steps_follow_the_samples(simulator):
    env = TopicPendulumEnv('furuta', lockstep=False, timeout=20.0)
    try:
        env.reset()
        times = []
        for _ in range(250):
            _, _, _, truncated, info = env.step(np.zeros(1))
            assert not info['timed_out']
            times.append(info['t'])
        # Every step saw a sample newer than its command (how many samples a step spans
        # depends on the machine's load: not asserted).
        assert np.all(np.diff(times) > 0.0)
    finally:
        env.close()


@pytest.mark.process
def test_missing_simulator_is_reported(ros_domain):
    env = TopicPendulumEnv('furuta', timeout=0.5)
    try:
        with pytest.raises(TimeoutError, match='motor_command'):
            env.reset()
    finally:
        env.close()
    with pytest.raises(ValueError, match='randomise'):
        TopicPendulumEnv('furuta', randomise=0.1)


@pytest.mark.hil
def test_the_same_environment_drives_the_hardware_path(ros_domain, tmp_path):
    """device_emulator + driver_node over a serial pty, no controller: the environment (no
    reset service) arms the driver, and its commands reach the device and move the arm."""
    from std_srvs.srv import SetBool, Trigger

    from hil_rate import HIL_CFG, HIL_PARAMS, RELAXED_TIMEOUTS
    from rotpend_ros.testing.emulated_rig import EmulatedRig, EmulatedRigSetup

    # Generous driver timeouts: this test is about the path, not the watchdog's timing.
    setup = EmulatedRigSetup(via='serial', controller=False,
                             params={**RELAXED_TIMEOUTS, **HIL_PARAMS})
    rig = EmulatedRig(setup, tmp_path, ros_domain).start()
    env = TopicPendulumEnv(HIL_CFG, task='swing_up', reset_service=None, timeout=60.0)
    try:
        obs, info = env.reset()
        assert np.cos(np.arctan2(obs[1], obs[3])) < -0.99  # calibrated: hanging is pi
        node, executor = env.node, env.executor

        def call(service, kind, request):
            client = node.create_client(kind, service)
            assert client.wait_for_service(timeout_sec=30.0), service
            future = client.call_async(request)
            executor.spin_until_future_complete(future, timeout_sec=30.0)
            assert future.done()
            return future.result()
        call('driver_node/clear_fault', Trigger, Trigger.Request())
        # The driver arms only for a live commander: the environment's 0 V step just before.
        for _ in range(5):
            env.step(np.array([0.0]))
            answer = call('driver_node/enable', SetBool, SetBool.Request(data=True))
            if answer.success:
                break
        assert answer.success, answer.message  # armed
        env.timeout = 5.0
        # 2 V until the arm turns at 0.5 rad/s (about 0.1 s), at most 0.6 s of samples: held
        # longer, a loaded host's late samples let the arm run to its hard limit.
        for _ in range(int(0.6 / HIL_CFG.dt)):
            obs, _, terminated, truncated, info = env.step(np.array([2.0]))
            assert not info['timed_out'] and not terminated, info
            if info['state'][2] > 0.5:
                break
        assert info['state'][2] > 0.5, info['state']  # the arm turns the positive way
        driven = [c for c in rig.commands() if c.enable and c.setpoint > 0]
        assert driven, 'no positive set-point reached the device'
    finally:
        env.close()
        codes = rig.close()
    assert codes == {'driver': 0, 'emulator': 0}, codes
