"""Learning and evaluation on the realistic plant (ROS-free): the task observes the
estimator's state and is scored on the truth, resumes exactly, `PlantSpec` keeps the
evaluation seeds apart, `omni-eval --plant` refuses bad input, the bootstrap summary, and
docs/realism.md's effects table is the registry's."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from omni_ddpg_agent.cli import evaluate as eval_cli
from omni_ddpg_agent.control.controllers import make_classical
from omni_ddpg_agent.evaluation.realistic import PlantSpec, summary
from omni_ddpg_agent.evaluation.rollout import Plant, rollout, rollout_plants
from omni_sim.realistic.effects import PLANT_EVAL_SEED_MIN, draw_plant, effects_markdown
from omni_sim.realistic.plant import realistic_config
from omni_sim.tracking import TaskConfig, TrackingVecEnv, observe

ROOT = Path(__file__).resolve().parents[2]


def _env(seed: int = 0) -> TrackingVecEnv:
    plants = [draw_plant(11), draw_plant(12, 'plausible')]
    return TrackingVecEnv(2, TaskConfig(task='circle'), seed=seed, plant=plants)


def test_the_task_observes_the_estimate_and_rewards_the_truth():
    env = _env()
    obs, _ = env.reset()
    action = np.full((2, 3), 0.3)
    for _ in range(60):
        obs, reward, *_ = env.step(action)
    truth = env.sim.state.reshape(2, 6)
    seen = env.seen_state
    assert not np.allclose(seen[:, :2], truth[:, :2], atol=1e-6)  # the estimate, not the truth
    assert np.abs(seen[:, :2] - truth[:, :2]).max() < 0.05  # but near it
    np.testing.assert_array_equal(
        obs, observe(env.task.observation, seen, env.reference(), env.prev_action))


def test_a_resumed_realistic_env_continues_exactly():
    env = _env(seed=3)
    env.reset()
    rng = np.random.default_rng(0)
    actions = rng.uniform(-1, 1, size=(80, 2, 3))
    for a in actions[:40]:
        env.step(a)
    saved = env.state_dict()
    first = [env.step(a)[0].copy() for a in actions[40:]]
    again = _env(seed=99)
    again.reset()
    again.load_state_dict(saved)
    second = [again.step(a)[0].copy() for a in actions[40:]]
    for a, b in zip(first, second, strict=True):
        np.testing.assert_array_equal(a, b)


def test_plant_specs_keep_the_training_seeds_out_of_evaluations():
    with pytest.raises(ValueError, match='for training'):
        PlantSpec(seed_start=PLANT_EVAL_SEED_MIN - 1)
    assert PlantSpec(seed_start=12, allow_training_seeds=True).plants()[0].seed == 12
    seeds = [p.seed for p in PlantSpec(draws=3).plants()]
    assert seeds == [PLANT_EVAL_SEED_MIN + k for k in range(3)]
    with pytest.raises(ValueError, match='plant must be one of'):
        PlantSpec(kind='gazebo')
    with pytest.raises(ValueError, match='plant base'):
        PlantSpec(base='huge')


@pytest.mark.parametrize('text, says', [
    ('plant:\n  realism:\n    mu_static: -1.0\n', 'mu_static'),
    ('plant:\n  realism:\n    warp_drive: 1\n', 'warp_drive'),
    ('plant: [1, 2]\n', 'mapping'),
    (': : :\n', 'not YAML'),
])
def test_omni_eval_refuses_a_bad_plant_file_before_anything_runs(tmp_path, capsys, text, says):
    bad = tmp_path / 'plant.yaml'
    bad.write_text(text)
    out = tmp_path / 'out'
    code = eval_cli.main(['--policy', 'pid', '--task', 'circle', '--plant', 'realistic',
                          '--plant-file', str(bad), '--out', str(out)])
    assert code == 2
    err = capsys.readouterr().err
    assert str(bad) in err and says in err
    assert not out.exists()


def test_omni_eval_refuses_evaluation_on_training_seeds(tmp_path, capsys):
    code = eval_cli.main(['--policy', 'pid', '--task', 'circle', '--plant', 'realistic',
                          '--plant-seed-start', '5', '--out', str(tmp_path / 'out')])
    assert code == 2 and 'for training' in capsys.readouterr().err


def test_the_summary_brackets_its_median_and_90th_percentile():
    v = np.random.default_rng(1).lognormal(size=40)
    s = summary(v)
    assert s['n'] == 40 and s['median'] == pytest.approx(np.median(v))
    assert s['median_ci'][0] <= s['median'] <= s['median_ci'][1]
    assert s['p90_ci'][0] <= s['p90'] <= s['p90_ci'][1]
    assert summary(v) == s  # seeded: the same figures everywhere
    assert summary([]) == {'n': 0}


def test_docs_hold_the_effects_table_of_the_registry():
    assert effects_markdown() in (ROOT / 'docs/realism.md').read_text()


def test_plants_evaluated_as_a_batch_score_what_each_scores_alone():
    # without sensor noise, jitter and a random phase of the pose fixes (one every period)
    # nothing is drawn: the batch must give each plant's own figures to rounding
    quiet = {'gyro_noise': 0.0, 'gyro_bias': 0.0, 'gyro_bias_walk': 0.0, 'accel_noise': 0.0,
             'fix_noise_xy': 0.0, 'fix_noise_yaw': 0.0, 'jitter': 0.0, 'fix_rate': 50.0}
    plants = [draw_plant(21, fixed=quiet), draw_plant(22, 'plausible', fixed=quiet)]
    task = TaskConfig(task='circle', episode_length=4.0)
    config = realistic_config()
    alone = [rollout(make_classical('pid'), task, Plant(sim_config=config, realistic=p),
                     settle=1.0)['metrics'] for p in plants]
    batch = rollout_plants([make_classical('pid'), make_classical('pid')], task, plants,
                           config, settle=1.0)
    for a, b in zip(alone, batch, strict=True):
        for key in ('rmse_m', 'max_error_m', 'estimate_rmse_m', 'episode_return'):
            assert b['metrics'][key] == pytest.approx(a[key], rel=1e-9, abs=1e-12), key
    assert alone[0]['rmse_m'] != pytest.approx(alone[1]['rmse_m'], rel=1e-3)
    with pytest.raises(ValueError, match='one controller per plant'):
        rollout_plants([make_classical('pid')], task, plants, config)


def test_the_estimators_config_reaches_the_filter_of_every_rollout():
    from omni_sim.realistic.estimator import EkfConfig

    jumpy = EkfConfig(position_noise=1.0, heading_noise=1.0)  # follows every pose fix
    env = TrackingVecEnv(2, TaskConfig(task='circle'), plant=draw_plant(31), ekf=jumpy)
    assert env.robots.ekf.config is jumpy
    with pytest.raises(ValueError, match='ekf'):
        TrackingVecEnv(1, TaskConfig(task='circle'), ekf=jumpy)
    # on the circle from its first pose (from the origin, the start's slip would dominate)
    task = TaskConfig(task='circle', episode_length=6.0, start='reference')
    plants = [draw_plant(31), draw_plant(32, 'plausible')]
    config = realistic_config()
    est = {}
    for name, ekf in (('default', None), ('jumpy', jumpy)):
        batch = rollout_plants([make_classical('pid'), make_classical('pid')], task, plants,
                               config, settle=1.0, ekf=ekf)
        alone = rollout(make_classical('pid'), task, Plant(sim_config=config,
                                                           realistic=plants[0], ekf=ekf),
                        settle=1.0)
        est[name] = [b['metrics']['estimate_rmse_m'] for b in batch]
        est[name + ' alone'] = alone['metrics']['estimate_rmse_m']
    # a filter that jumps to every noisy fix is off the truth by more, batched or alone
    assert min(est['jumpy']) > 1.5 * max(est['default'])
    assert est['jumpy alone'] > 1.5 * est['default alone']
