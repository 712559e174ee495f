"""The model-based baselines of the realistic robot (ROS-free): PID's acceleration
feedforward and anti-windup, computed torque's disturbance observer, the MPC (its fitted
response, its QP's bound, its preview, the oracle's true state), controller files, and the
evaluation protocol (its seeds, its resumption, its verdicts, ``omni-eval --protocol``)."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest

from omni_ddpg_agent.cli import evaluate as eval_cli
from omni_ddpg_agent.control.controllers import (
    ComputedTorque,
    WorldPID,
    controller_from_file,
    make_classical,
)
from omni_ddpg_agent.control.mpc import VelocityMPC, fit_response, nominal_plant
from omni_ddpg_agent.evaluation import protocol
from omni_ddpg_agent.evaluation.realistic import PlantSpec, evaluate_plants, summary
from omni_ddpg_agent.evaluation.rollout import Plant, rollout
from omni_ddpg_agent.evaluation.suite import EVAL_SEED_MIN, SUITE
from omni_sim.kinematics import wheel_matrix
from omni_sim.params import RobotParams, SimConfig, perturbed_params
from omni_sim.realistic.effects import PLANT_EVAL_SEED_MIN, draw_plant
from omni_sim.realistic.plant import realistic_config
from omni_sim.tracking import TaskConfig
from omni_sim.trajectories import RefSample

ROOT = Path(__file__).resolve().parents[2]
BASELINES = ROOT / 'ros_ws/src/omni_ddpg_agent/policies/baselines'


def _at(pose, vel=(0.0, 0.0, 0.0), acc=(0.0, 0.0, 0.0)) -> RefSample:
    return RefSample(np.array(pose, float), np.array(vel, float), np.array(acc, float))


def test_pid_acceleration_feedforward_leads_by_its_gain():
    plain, lead = WorldPID(kp=0.0, ki=0.0, kp_phi=0.0), WorldPID(kp=0.0, ki=0.0, kp_phi=0.0,
                                                                 accel_ff=0.05)
    state = np.zeros(6)
    ref = _at([0, 0, 0], [0.2, 0.0, 0.0], [1.0, 0.0, 0.0])
    J = wheel_matrix(RobotParams().r, RobotParams().L)
    np.testing.assert_allclose(plain.act(None, state, ref), J @ [0.2, 0, 0])
    np.testing.assert_allclose(lead.act(None, state, ref), J @ [0.25, 0, 0])
    with pytest.raises(ValueError, match='accel_ff'):
        WorldPID(accel_ff=-0.1)


def test_pid_anti_windup_keeps_the_integral_while_a_wheel_is_at_its_bound():
    far = _at([5.0, 0.0, 0.0])  # 5 m off: the command saturates
    free, held = WorldPID(ki=2.0), WorldPID(ki=2.0, anti_windup=True)
    for _ in range(50):
        free.act(None, np.zeros(6), far)
        held.act(None, np.zeros(6), far)
    assert np.abs(free._integral).max() > 4.0  # 1 s of 5 m
    assert np.abs(held._integral).max() == 0.0
    near = _at([0.01, 0.0, 0.0])  # within the bound: it integrates
    held.act(None, np.zeros(6), near)
    assert held._integral[0] == pytest.approx(0.01 * 0.02)


def test_computed_torque_observer_removes_the_steady_error_of_a_wrong_model():
    task = TaskConfig(task='circle', start='reference', episode_length=12.0)
    heavy = perturbed_params(3, 0.2)
    config = SimConfig(drive_mode='voltage')
    plain = rollout(ComputedTorque(), task, Plant(params=heavy, sim_config=config))
    dob = rollout(ComputedTorque(observer_bandwidth=10.0), task,
                  Plant(params=heavy, sim_config=config))
    assert dob['metrics']['rmse_m'] < 0.5 * plain['metrics']['rmse_m']
    with pytest.raises(ValueError, match='observer_bandwidth'):
        ComputedTorque(observer_bandwidth=-1.0)


def test_the_fitted_response_of_the_nominal_robot_has_the_kinematics_steady_gain():
    r = fit_response(nominal_plant('paper'), seconds=20.0)
    gain = np.linalg.solve(np.eye(3) - r.A, r.B)  # steady body velocity per wheel speed
    J = wheel_matrix(RobotParams().r, RobotParams().L)
    # each row within a quarter of its largest entry (a one-period linear fit of a loop
    # with friction and the drive's bound: the heading's row is 12 % high)
    Jinv = np.linalg.inv(J)
    for row, want in zip(gain, Jinv, strict=True):
        np.testing.assert_allclose(row, want, atol=0.25 * np.abs(want).max())
    assert np.all(np.abs(np.linalg.eigvals(r.A)) < 1.0)  # a stable lag
    assert r.latency == 0 and r.fit_rmse < 0.05


def test_the_mpc_keeps_its_commands_within_the_bound_and_tracks_with_its_preview():
    mpc = VelocityMPC(wheel_speed_max=5.0)
    far = _at([3.0, 0.0, 0.0])
    for _ in range(5):
        cmd = mpc.act(None, np.zeros(6), far)
        assert np.abs(cmd).max() <= 5.0 + 1e-9
    assert np.abs(cmd).max() > 4.9  # pushed to the bound
    task = TaskConfig(task='circle', start='reference', episode_length=10.0)
    spec = PlantSpec('realistic', 'paper', 2)
    mpc_run = evaluate_plants(lambda: make_classical('mpc'), task, 'velocity', spec)
    class NoPreview(VelocityMPC):
        def set_trajectory(self, trajectory, t0=0.0):  # it holds the present reference
            pass

    held_run = evaluate_plants(NoPreview, task, 'velocity', spec)
    for a, b in zip(mpc_run['per_plant'], held_run['per_plant'], strict=True):
        assert a['rmse_m'] < 0.01  # within a centimetre on the truth
        assert a['rmse_m'] < b['rmse_m']  # the preview helps


def test_the_oracle_sees_the_truth_and_the_others_the_estimate():
    seen = []

    class Probe(VelocityMPC):
        def act(self, obs, state, ref):
            seen.append(np.array(state))
            return super().act(obs, state, ref)

    task = TaskConfig(task='circle', start='reference', episode_length=6.0)
    plant = draw_plant(PLANT_EVAL_SEED_MIN)
    out = {}
    # the oracle, the deployable MPC, and the oracle's two halves (`state`)
    for model, state in (('nominal', 'auto'), ('truth', 'auto'), ('nominal', 'truth'),
                         ('truth', 'estimate')):
        seen.clear()
        probe = Probe(model=model, state=state).for_plant(plant)
        run = rollout(probe, task, Plant(realistic=plant,
                                         sim_config=realistic_config(drive_mode='velocity')))
        truth = np.column_stack([run['pose']])
        # the k-th state seen is the (k-1)-th recorded pose (the first is the start)
        gap = np.abs(np.array(seen)[1:len(truth) + 1, :2] - truth[:, :2]).max()
        out[model, state] = gap
    assert out['truth', 'auto'] < 1e-12 and out['nominal', 'truth'] < 1e-12
    assert out['nominal', 'auto'] > 1e-4 and out['truth', 'estimate'] > 1e-4
    with pytest.raises(ValueError, match='state must be one of'):
        VelocityMPC(state='oracle')


def test_controller_files_name_a_controller_and_its_gains(tmp_path):
    good = tmp_path / 'pid.json'
    good.write_text(json.dumps({'controller': 'pid', 'gains': {'kp': 3.0, 'accel_ff': 0.05}}))
    ctrl = controller_from_file(str(good))
    assert isinstance(ctrl, WorldPID) and ctrl.kp == 3.0 and ctrl.accel_ff == 0.05
    for text, says in (('{"controller": "lqr"}', 'a controller file is'),
                       ('not json', 'not a controller file'),
                       ('{"controller": "pid", "gains": {"kq": 1}}', 'kq')):
        bad = tmp_path / 'bad.json'
        bad.write_text(text)
        with pytest.raises(ValueError, match=says):
            controller_from_file(str(bad))


def test_the_shipped_baselines_load_and_name_their_tuning():
    files = sorted(BASELINES.glob('*.json'))
    assert {f.stem for f in files} >= {'pid', 'computed-torque', 'mpc', 'mpc-sysid',
                                       'mpc-oracle', 'mpc-truestate', 'mpc-truemodel'}
    for f in files:
        record = json.loads(f.read_text())
        controller_from_file(str(f))
        tuning = record['tuning']
        assert tuning['tuning_set']['seed_start'] + tuning['tuning_set']['draws_per_base'] \
            <= PLANT_EVAL_SEED_MIN  # tuned on training draws only
        assert len(tuning['candidates']) == tuning['budget']


def test_the_protocol_keeps_to_the_evaluation_seeds():
    refs = protocol.PROTOCOL.references()
    assert [r.name for r in refs[:len(SUITE)]] == [e.name for e in SUITE]
    unseen = [r.trajectory['seed'] for r in refs[len(SUITE):]]
    assert len(unseen) == 20 and min(unseen) >= EVAL_SEED_MIN
    assert not set(unseen) & {e.trajectory.get('seed') for e in SUITE if e.trajectory}
    for spec in protocol.PROTOCOL.plant_sets().values():
        assert spec.seed_start >= PLANT_EVAL_SEED_MIN and spec.draws >= 3
    assert protocol.PROTOCOL.as_dict()['episodes'] == 2 * 10 * 32 * 2 + 2 * 3 * 32


def test_the_verdict_calls_a_margin_inside_the_intervals_a_tie():
    a = summary(np.full(20, 0.010) + np.linspace(0, 1e-3, 20))
    b = summary(np.full(20, 0.013) + np.linspace(0, 1e-3, 20))
    c = summary(np.full(20, 0.0105) + np.linspace(0, 1e-3, 20))
    assert protocol.verdict(a, b) == 'better' and protocol.verdict(b, a) == 'worse'
    assert protocol.verdict(a, c) == 'tie'  # under a millimetre


def test_omni_eval_protocol_runs_and_goes_on_where_it_stopped(tmp_path, capsys):
    out = tmp_path / 'p'
    assert eval_cli.main(['--protocol', '--protocol-size', 'quick', '--policy', 'pid',
                          '--out', str(out)]) == 0
    rows = protocol.read_episodes(out / 'episodes.jsonl')
    assert len(rows) == protocol.QUICK.as_dict()['episodes'] == 8
    assert {r['plant_seed'] for r in rows} == {PLANT_EVAL_SEED_MIN, PLANT_EVAL_SEED_MIN + 1}
    record = json.loads((out / 'protocol.json').read_text())
    med = record['plant_sets']['realistic paper']['rmse_m_summary']['median']
    assert 0.0 < med < 0.05
    assert (out / 'protocol.png').stat().st_size > 0
    assert '| pid |' in (out / 'protocol.md').read_text()
    # an interrupted run: the last job's lines lost, one cut short
    lines = (out / 'episodes.jsonl').read_text().splitlines()
    (out / 'episodes.jsonl').write_text('\n'.join(lines[:-2]) + '\n' + lines[-2][:10])
    capsys.readouterr()
    assert eval_cli.main(['--protocol', '--protocol-size', 'quick', '--policy', 'pid',
                          '--out', str(out)]) == 0
    err = capsys.readouterr().err
    assert err.count('] realistic') == 1  # only the lost job ran again
    again = json.loads((out / 'protocol.json').read_text())
    assert again['plant_sets']['realistic paper']['rmse_m_summary']['median'] == med


def test_omni_eval_protocol_needs_an_out_folder(capsys):
    with pytest.raises(SystemExit):
        eval_cli.main(['--protocol', '--policy', 'pid'])
    assert '--out' in capsys.readouterr().err


def test_a_plant_family_trains_on_training_draws_and_evaluates_on_validation_ones(tmp_path):
    from omni_ddpg_agent.training.settings import TrainSettings
    from omni_ddpg_agent.training.trainer import evaluation_plants, training_plant
    from omni_sim.realistic.effects import PLANT_TRAIN_SEED_END, PLANT_VALIDATION_SEED_START

    s = TrainSettings(task='random', plant_family='both', envs=6, seed=2)
    s.validate()
    plants = training_plant(s)
    assert [p.base for p in plants] == ['paper', 'plausible'] * 3
    assert len({p.seed for p in plants}) == 6
    assert max(p.seed for p in plants) < PLANT_TRAIN_SEED_END
    assert [(p.seed, p.base) for p in evaluation_plants(s)] == [
        (PLANT_VALIDATION_SEED_START, 'paper'), (PLANT_VALIDATION_SEED_START + 1, 'plausible')]
    for bad, says in ((dict(plant_family='mars'), 'plant_family'),
                      (dict(plant_family='paper', domain_randomization=True), 'plant_family'),
                      (dict(residual='pd', residual_base_file='x.json'), 'residual_base_file')):
        with pytest.raises(ValueError, match=says):
            TrainSettings(task='random', **bad).validate()


def test_a_residual_base_takes_a_tuned_pid_file(tmp_path):
    from omni_ddpg_agent.control.residual import Residual
    from omni_ddpg_agent.training.settings import TrainSettings, base_gains

    path = tmp_path / 'pid.json'
    path.write_text(json.dumps({'controller': 'pid', 'gains': {
        'kp': 7.0, 'accel_ff': 0.05, 'anti_windup': True, 'integral_zone': 0.1}}))
    r = Residual.for_robot('pid', 0.05, 0.02, 40.0, gains=base_gains(str(path)))
    base = r.make_base()
    assert (base.kp, base.accel_ff, base.anti_windup, base.integral_zone) == (7.0, 0.05, True,
                                                                             0.1)
    assert Residual.from_meta(r.meta()).base == r.base  # the actor file keeps them
    ct = tmp_path / 'ct.json'
    ct.write_text(json.dumps({'controller': 'computed-torque', 'gains': {}}))
    with pytest.raises(ValueError, match="needs a 'pid'"):
        TrainSettings(task='random', residual='pid', residual_base_file=str(ct)).validate()
