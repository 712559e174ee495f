"""Residual learning (the actor's action added to a classical controller's) and the CAPS
smoothness terms in the actor loss."""

from __future__ import annotations

import dataclasses
import json

import numpy as np
import pytest
import torch
from train_helpers import tiny

from omni_ddpg_agent.actors.loading import actor_tracker
from omni_ddpg_agent.actors.record import PolicyFileError
from omni_ddpg_agent.actors.torch_actor import ActorPolicy, export_actor
from omni_ddpg_agent.cli.train import main as train_main
from omni_ddpg_agent.control.controllers import WorldPID
from omni_ddpg_agent.control.policy_controller import PolicyController
from omni_ddpg_agent.control.residual import Residual, ResidualVecEnv
from omni_ddpg_agent.control.tracker import Tracker, batched
from omni_ddpg_agent.evaluation import suite
from omni_ddpg_agent.evaluation.evaluate import evaluate
from omni_ddpg_agent.evaluation.rollout import rollout
from omni_ddpg_agent.learning.config import AgentConfig
from omni_ddpg_agent.learning.ddpg import Actor, Agent, ReplayBuffer
from omni_ddpg_agent.training.settings import TrainSettings
from omni_ddpg_agent.training.trainer import Trainer
from omni_sim.params import SimConfig
from omni_sim.tracking import TaskConfig, TrackingVecEnv, observe
from omni_sim.trajectories import RefSample

META = {'observation': 'error', 'action_scale': 40.0, 'drive_mode': 'velocity',
        'control_dt': 0.02}


def _actor(zero: bool, seed: int = 0) -> Actor:
    torch.manual_seed(seed)
    actor = Actor(14, 3, (16, 16))
    if zero:  # last layer zeroed: the actor outputs exactly 0
        actor.net[-2].weight.data.zero_()
        actor.net[-2].bias.data.zero_()
    return actor


def _export(path, kind: str, zero: bool = True, scale: float = 0.25, **meta) -> str:
    residual = Residual.for_robot(kind, scale, 0.02, 40.0)
    export_actor(path, _actor(zero), {**META, **residual.meta(), **meta})
    return str(path)


@pytest.mark.parametrize('task', ['circle', 'point'])
def test_a_zero_residual_on_pid_is_the_pid_rollout(tmp_path, task):
    actor = ActorPolicy(_export(tmp_path / 'a.pt', 'pid'))
    assert actor.residual.kind == 'pid' and actor(np.zeros(14)).tolist() == [0.0] * 3
    cfg = TaskConfig(task=task)
    learned, pid = rollout(actor.controller(), cfg), rollout(WorldPID(), cfg)
    for key in ('pose', 'command'):
        assert np.array_equal(learned[key], pid[key])
    assert learned['metrics'] == pid['metrics']
    # the feedforward base is the same law without feedback, so another rollout
    ff = ActorPolicy(_export(tmp_path / 'ff.pt', 'feedforward'))
    alone = rollout(ff.controller(), cfg)
    assert np.array_equal(alone['pose'],
                          rollout(WorldPID(kp=0.0, ki=0.0, kd=0.0, kp_phi=0.0), cfg)['pose'])
    assert not np.allclose(alone['pose'], pid['pose'])


def test_the_node_path_runs_the_base_and_adds_the_scaled_action(tmp_path):
    state = np.array([0.1, -0.05, 0.2, 0.3, 0.0, 0.1])
    ref = RefSample(np.array([0.2, 0.0, 0.0]), np.array([0.5, 0.2, 0.3]), np.zeros(3))
    pid = Tracker(WorldPID(), 'error', 40.0)
    zero = actor_tracker(_export(tmp_path / 'zero.pt', 'pid'))
    assert np.array_equal(zero.step(state, ref).command, pid.step(state, ref).command)
    assert np.array_equal(zero.prev_action, pid.prev_action)  # the total command, scaled
    # a non-zero actor: the command is the PID's plus 0.5 * 40 rad/s times its action
    tracker = actor_tracker(_export(tmp_path / 'a.pt', 'pid', zero=False, scale=0.5))
    command = tracker.step(state, ref).command
    obs = observe('error', state[None], batched(ref), np.zeros((1, 3)))[0]
    action = ActorPolicy(tmp_path / 'a.pt')(obs).astype(np.float64)
    assert np.abs(action).max() > 1e-3
    expected = np.clip(WorldPID()(state, ref.pose, ref.velocity) + 20.0 * action, -40, 40)
    np.testing.assert_allclose(command, expected, rtol=1e-12)
    tracker.reset()  # the base's memory goes with the episode
    assert tracker.controller.base._prev_error is None


def test_an_exported_residual_actor_round_trips_its_metadata(tmp_path):
    actor = ActorPolicy(_export(tmp_path / 'a.pt', 'pid', scale=0.3))
    assert actor.residual == Residual.for_robot('pid', 0.3, 0.02, 40.0)
    assert actor.meta['residual_base']['kp'] == WorldPID().kp
    assert actor.meta['residual_scale'] == 0.3
    export_actor(tmp_path / 'old.pt', _actor(True), META)  # a file from before residuals
    assert ActorPolicy(tmp_path / 'old.pt').residual.kind == 'none'
    assert ActorPolicy(tmp_path / 'old.pt').controller().base is None


@pytest.mark.parametrize('bad,why', [
    ({'residual': 'lqr'}, 'must be one of'),
    ({'residual': 'pid'}, "without 'residual_scale'"),
    ({'residual_base': {'kp': 1.0}}, "residual 'none' with residual settings"),
    ({'drive_mode': 'voltage'}, 'drives'),
    ({'action_scale': 20.0}, 'wheel_speed_max'),
    ({'control_dt': 0.01}, 'control_dt'),
    ({'residual_scale': -1.0}, 'positive'),
])
def test_inconsistent_residual_metadata_is_refused(tmp_path, bad, why):
    meta = {**META, **Residual.for_robot('pid', 0.25, 0.02, 40.0).meta(), **bad}
    if bad.get('residual') == 'pid':
        del meta['residual_scale']
    if 'residual_base' in bad:
        meta = {**META, **bad}
    export_actor(tmp_path / 'bad.pt', _actor(True), meta)
    with pytest.raises(PolicyFileError, match=why):
        ActorPolicy(tmp_path / 'bad.pt')
    with pytest.raises(PolicyFileError, match='inconsistent residual'):
        actor_tracker(str(tmp_path / 'bad.pt'))


def test_feedforward_with_feedback_gains_and_pd_with_an_integral_are_refused():
    base = dict(Residual.for_robot('pid', 0.25, 0.02, 40.0).base)
    with pytest.raises(ValueError, match='no feedback'):
        Residual('feedforward', 0.25, base)
    with pytest.raises(ValueError, match='no integral'):
        Residual('pd', 0.25, base)
    pd = Residual.for_robot('pd', 0.25, 0.02, 40.0)
    assert pd.base == {**base, 'ki': 0.0}
    assert Residual.from_meta({**pd.meta(), 'drive_mode': 'velocity'}) == pd


def test_the_vectorised_pid_is_the_single_robot_pid_per_robot():
    """One definition of the law: N robots at once, with one robot reset mid-way, give
    what N single-robot controllers give."""
    rng = np.random.default_rng(0)
    many, single = WorldPID(kd=0.3), [WorldPID(kd=0.3) for _ in range(3)]
    for k in range(12):
        if k == 5:
            many.reset(np.array([False, True, False]))
            single[1].reset()
        state, pose, vel = rng.normal(size=(3, 6)), rng.normal(size=(3, 3)), rng.normal(
            size=(3, 3))
        out = many(state, pose, vel)
        for i in range(3):
            np.testing.assert_allclose(out[i], single[i](state[i], pose[i], vel[i]),
                                       rtol=1e-13, atol=1e-12)


def test_the_training_env_is_the_system_deployment_runs():
    """A zero residual in the training env drives the robot as the PID rollout does."""
    task = TaskConfig(task='circle', episode_length=3.0)
    residual = Residual.for_robot('pid', 0.25, 0.02, 40.0)
    env = ResidualVecEnv(TrackingVecEnv(1, task), residual)
    env.reset()
    poses = []
    for _ in range(env.max_steps - 1):
        _, _, term, trunc, _ = env.step(np.zeros((1, 3)))
        poses.append(env.sim.state[0, :3].copy())
    pid = rollout(WorldPID(), task)
    np.testing.assert_allclose(np.array(poses), pid['pose'], rtol=0, atol=1e-12)
    # the episode end clears the base's memory with the robot's
    env.step(np.zeros((1, 3)))
    assert np.isnan(env.base._prev_error).all() and not env.base._integral.any()
    with pytest.raises(ValueError, match='velocity drive'):
        ResidualVecEnv(TrackingVecEnv(1, task, sim_config=SimConfig(drive_mode='voltage')),
                       residual)


def test_residual_settings_are_flags_and_recorded_only_when_on():
    assert 'residual' not in TrainSettings().to_dict()
    assert 'caps_temporal' not in TrainSettings().to_dict()
    s = TrainSettings(residual='feedforward', residual_scale=0.5, caps_spatial=0.2)
    assert TrainSettings.from_dict(s.to_dict()) == s
    assert s.to_dict()['caps_sigma'] == 0.05
    assert 'action_penalty' not in s.to_dict()
    s = TrainSettings(residual='pd', action_penalty=0.3)
    assert s.to_dict()['action_penalty'] == 0.3 and TrainSettings.from_dict(s.to_dict()) == s
    with pytest.raises(ValueError, match='action_penalty must be >= 0'):
        AgentConfig(action_penalty=-0.1)
    with pytest.raises(ValueError, match='residual must be one of'):
        TrainSettings(residual='lqr')
    with pytest.raises(ValueError, match='caps_sigma'):
        AgentConfig(caps_spatial=0.1, caps_sigma=0.0)



def test_scale_saturation_keeps_the_twists_direction_and_clip_turns_it():
    """Commands past the bound: 'scale' divides the three wheels by one factor, so the
    body twist they make (inverse of the kinematics) keeps its direction; clipping each
    wheel turns it. Within the bound both leave the command alone."""
    from omni_ddpg_agent.control.policy_controller import saturate
    from omni_sim.kinematics import wheel_matrix
    from omni_sim.params import RobotParams
    p = RobotParams()
    inverse = np.linalg.inv(wheel_matrix(p.r, p.L))
    command = np.array([[52.0, -30.0, 10.0], [20.0, -5.0, 3.0]])
    scaled, clipped = saturate(command, 40.0, 'scale'), saturate(command, 40.0, 'clip')
    np.testing.assert_allclose(scaled[0], command[0] * 40.0 / 52.0, rtol=1e-15)
    assert np.array_equal(scaled[1], command[1]) and np.array_equal(clipped[1], command[1])
    twist, kept, turned = (inverse @ c[0] for c in (command, scaled, clipped))
    np.testing.assert_allclose(np.cross(twist, kept), 0.0, atol=1e-9)
    cos = turned @ twist / np.linalg.norm(turned) / np.linalg.norm(twist)
    assert cos < 0.999  # the clipped twist points elsewhere
    assert saturate(command[0], 40.0, 'scale').shape == (3,)  # one robot


def test_a_scale_saturation_residual_round_trips_and_runs_in_training_and_deployment(tmp_path):
    residual = Residual.for_robot('pd', 0.25, 0.02, 40.0, saturation='scale')
    assert residual.meta()['residual_saturation'] == 'scale'
    assert 'residual_saturation' not in Residual.for_robot('pd', 0.25, 0.02, 40.0).meta()
    export_actor(tmp_path / 'a.pt', _actor(False), {**META, **residual.meta()})
    actor = ActorPolicy(tmp_path / 'a.pt')
    assert actor.residual == residual and actor.controller().saturation == 'scale'
    # far off the reference the base commands past the bound: the total is scaled
    env = ResidualVecEnv(TrackingVecEnv(2, TaskConfig(task='circle')), residual)
    env.reset()
    env.sim.state[:, 0] = [-3.0, 0.0]
    total = env.command(np.ones((2, 3)))
    assert np.isclose(np.abs(total[0]).max(), 40.0)
    ref = env.reference()
    raw = env.base.__class__(**residual.base)(env.seen_state, ref.pose, ref.velocity) + 10.0
    np.testing.assert_allclose(total[0], raw[0] * 40.0 / np.abs(raw[0]).max(), rtol=1e-12)
    with pytest.raises(ValueError, match='residual_saturation must be one of'):
        Residual.for_robot('pd', 0.25, 0.02, 40.0, saturation='wrap')
    with pytest.raises(ValueError, match='residual_saturation needs a residual base'):
        TrainSettings(residual_saturation='scale')
    s = TrainSettings(residual='pid', residual_saturation='scale', residual_integral_zone=0.05)
    assert TrainSettings.from_dict(s.to_dict()) == s
    assert 'residual_saturation' not in TrainSettings(residual='pid').to_dict()


def test_the_integral_zone_keeps_a_start_offset_out_of_the_integral():
    """With a 5 cm zone the integral grows only while the error is within 5 cm; an older
    record without the field reads as 'always' (0)."""
    zone, always = WorldPID(integral_zone=0.05), WorldPID()
    state = np.zeros(6)
    for pose in ([1.0, 0.0, 0.0], [0.03, -0.04, 0.0]):  # 1 m off, then 5 cm off (inside)
        zone(state, np.array(pose), np.zeros(3))
        always(state, np.array(pose), np.zeros(3))
    np.testing.assert_allclose(zone._integral, [0.03 * 0.02, -0.04 * 0.02], rtol=1e-12)
    np.testing.assert_allclose(always._integral, [1.03 * 0.02, -0.04 * 0.02], rtol=1e-12)
    many = WorldPID(integral_zone=0.05)  # N robots: per robot
    many(np.zeros((2, 6)), np.array([[1.0, 0.0, 0.0], [0.01, 0.0, 0.0]]), np.zeros((2, 3)))
    np.testing.assert_allclose(many._integral, [[0.0, 0.0], [0.01 * 0.02, 0.0]], rtol=1e-12)
    pid = Residual.for_robot('pid', 0.25, 0.02, 40.0, integral_zone=0.05)
    old = {k: v for k, v in Residual.for_robot('pid', 0.25, 0.02, 40.0).base.items()
           if k != 'integral_zone'}
    assert Residual('pid', 0.25, old).base['integral_zone'] == 0.0
    assert Residual.from_meta({**pid.meta(), **META}).make_base().integral_zone == 0.05
    with pytest.raises(ValueError, match="'pid' base's"):
        Residual.for_robot('pd', 0.25, 0.02, 40.0, integral_zone=0.05)
    with pytest.raises(ValueError, match="'pid' base's"):
        TrainSettings(residual='pd', residual_integral_zone=0.05)
    with pytest.raises(ValueError, match='>= 0'):
        Residual('pid', 0.25, {**pid.base, 'integral_zone': -1.0})

def test_the_robot_frame_integral_cancels_an_offset_that_turns_with_the_robot():
    """On the suite's fast circle (heading along the tangent) a constant residual, a steady
    push fixed in the robot frame, leaves the 'pd' base a steady offset; a world-frame
    integral (ki 20) only shrinks it, since the offset turns once a lap in the world; the
    robot-frame one (ki_body 20) cancels it."""
    task = dataclasses.replace(
        next(e for e in suite.entries() if e.name == 'circle_fast').config(), episode_length=12.0)
    push = np.array([0.02, -0.02, 0.0])  # zero mean over the wheels: a pure translation
    final = {}
    for name, gains in (('pd', {'ki': 0.0}), ('world', {'ki': 20.0, 'integral_zone': 0.01}),
                        ('body', {'ki': 0.0, 'ki_body': 20.0, 'integral_zone': 0.01})):
        controller = PolicyController(lambda obs: push, 40.0, base=WorldPID(**gains),
                                      residual_scale=0.25)
        final[name] = rollout(controller, task, settle=6.0)['metrics']['final_error_m']
    assert final['pd'] > 5e-4  # the push is felt: about a millimetre
    assert final['world'] > 0.1 * final['pd']
    assert final['body'] < 1e-3 * final['pd']


def test_the_robot_frame_integral_integrates_the_rotated_error_and_is_recorded():
    """ki_body integrates R(phi)^T e per robot, is cleared per robot, is restored from a
    state dict (one from before it: 0) and reads from an actor record (older: 0); 'pd'
    and 'feedforward' refuse it, and omni-train's settings keep it for 'pid' only."""
    pid = WorldPID(ki=0.0, ki_body=2.0, integral_zone=0.05)
    state = np.array([[0.0, 0.0, np.pi / 2, 0.0, 0.0, 0.0], [0.0, 0.0, 0.0, 0.0, 0.0, 0.0]])
    pose = np.array([[0.01, 0.0, np.pi / 2], [0.01, 0.0, 0.0]])
    out = pid(state, pose, np.zeros((2, 3)))
    # 1 cm along world x is, in the frame of a robot facing +y, 1 cm to its right (-y)
    np.testing.assert_allclose(pid._integral_body, [[0.0, -0.01 * 0.02], [0.01 * 0.02, 0.0]],
                               atol=1e-15)
    body = [[4.0 * 0.0 + 2.0 * 0.0, 4.0 * -0.01 + 2.0 * -0.01 * 0.02, 0.0],
            [4.0 * 0.01 + 2.0 * 0.01 * 0.02, 0.0, 0.0]]
    np.testing.assert_allclose(out, np.array(body) @ pid._J.T, rtol=1e-12, atol=1e-15)
    saved = pid.state_dict()
    pid.reset(np.array([True, False]))
    np.testing.assert_allclose(pid._integral_body, [[0.0, 0.0], [0.01 * 0.02, 0.0]], atol=1e-15)
    pid.load_state_dict(saved)
    np.testing.assert_allclose(pid._integral_body[0], [0.0, -0.01 * 0.02], atol=1e-15)
    pid.load_state_dict({k: v for k, v in saved.items() if k != 'integral_body'})
    assert not np.any(pid._integral_body)
    kb = Residual.for_robot('pid', 0.25, 0.02, 40.0, integral_zone=0.01, ki=0.0, ki_body=20.0)
    assert kb.base['ki'] == 0.0 and kb.base['ki_body'] == 20.0
    assert Residual.from_meta({**kb.meta(), **META}).make_base().ki_body == 20.0
    old = {k: v for k, v in Residual.for_robot('pid', 0.25, 0.02, 40.0).base.items()
           if k != 'ki_body'}
    assert Residual('pid', 0.25, old).base['ki_body'] == 0.0
    with pytest.raises(ValueError, match='no integral'):
        Residual('pd', 0.25, {**kb.base, 'ki': 0.0})
    with pytest.raises(ValueError, match='no feedback'):
        Residual('feedforward', 0.25, {**kb.base, 'kp': 0.0, 'kp_phi': 0.0})
    for gain in ('kp', 'ki', 'kd', 'kp_phi', 'ki_body'):  # a record's gains: none negative
        with pytest.raises(ValueError, match=f"must be >= 0, got {{'{gain}': -1.0}}"):
            Residual('pid', 0.25, {**kb.base, gain: -1.0})
    for key in ('dt', 'wheel_speed_max'):
        with pytest.raises(ValueError, match='dt and wheel_speed_max must be positive'):
            Residual('pid', 0.25, {**kb.base, key: 0.0})
    with pytest.raises(ValueError, match="'pid' base's"):
        Residual.for_robot('pd', 0.25, 0.02, 40.0, ki_body=20.0)
    with pytest.raises(ValueError, match="residual_ki_body is the 'pid' base's"):
        TrainSettings(residual='pd', residual_ki_body=20.0)
    with pytest.raises(ValueError, match='residual_ki and residual_ki_body must be >= 0'):
        TrainSettings(residual='pid', residual_ki_body=-1.0)
    with pytest.raises(ValueError, match="residual_ki is the 'pid' base's"):
        TrainSettings(residual='pd', residual_ki=0.0)
    s = TrainSettings(residual='pid', residual_ki=0.0, residual_ki_body=20.0)
    assert TrainSettings.from_dict(s.to_dict()) == s
    assert {'residual_ki', 'residual_ki_body'}.isdisjoint(TrainSettings(residual='pid').to_dict())


def test_a_residual_run_with_caps_resumes_exactly(tmp_path):
    kw = dict(residual='pid', caps_temporal=0.1, caps_spatial=0.1, noise='ou')
    straight = Trainer(tiny(**kw), tmp_path / 'straight')
    straight.run()
    Trainer(tiny(steps=1000, **kw), tmp_path / 'split').run()  # stops mid-episode
    resumed = Trainer.resume(tmp_path / 'split', steps=2400)
    resumed.run()
    for a, b in zip(straight.agent.actor.parameters(), resumed.agent.actor.parameters()):
        assert torch.equal(a, b)
    assert np.array_equal(straight.env.base._integral, resumed.env.base._integral)


def test_omni_train_residual_pid_with_caps_and_its_actor_evaluates(tmp_path, capsys):
    out = tmp_path / 'run'
    rc = train_main(['--residual', 'pid', '--caps-temporal', '0.1', '--steps', '3000',
                     '--learning-starts', '1000', '--eval-every', '1000', '--hidden', '32',
                     '32', '--out', str(out), '--no-progress'])
    assert rc == 0, capsys.readouterr().err
    actor = ActorPolicy(out / 'actor.pt')
    assert actor.residual.kind == 'pid' and actor.residual.scale == 0.25
    assert json.loads(actor.meta['settings'])['caps_temporal'] == 0.1
    result = evaluate(str(out / 'actor.pt'), TaskConfig(task='circle'))
    assert np.isfinite(result['nominal']['rmse_m'])
    # the best evaluated actor scored in training what omni-eval measures
    best = json.loads(actor.meta['evaluation'])
    assert result['nominal']['rmse_m'] == pytest.approx(best['rmse_m'], rel=1e-6)


def _tracking_batch(n: int = 4096, seed: int = 0) -> ReplayBuffer:
    """Transitions of the circle task under random actions."""
    env = TrackingVecEnv(16, TaskConfig(task='circle', init_pose_noise=0.1), seed=seed)
    rng = np.random.default_rng(seed)
    buf = ReplayBuffer(n, env.obs_size, 3, seed=seed)
    obs = env.reset(seed=seed)
    while buf.size < n:
        a = rng.uniform(-1, 1, (16, 3))
        nxt, r, term, trunc, info = env.step(a)
        real = nxt.copy()
        if 'final_obs' in info:
            real[info['done_idx']] = info['final_obs']
        buf.add(obs, a, r, real, term.astype(np.float32))
        obs = nxt
    return buf


def test_the_caps_terms_make_the_policy_smoother():
    """After the same updates on the same minibatches, the temporal term lowers the
    policy's change between consecutive observations, the spatial term its change under
    observation noise, against the same learner without them."""
    torch.set_num_threads(1)
    buf = _tracking_batch()
    fixed = buf.sample(1024)
    noisy = fixed.obs + 0.3 * torch.randn(fixed.obs.shape, generator=torch.Generator()
                                           .manual_seed(9))

    def variation(agent: Agent) -> tuple[float, float]:
        with torch.no_grad():
            a, a_next, a_noisy = (agent.actor(x) for x in (fixed.obs, fixed.next_obs, noisy))
        return (float(((a - a_next) ** 2).sum(1).mean()),
                float(((a - a_noisy) ** 2).sum(1).mean()))

    results = {}
    for name, caps in {'none': {}, 'temporal': {'caps_temporal': 1.0},
                       'spatial': {'caps_spatial': 5.0, 'caps_sigma': 0.3}}.items():
        agent = Agent(buf.obs_size, 3, AgentConfig(hidden=(64, 64), **caps), seed=0)
        buf.rng = np.random.default_rng(1)  # the same minibatches for each
        for _ in range(400):
            agent.update(buf.sample(128), stats=False)
        results[name] = variation(agent)
    assert results['temporal'][0] < 0.5 * results['none'][0], results
    assert results['spatial'][1] < 0.5 * results['none'][1], results


def test_an_observed_integral_is_what_the_base_holds_in_training_and_deployment(tmp_path):
    """With observe_integral the actor sees two more values, the base's robot-frame
    integral term over VEL_SCALE: 0 at an episode's start, the integral before the step
    otherwise, the finished episode's own in final_obs; deployment hands the policy the
    same values as the training env does for the same commands."""
    from omni_sim.tracking import VEL_SCALE
    residual = Residual.for_robot('pid', 0.05, 0.02, 40.0, ki=0.0, ki_body=20.0,
                                  observe_integral=True)
    assert residual.extra_obs == 2 and residual.meta()['residual_observe_integral'] is True
    assert Residual.from_meta({**residual.meta(), **META}) == residual
    task = TaskConfig(task='circle', episode_length=1.0, init_pose_noise=0.01)
    env = ResidualVecEnv(TrackingVecEnv(2, task, seed=3), residual)
    assert env.obs_size == TrackingVecEnv(1, task).obs_size + 2
    obs = env.reset(seed=3)
    assert obs.shape == (2, env.obs_size) and not obs[:, -2:].any()
    seen, finals = [obs], []
    for _ in range(env.max_steps):
        obs, _, _, _, info = env.step(np.zeros((2, 3)))
        if 'final_obs' in info:
            finals.append(info['final_obs'])
            assert not obs[info['done_idx'], -2:].any()  # the new episode's integral is 0
        else:
            np.testing.assert_allclose(obs[:, -2:], env.base.integral_velocity(2) / VEL_SCALE,
                                       rtol=1e-6)
            seen.append(obs)
    assert np.abs(seen[-1][:, -2:]).max() > 1e-4  # the start offset was integrated
    assert finals and finals[0].shape == (2, env.obs_size) and finals[0][:, -2:].any()
    # deployment: the policy gets what the training env observes, for the same commands
    got = []
    controller = residual.controller(lambda o: got.append(o) or np.zeros(3), 40.0)
    plain = dataclasses.replace(task, init_pose_noise=0.0)
    rollout(controller, plain)
    one = ResidualVecEnv(TrackingVecEnv(1, plain), residual)
    trained = [one.reset()[0]] + [one.step(np.zeros((1, 3)))[0][0] for _ in got[1:]]
    assert len(got) > 40 and all(o.shape == (16,) and o.dtype == np.float32 for o in got)
    np.testing.assert_allclose(np.array(got), np.array(trained), rtol=0, atol=1e-6)
    assert np.abs(np.array(got)[:, -2:]).max() > 1e-4


@pytest.mark.parametrize('kind, ki, why', [
    ('pd', 0.0, "observes a 'pid' base's robot-frame integral"),
    ('pid', 1.0, 'needs its ki at 0'),
    ('none', None, "'none' has no integral to observe"),
])
def test_an_observed_integral_needs_a_pid_base_without_the_world_integral(kind, ki, why):
    base = {} if kind == 'none' else {
        **Residual.for_robot('pid', 0.05, 0.02, 40.0, ki=0.0, ki_body=20.0).base, 'ki': ki,
        'ki_body': 20.0 if kind == 'pid' else 0.0}
    with pytest.raises(ValueError, match=why):
        Residual(kind, 0.05, base, observe_integral=True)
    with pytest.raises(ValueError, match='residual_observe_integral observes'):
        TrainSettings(residual='pid', residual_observe_integral=True)  # its ki is 1
    s = TrainSettings(residual='pid', residual_ki=0.0, residual_ki_body=20.0,
                      residual_observe_integral=True)
    assert TrainSettings.from_dict(s.to_dict()) == s
    assert 'residual_observe_integral' not in TrainSettings(residual='pid').to_dict()


def test_an_actor_observing_the_integral_needs_16_inputs_and_the_node_path_feeds_them(tmp_path):
    residual = Residual.for_robot('pid', 0.05, 0.02, 40.0, ki=0.0, ki_body=20.0,
                                  observe_integral=True)
    export_actor(tmp_path / 'a.pt', _actor(False), {**META, **residual.meta()})  # 14 inputs
    with pytest.raises(PolicyFileError, match=r'obs_size 14 does not match .* the base '
                       r'integral it observes \(16 values\)'):
        ActorPolicy(tmp_path / 'a.pt')
    torch.manual_seed(0)
    export_actor(tmp_path / 'b.pt', Actor(16, 3, (16, 16)), {**META, **residual.meta()})
    assert ActorPolicy(tmp_path / 'b.pt').residual.observe_integral
    # the node path (agent_node's Tracker): the actor sees the base's integral as it stands
    from omni_sim.tracking import VEL_SCALE
    state = np.array([0.1, -0.05, 0.2, 0.3, 0.0, 0.1])
    ref = RefSample(np.array([0.2, 0.0, 0.0]), np.array([0.5, 0.2, 0.3]), np.zeros(3))
    tracker, base = actor_tracker(str(tmp_path / 'b.pt')), WorldPID(**residual.base)
    tracker.step(state, ref)
    base(state, ref.pose, ref.velocity)
    prev = tracker.prev_action.copy()
    command = tracker.step(state, ref).command
    obs = np.r_[observe('error', state[None], batched(ref), prev[None])[0],
                base.integral_velocity() / VEL_SCALE].astype(np.float32)
    assert np.abs(obs[-2:]).max() > 0.0
    action = ActorPolicy(tmp_path / 'b.pt')(obs).astype(np.float64)
    expected = np.clip(base(state, ref.pose, ref.velocity) + 0.05 * 40.0 * action, -40, 40)
    np.testing.assert_allclose(command, expected, rtol=1e-6)


def test_omni_train_with_the_integral_observed_resumes_and_exports(tmp_path, capsys):
    """A run with the integral observed: its actor has 16 inputs, resumes exactly, and
    its ONNX copy acts as the .pt does through the deployment controller."""
    from omni_ddpg_agent.actors.onnx_actor import OnnxPolicy
    kw = dict(residual='pid', residual_ki=0.0, residual_ki_body=20.0,
              residual_integral_zone=0.05, residual_observe_integral=True)
    straight = Trainer(tiny(**kw), tmp_path / 'straight')
    straight.run()
    Trainer(tiny(steps=1000, **kw), tmp_path / 'split').run()
    resumed = Trainer.resume(tmp_path / 'split', steps=2400)
    resumed.run()
    for a, b in zip(straight.agent.actor.parameters(), resumed.agent.actor.parameters()):
        assert torch.equal(a, b)
    pt = ActorPolicy(tmp_path / 'straight' / 'actor.pt')
    onnx = OnnxPolicy(tmp_path / 'straight' / 'actor.onnx')
    assert pt.obs_size == onnx.obs_size == 16 and onnx.residual.observe_integral
    task = TaskConfig(task='circle', episode_length=2.0)
    figures = [rollout(p.controller(), task)['metrics']['rmse_m'] for p in (pt, onnx)]
    assert figures[0] == pytest.approx(figures[1], rel=1e-3)


# --- the standstill mode of the base ---------------------------------------------------

def _still(vel=(0.0, 0.0, 0.0), acc=(0.0, 0.0, 0.0)):
    return np.array(vel, dtype=float), np.array(acc, dtype=float)


def test_the_standstill_mode_starts_after_its_time_and_ends_when_the_reference_moves():
    """After more than ``standstill_after`` s of a reference at rest the integrals are 0
    and the feedback is scaled; the first moving reference ends it."""
    pid = WorldPID(kp=4.0, ki=1.0, kp_phi=3.0, ki_body=2.0, standstill_after=0.1,
                   standstill_gain=0.5)
    plain = WorldPID(kp=4.0, ki=1.0, kp_phi=3.0, ki_body=2.0)
    assert pid.standstill_steps == 5 and plain.standstill_steps is None
    state, pose = np.zeros(6), np.array([0.01, -0.02, 0.1])
    vel, acc = _still()
    for _ in range(5):  # 5 periods at rest: not yet
        np.testing.assert_array_equal(pid(state, pose, vel, acc), plain(state, pose, vel, acc))
        assert not pid.at_standstill
    out = pid(state, pose, vel, acc)
    assert pid.at_standstill and pid._integral.tolist() == [0.0, 0.0]
    assert not pid.integral_velocity().any()
    # the command is the feedforward (0) and half the proportional feedback, no integrals
    half = WorldPID(kp=2.0, ki=0.0, kp_phi=1.5)
    np.testing.assert_allclose(out, half(state, pose, vel, acc), rtol=1e-14)
    # a moving reference (its acceleration alone is enough) ends it; the integrals restart
    moving = pid(state, pose, vel, np.array([0.0, 0.1, 0.0]))
    assert not pid.at_standstill
    np.testing.assert_allclose(pid._integral, pose[:2] * pid.dt, rtol=1e-14)
    assert np.abs(moving).sum() > np.abs(out).sum()


def test_the_standstill_mode_per_robot_resets_and_resumes():
    rng = np.random.default_rng(1)
    many = WorldPID(ki=1.0, standstill_after=0.04, standstill_gain=0.25)
    single = [WorldPID(ki=1.0, standstill_after=0.04, standstill_gain=0.25) for _ in range(3)]
    for k in range(14):
        if k == 6:  # robot 1 restarts: its count of periods at rest too
            many.reset(np.array([False, True, False]))
            single[1].reset()
        if k == 9:  # the state and the count resume exactly
            copy = WorldPID(ki=1.0, standstill_after=0.04, standstill_gain=0.25)
            copy.load_state_dict(many.state_dict())
            many = copy
        state, pose = rng.normal(size=(3, 6)), rng.normal(size=(3, 3))
        vel = np.zeros((3, 3))
        if k % 5 == 0 or k == 13:  # robot 0's reference moves at times, the last step too
            vel[0] = rng.normal(size=3)
        out = many(state, pose, vel, np.zeros((3, 3)))
        for i in range(3):
            np.testing.assert_allclose(out[i], single[i](state[i], pose[i], vel[i], np.zeros(3)),
                                       rtol=1e-13, atol=1e-12)
        assert many.at_standstill.tolist() == [s.at_standstill for s in single]
    assert many.at_standstill.tolist() == [False, True, True]
    # a state from before the mode (no count) loads as 0 periods at rest
    old = {k: v for k, v in many.state_dict().items() if k != 'still'}
    many.load_state_dict(old)
    assert not np.any(many.at_standstill)


@pytest.mark.parametrize('field, value', [('standstill_after', -1.0),
                                          ('standstill_gain', 0.0),
                                          ('standstill_after', float('nan'))])
def test_bad_standstill_settings_are_refused(field, value):
    with pytest.raises(ValueError, match=field):
        WorldPID(**{field: value})
    base = {**Residual.for_robot('pid', 0.05, 0.02, 40.0).base, field: value}
    with pytest.raises(ValueError, match='standstill'):
        Residual('pid', 0.05, base)


def test_at_standstill_the_residual_tracker_runs_its_base_alone(tmp_path):
    """The actor is not run at standstill, in deployment and in the training env alike;
    a record from before the mode reads as without it."""
    calls = []

    def policy(obs):
        calls.append(obs)
        return np.full(3, 0.5)

    residual = Residual.for_robot('pid', 0.05, 0.02, 40.0)
    assert residual.base['standstill_after'] == 0.0
    old = {**residual.meta(), **META}
    old['residual_base'] = {k: v for k, v in old['residual_base'].items()
                            if not k.startswith('standstill')}
    assert Residual.from_meta(old) == residual
    held = dataclasses.replace(residual, base={**residual.base, 'standstill_after': 0.5,
                                               'standstill_gain': 0.5})
    assert Residual.from_meta({**held.meta(), **META}) == held
    ctrl = held.controller(policy, 40.0)
    base = WorldPID(**held.base)
    state, ref = np.zeros(6), RefSample(np.array([0.001, 0.0, 0.0]), *_still())
    obs = np.zeros(14, dtype=np.float32)
    for k in range(40):
        cmd = ctrl.act(obs, state, ref)
        expected = base.act(obs, state, ref)
        if k < 25:  # for 25 periods at rest (0.5 s) the actor's action is added, then not
            expected = np.clip(expected + 0.05 * 40.0 * 0.5, -40.0, 40.0)
        np.testing.assert_allclose(cmd, expected, rtol=1e-14)
    assert len(calls) == 25
    # the training env, 2 robots on the point task: the full action is added while the
    # reference moves, and nothing of it once the reference has stood still (from 3 s)
    env = ResidualVecEnv(TrackingVecEnv(2, TaskConfig(task='point', episode_length=6.0)),
                         held)
    env.reset()
    for _ in range(250):
        saved, check = env.base.state_dict(), WorldPID(**held.base)
        check.load_state_dict(saved)
        ref = env.reference()
        alone = check(env.seen_state, ref.pose, ref.velocity, ref.acceleration)
        total = env.command(np.ones((2, 3)))
        added = 0.0 if np.asarray(check.at_standstill).all() else 0.05 * 40.0
        np.testing.assert_allclose(total, np.clip(alone + added, -40.0, 40.0), rtol=1e-13)
        env.base.load_state_dict(saved)  # command() advanced the base: back, then the step
        env.step(np.ones((2, 3)))
    assert np.asarray(env.base.at_standstill).all()


def test_the_history_is_the_last_observations_oldest_first_and_restarts_with_an_episode():
    """ObservationHistory returns the H observations before the present one (their
    velocity and command columns), oldest first; a robot with no past sees its present
    repeated; a reset robot starts again; the rest keep theirs."""
    from omni_ddpg_agent.control.residual import HISTORY_OBS_NAMES, ObservationHistory
    from omni_sim.tracking import ERROR_OBS_NAMES
    cols = [ERROR_OBS_NAMES.index(n) for n in HISTORY_OBS_NAMES]
    h = ObservationHistory(2, 3)
    frames = [np.random.default_rng(t).normal(size=(2, 14)).astype(np.float32)
              for t in range(6)]
    outs = [h(f) for f in frames[:4]]
    assert outs[0].shape == (2, 18)
    np.testing.assert_array_equal(outs[0][0], np.tile(frames[0][0, cols], 3))  # no past yet
    np.testing.assert_array_equal(outs[3][1], np.concatenate([frames[t][1, cols]
                                                              for t in (0, 1, 2)]))
    h.reset(np.array([False, True]))
    out = h(frames[4])
    np.testing.assert_array_equal(out[1], np.tile(frames[4][1, cols], 3))
    np.testing.assert_array_equal(out[0], np.concatenate([frames[t][0, cols]
                                                          for t in (1, 2, 3)]))
    np.testing.assert_array_equal(h.peek(np.array([0])), h(frames[5])[:1])  # peek keeps none


def test_an_observed_history_is_the_same_in_training_and_deployment_and_is_recorded(tmp_path):
    """With residual_history H the actor sees 6 H more values; deployment (the controller
    a rollout or the nodes run) hands the policy what the training env observes for the
    same commands; a finished episode's final_obs carries its own history, the next
    episode starts afresh; the actor file records H and refuses inputs that do not fit."""
    residual = Residual.for_robot('pid', 0.05, 0.02, 40.0, history=3)
    assert residual.extra_obs == 18 and residual.meta()['residual_history'] == 3
    assert Residual.from_meta({**residual.meta(), **META}) == residual
    with pytest.raises(ValueError, match='residual_history must be'):
        Residual.for_robot('pid', 0.05, 0.02, 40.0, history=-1)
    with pytest.raises(ValueError, match="needs a residual base and the 'error'"):
        TrainSettings(residual_history=2)
    task = TaskConfig(task='circle', episode_length=0.5, init_pose_noise=0.01)
    env = ResidualVecEnv(TrackingVecEnv(2, task, seed=3), residual)
    obs = env.reset(seed=3)
    assert obs.shape == (2, 14 + 18)
    prev = obs
    for _ in range(env.max_steps):
        obs, _, _, _, info = env.step(np.full((2, 3), 0.3))
        if 'final_obs' in info:
            final = info['final_obs']
            # the final observation's history ends with the observation before it
            np.testing.assert_array_equal(final[:, -6:], prev[:, 8:14])
            np.testing.assert_array_equal(obs[:, -6:], obs[:, 8:14])  # a fresh start
            break
        np.testing.assert_array_equal(obs[:, -6:], prev[:, 8:14])
        prev = obs
    else:
        pytest.fail('no episode ended')
    got = []
    controller = residual.controller(lambda o: got.append(o) or np.full(3, 0.3), 40.0)
    plain = dataclasses.replace(task, init_pose_noise=0.0, episode_length=2.0)
    rollout(controller, plain)
    one = ResidualVecEnv(TrackingVecEnv(1, plain), residual)
    trained = [one.reset()[0]] + [one.step(np.full((1, 3), 0.3))[0][0] for _ in got[1:]]
    np.testing.assert_allclose(np.array(got), np.array(trained), rtol=0, atol=1e-6)
    assert np.ptp(np.array(got)[:, -18:], axis=0).max() > 1e-3  # it moves
    controller.reset()  # a second run starts with no past
    got.clear()
    rollout(controller, plain)
    np.testing.assert_allclose(np.array(got), np.array(trained), rtol=0, atol=1e-6)
    export_actor(tmp_path / 'a.pt', _actor(False), {**META, **residual.meta()})  # 14 inputs
    with pytest.raises(PolicyFileError, match=r'obs_size 14 does not match .* history'):
        ActorPolicy(tmp_path / 'a.pt')
