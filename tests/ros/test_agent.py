"""agent_node's ROS-free parts (online learner, episode gate, tracker, latency meter, the
reset protocol, the controller registry) and what the node does with them."""

from __future__ import annotations

import json
import math
import subprocess
import sys
import textwrap
from pathlib import Path

import numpy as np
import pytest
import rclpy
from helpers import params, spin_until
from std_srvs.srv import Trigger

from omni_ddpg_agent.control.controllers import CLASSICAL, ComputedTorque, WorldPID, make_classical
from omni_ddpg_agent.control.tracker import EpisodeGate, LatencyMeter, Step, Tracker
from omni_ddpg_agent.evaluation.evaluate import make_controller
from omni_ddpg_agent.ros.agent_node import AgentNode
from omni_msgs_util import conversions as conv
from omni_msgs_util.parameters import ParameterError
from omni_msgs_util.reset_protocol import ResetReplyError, parse_reset_reply, reset_reply
from omni_sim.dynamics import OmniSim
from omni_sim.tracking import TaskConfig, observe
from omni_sim.trajectories import RefSample

# --- the reset protocol -------------------------------------------------------------------


@pytest.mark.parametrize('stamp', [0, 20_000_000, 2**62])
def test_reset_reply_round_trips(stamp):
    assert parse_reset_reply(True, reset_reply(stamp)) == stamp


@pytest.mark.parametrize('success, message, expect', [
    (False, 'initial_pose must be [x, y, phi]', 'refused the reset'),
    (True, '', 'is not'),
    (True, 'ok', 'is not'),
    (True, 'episode_start=5', 'is not'),
    (True, 'episode_start_ns=', 'not an integer'),
    (True, 'episode_start_ns=1.5e9', 'not an integer'),
    (True, 'episode_start_ns=-20', 'negative'),
])
def test_a_malformed_or_failed_reset_reply_is_refused_saying_why(success, message, expect):
    with pytest.raises(ResetReplyError, match=expect):
        parse_reset_reply(success, message)


def test_reset_reply_refuses_a_stamp_that_is_not_a_whole_ns():
    for bad in (1.5, -1, True, '10'):
        with pytest.raises(ValueError):
            reset_reply(bad)


# --- the classical-controller registry ----------------------------------------------------

def test_registry_builds_each_controller_with_its_gains_and_drive_mode():
    assert set(CLASSICAL) == {'pid', 'computed-torque', 'mpc'}
    pid = make_classical('pid', kp=2.0, wheel_speed_max=10.0)
    assert isinstance(pid, WorldPID) and pid.kp == 2.0 and pid.command_bound == 10.0
    ct = make_classical('computed-torque')
    assert isinstance(ct, ComputedTorque) and ct.command_bound == ct.params.u_max
    assert (pid.drive_mode, ct.drive_mode) == ('velocity', 'voltage')
    with pytest.raises(ValueError, match='no gain'):
        make_classical('computed-torque', ki=1.0)
    with pytest.raises(ValueError, match='unknown controller'):
        make_classical('lqr')
    # omni-eval takes its controllers and drive modes from the same table
    for name, cls in CLASSICAL.items():
        ctrl, drive_mode, _ = make_controller(name, TaskConfig())
        assert type(ctrl) is cls and drive_mode == cls.drive_mode


# --- tracker, episode gate, latency -------------------------------------------------------

def test_tracker_bounds_the_command_and_feeds_back_the_last_action():
    pid = make_classical('pid', wheel_speed_max=5.0)
    tracker = Tracker(pid, 'error', pid.command_bound)
    far = RefSample(np.array([3.0, 0.0, 0.0]), np.zeros(3), np.zeros(3))
    step = tracker.step(np.zeros(6), far)
    assert np.abs(step.command).max() == pytest.approx(5.0) and not step.reset
    np.testing.assert_allclose(tracker.prev_action, step.command / 5.0)
    # the observation's last three values are that previous action
    obs = observe('error', np.zeros((1, 6)), RefSample(*(a[None] for a in far)),
                  tracker.prev_action[None])[0]
    np.testing.assert_allclose(obs[-3:], tracker.prev_action, rtol=1e-6)
    tracker.reset()
    assert not tracker.prev_action.any()


def test_episode_gate_refuses_other_episodes_bad_references_and_waits_for_its_reset():
    def ref(stamp, t_from_start, pose=(0.0, 0.0, 0.0)):
        return conv.reference_arrays(conv.reference(stamp, t_from_start, pose, [0, 0, 0],
                                                    [0, 0, 0]))

    gate = EpisodeGate()
    assert gate.acts_on(0) and gate.reference_ok(ref(10, 10))  # nothing announced yet
    assert gate.announced(100)
    assert not gate.reference_ok(ref(120, 10)) and gate.wrong_episode == 1
    assert gate.reference_ok(ref(120, 20))
    assert not gate.reference_ok(ref(130, 30, (math.nan, 0.0, 0.0)))
    assert not gate.reference_ok(None) and gate.bad_references == 2
    gate.reset_requested()
    assert not gate.acts_on(200)
    gate.reset_started(300)
    assert not gate.acts_on(280) and gate.acts_on(300)
    assert not gate.announced(300)  # our own episode: the controller already started over
    assert gate.announced(400)  # someone else's reset: start over


def test_latency_meter_pairs_arrivals_with_commands_by_stamp():
    meter = LatencyMeter(max_pending=2)
    meter.arrived(1)
    meter.arrived(2)
    meter.arrived(3)  # forgets stamp 1
    assert meter.acted(1) is None
    assert meter.acted(3) >= 0 and meter.acted(3) is None  # each arrival counts once
    assert len(meter.samples_ns) == 1


# --- the online learner, driven without ROS -----------------------------------------------

def test_online_learner_trains_over_a_lockstep_robot_and_writes_its_record(tmp_path):
    from omni_ddpg_agent.training.online import OnlineLearner, trainer_from_args
    out = tmp_path / 'run'
    trainer = trainer_from_args(
        '--task point --seed 3 --steps 300 --learning-starts 100 --batch-size 16 '
        '--hidden 16 16 --eval-every 150 --checkpoint-every 150 --episode-length 1', out)
    learner = OnlineLearner(trainer)
    assert learner.before['step'] == 0 and learner.before['rmse_m'] > 0
    # what sim_node (lockstep) and reference_node would publish, one period per command
    task = TaskConfig(task='point', episode_length=1.0)
    trajectory, sim = task.make_trajectory(), OmniSim()
    dt = sim.config.control_dt
    resets = commands = ticks = 0
    step = Step(None)
    while not step.stopped and commands < 1000:
        step = learner.step(sim.state.copy(), trajectory.sample(ticks * dt))
        if step.command is not None:
            assert step.command.shape == (3,)
            assert np.abs(step.command).max() <= learner.action_scale
            sim.step(step.command)
            ticks += 1
            commands += 1
        elif step.reset:
            resets += 1
            sim.reset(np.zeros(3))
            ticks = 0
            learner.reset()
    # 50 steps per 1 s episode: 300 transitions are 6 episodes, reset between them
    assert step.stopped and trainer.global_step == 300 and resets == 5
    assert commands == 300  # each command's result is one transition
    assert learner.step(sim.state, trajectory.sample(0.0)) == Step(None, stopped=True)
    record = json.loads((out / 'ros_train.json').read_text())
    assert record['steps'] == 300 and record['stop_reason'] == '300 steps done'
    assert record['before'] == learner.before and record['after']['step'] == 300
    for name in ('settings.json', 'checkpoint.pt', 'actor.pt', 'eval.jsonl'):
        assert (out / name).is_file(), name


def test_trainer_from_args_refuses_bad_flags(tmp_path):
    from omni_ddpg_agent.training.online import trainer_from_args
    with pytest.raises(ValueError, match='bad omni-train flags'):
        trainer_from_args('--no-such-flag 3', tmp_path / 'run')


# --- the node -----------------------------------------------------------------------------

def test_agent_refuses_non_finite_references_and_counts_them(ros_context, executor):
    agent = AgentNode(context=ros_context)
    executor.add_node(agent)
    agent._on_odom(conv.odometry(10, np.zeros(6)))
    agent._on_reference(conv.reference(10, 10, [math.inf, 0, 0], [0, 0, 0], [0, 0, 0]))
    assert agent.commands == 0 and agent.gate.bad_references == 1
    agent._on_reference(conv.reference(10, 10, [1, 0, 0], [0, 0, 0], [0, 0, 0]))
    assert agent.commands == 1


def test_agent_refuses_non_finite_odometry_and_never_sends_a_non_finite_command(
        ros_context, executor):
    """Found by the agent's flood: a NaN odometry paired with a reference made the
    controller's command NaN, and 1e308 (finite) overflows it; neither is ever sent."""
    from std_msgs.msg import Float64MultiArray

    from omni_msgs_util import topics
    agent = AgentNode(context=ros_context, parameter_overrides=params(policy='pid'))
    sent: list[Float64MultiArray] = []
    probe = rclpy.create_node('cmd_probe', context=ros_context)
    probe.create_subscription(Float64MultiArray, topics.WHEEL_CMD, sent.append, 100)
    executor.add_node(agent)
    executor.add_node(probe)
    assert spin_until(executor, lambda: agent.cmd_pub.get_subscription_count() > 0, 10.0)
    agent._on_odom(conv.odometry(10, np.array([math.nan, 0, 0, 0, 0, 0])))
    agent._on_reference(conv.reference(10, 10, [1, 0, 0], [0, 0, 0], [0, 0, 0]))
    assert agent.bad_odometry == 1 and agent.commands == 0
    agent._on_odom(conv.odometry(20, np.array([1e308, -1e308, 0, 1e308, 0, 0])))
    agent._on_reference(conv.reference(20, 20, [-1e308, 1e308, 0], [1e308, 0, 0], [0, 0, 0]))
    assert agent.commands == 1 and agent.nonfinite_commands == 1
    assert spin_until(executor, lambda: len(sent) >= 1, 5.0)
    assert list(sent[-1].data) == [0.0, 0.0, 0.0]
    assert agent.counts()['bad_odometry'] == 1 and agent.counts()['nonfinite_commands'] == 1


@pytest.mark.parametrize('message', ['episode_start_ns=10', 'reset done'])
def test_agent_acts_from_the_episode_its_reset_reply_names_and_never_on_a_bad_one(
        ros_context, executor, message):
    server = rclpy.create_node('sim_node', context=ros_context)
    calls = []

    def reply(request, response):
        calls.append(1)
        response.success, response.message = True, message
        return response

    server.create_service(Trigger, '~/reset', reply)
    agent = AgentNode(context=ros_context, parameter_overrides=params(
        lockstep=True, reset_on_start=True))
    executor.add_node(server)
    executor.add_node(agent)
    assert spin_until(executor, lambda: calls, 10.0)
    spin_until(executor, lambda: not agent.gate.awaiting_reset, 1.0)  # the reply arrives
    for stamp in (5, 10):  # one before the episode the reply names, one in it
        agent._on_odom(conv.odometry(stamp, np.zeros(6)))
        agent._on_reference(conv.reference(stamp, stamp, [1, 0, 0], [0, 0, 0], [0, 0, 0]))
    if message == 'reset done':  # no episode start in it: refused, the agent keeps waiting
        assert agent.gate.awaiting_reset and agent.commands == 0
    else:
        assert agent.gate.own_episode_ns == 10 and agent.commands == 1


PID_WITHOUT_TORCH = textwrap.dedent("""
    import json, sys
    from omni_ddpg_agent.evaluation.evaluate import evaluate
    from omni_ddpg_agent.ros.runner import Runner
    from omni_sim.tracking import TaskConfig

    with Runner('run_policy', {'policy': 'pid', 'lockstep': True,
                               'reset_on_start': True}) as r:
        agent = r.node('agent_node')
        r.spin_until(lambda: agent.commands >= 100, timeout=60.0)
        commands = agent.commands
    rmse = evaluate('pid', TaskConfig(task='point'))['nominal']['rmse_m']
    print(json.dumps({'commands': commands, 'rmse_m': rmse,
                      'torch': sorted(m for m in sys.modules if m.split('.')[0] == 'torch')}))
""")


def test_pid_agent_node_and_pid_evaluation_never_import_torch():
    proc = subprocess.run([sys.executable, '-c', PID_WITHOUT_TORCH], capture_output=True,
                          text=True, timeout=120)
    assert proc.returncode == 0, proc.stderr[-2000:]
    result = json.loads(proc.stdout.strip().splitlines()[-1])
    assert result['commands'] >= 100 and result['rmse_m'] < 0.05
    assert result['torch'] == []


# --- the shipped general tracker, the default policy --------------------------------------

def test_the_default_policy_is_the_shipped_general_tracker(ros_context):
    """agent_node with no ``policy`` runs the shipped general actor: the same command as a
    node given that file, and not PID's (the residual adds to PID's command)."""
    from omni_ddpg_agent.actors.shipped import GENERAL, GENERAL_NAME, resolve, shipped_policy
    path = shipped_policy(GENERAL)
    assert resolve(GENERAL_NAME) == str(path) and resolve('pid') == 'pid'
    nodes = [AgentNode(context=ros_context),
             AgentNode(context=ros_context, parameter_overrides=params(policy=str(path))),
             AgentNode(context=ros_context, parameter_overrides=params(policy='pid'))]
    try:
        assert nodes[0].get_parameter('policy').value == GENERAL_NAME
        for node in nodes:
            node.keep_log = True
            node._on_odom(conv.odometry(10, np.zeros(6)))
            node._on_reference(conv.reference(10, 10, [0.1, 0.05, 0.0], [0.2, 0, 0],
                                              [0, 0, 0]))
            assert node.commands == 1
        default, given, pid = (n.log[-1].command for n in nodes)
        np.testing.assert_array_equal(default, given)
        assert np.abs(default - pid).max() > 1e-3
    finally:
        for node in nodes:
            node.destroy_node()


def test_agent_runs_a_tuned_controller_file_and_refuses_a_plant_bound_one(ros_context):
    """A controller file (policies/baselines/) runs as its controller with its gains; an
    MPC whose model is a plant's (identified, the oracle) is refused: the node has none."""
    baselines = (Path(__file__).resolve().parents[2]
                 / 'ros_ws/src/omni_ddpg_agent/policies/baselines')
    node = AgentNode(context=ros_context,
                     parameter_overrides=params(policy=str(baselines / 'pid.json')))
    try:
        ctrl = node.core.controller
        assert isinstance(ctrl, WorldPID) and ctrl.anti_windup and ctrl.accel_ff > 0.0
        node._on_odom(conv.odometry(10, np.zeros(6)))
        node._on_reference(conv.reference(10, 10, [0.1, 0.05, 0.0], [0.2, 0, 0], [0, 0, 0]))
        assert node.commands == 1
    finally:
        node.destroy_node()
    with pytest.raises(ParameterError, match='oracle|truth'):
        AgentNode(context=ros_context,
                  parameter_overrides=params(policy=str(baselines / 'mpc-oracle.json')))
    with pytest.raises(ParameterError, match='true state'):  # the nominal model on the truth
        AgentNode(context=ros_context,
                  parameter_overrides=params(policy=str(baselines / 'mpc-truestate.json')))


def test_a_missing_shipped_policy_names_where_it_looked():
    from omni_ddpg_agent.actors.shipped import policy_dirs, shipped_policy
    assert Path(sys.prefix) / 'share' / 'omni_ddpg_agent' / 'policies' in policy_dirs()
    with pytest.raises(FileNotFoundError, match='no_such_actor.pt.*policies'):
        shipped_policy('no_such_actor')


def test_the_first_state_of_a_new_episode_that_beats_the_reset_reply_is_acted_on(
        ros_context, executor):
    """Found by training from simulators in other processes: the reset's reply and the new
    episode's first odometry travel separately, and the odometry can come first. Dropped,
    it stalled a lockstep robot for good (nothing else comes until the next command)."""
    from rclpy.task import Future
    from std_srvs.srv import Trigger

    from omni_msgs_util.reset_protocol import reset_reply
    agent = AgentNode(context=ros_context, parameter_overrides=params(
        policy='pid', lockstep=True, reset_on_start=True))
    executor.add_node(agent)
    start = 40_000_000
    agent._request_reset()  # what reset_on_start does once the service is up
    agent._on_odom(conv.odometry(start, np.zeros(6)))
    agent._on_reference(conv.reference(start, 0, [0.1, 0, 0], [0, 0, 0], [0, 0, 0]))
    assert agent.commands == 0  # not yet: the reply has not named the episode
    reply = agent._reset_future  # the request in flight gets its reply
    reply.set_result(Trigger.Response(success=True, message=reset_reply(start)))
    agent._on_reset_done(reply)
    assert agent.commands == 1  # acted on as soon as the reply came
    # a pair of the episode before the reset is still never acted on
    agent._request_reset()
    agent._on_odom(conv.odometry(start + 20_000_000, np.zeros(6)))
    agent._on_reference(conv.reference(start + 20_000_000, 20_000_000, [0.1, 0, 0], [0, 0, 0],
                                       [0, 0, 0]))
    stale = Future()  # a reply to a request asked again since does not count
    stale.set_result(Trigger.Response(success=True, message=reset_reply(start + 20_000_000)))
    agent._on_reset_done(stale)
    assert agent.gate.awaiting_reset
    reply = agent._reset_future
    reply.set_result(Trigger.Response(success=True, message=reset_reply(start + 40_000_000)))
    agent._on_reset_done(reply)
    assert agent.commands == 1


def test_a_reset_without_reply_is_asked_again(ros_context, executor):
    from omni_ddpg_agent.ros.agent_node import RESET_RETRY_S
    agent = AgentNode(context=ros_context, parameter_overrides=params(
        policy='pid', lockstep=True, reset_service='no_such_sim/reset'))
    executor.add_node(agent)
    agent._request_reset()
    first = agent._reset_future
    agent._retry_reset()
    assert agent.reset_retries == 0  # not yet late
    agent._reset_sent_ns -= int((RESET_RETRY_S + 0.1) * 1e9)
    agent._retry_reset()
    assert agent.reset_retries == 1 and agent._reset_future is not first
    assert agent.gate.awaiting_reset


def test_a_lockstep_episode_whose_first_pair_never_comes_is_started_again(
        ros_context, executor):
    """Found by training from simulators in other processes on busy cores: the simulator
    publishes a new episode's first odometry once; a reference node whose subscription it
    had not matched yet never answers it, and in lockstep nothing else ever comes."""
    from omni_ddpg_agent.ros.agent_node import RESET_RETRY_S
    from omni_sim.reference_node import ReferenceNode
    from omni_sim.sim_node import SimNode
    sim = SimNode(context=ros_context, parameter_overrides=params(lockstep=True))
    agent = AgentNode(context=ros_context, parameter_overrides=params(
        policy='pid', lockstep=True, reset_on_start=True))
    executor.add_node(sim)
    executor.add_node(agent)
    # the reset is answered, and the episode's first odometry goes out with no reference
    # node to answer it
    assert spin_until(executor, lambda: agent._reset_future is not None
                      and agent._reset_future.done(), 10.0)
    spin_until(executor, lambda: False, 0.3)
    assert agent.commands == 0 and agent.reset_retries == 0
    executor.add_node(ReferenceNode(context=ros_context, parameter_overrides=params(
        task='circle')))
    assert spin_until(executor, lambda: agent.commands >= 20, 4.0 * RESET_RETRY_S + 10.0), \
        'the robot stalled'
    assert agent.reset_retries >= 1
