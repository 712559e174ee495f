"""The trainer's modules: the private torch calls of the fast update (`kernels`), the
settings (one source of truth, the command line), the checkpoint and the run logs."""

from __future__ import annotations

import json
import subprocess
import sys
from dataclasses import fields
from pathlib import Path

import numpy as np
import pytest
import torch
import train_helpers

from omni_ddpg_agent.actors.torch_actor import safe_load
from omni_ddpg_agent.learning import kernels
from omni_ddpg_agent.learning.config import AgentConfig
from omni_ddpg_agent.training.checkpoint import pack, trim_logs, unpack
from omni_ddpg_agent.training.settings import AGENT_FIELDS, TrainSettings, build_parser
from omni_ddpg_agent.training.trainer import Trainer

POLICIES = Path(__file__).resolve().parents[2] / 'ros_ws' / 'src' / 'omni_ddpg_agent' / 'policies'


def tiny(**kw) -> TrainSettings:
    return train_helpers.tiny(**{'steps': 800, **kw})


# --- the private torch calls -----------------------------------------------------------------

def test_the_private_torch_calls_are_those_checked_with_torch_2_13_0():
    """The fast update calls torch._fused_adam_, aten.threshold_backward, aten.tanh_backward,
    torch._foreach_norm, _foreach_mul_ and _foreach_lerp_, checked with torch 2.13.0. A torch
    that lacks one or changed its signature fails here (the update then runs the public
    equivalents, see kernels.py); a change of what they compute fails
    test_update_matches_the_autograd_update."""
    assert kernels.CHECKED_TORCH == '2.13.0'
    found = kernels.problems()
    assert not found, (
        "the fast update's private torch calls were checked with torch "
        f'{kernels.CHECKED_TORCH}; torch {torch.__version__} differs: {"; ".join(found)}. '
        'Check the new signatures in omni_ddpg_agent/kernels.py, update SCHEMAS and '
        'CHECKED_TORCH, and run tests/unit/test_ddpg.py::test_update_matches_the_autograd_update.')
    assert kernels.FELL_BACK == () and kernels.fused_adam_ is not None
    assert kernels.relu_backward is torch.ops.aten.threshold_backward.default


def test_a_changed_schema_is_reported():
    schemas = dict(kernels.SCHEMAS)
    try:
        kernels.SCHEMAS['tanh_backward.default'] += ' '
        kernels.SCHEMAS['_foreach_nothing.Scalar'] = 'aten::_foreach_nothing() -> ()'
        found = kernels.problems()
    finally:
        kernels.SCHEMAS.clear()
        kernels.SCHEMAS.update(schemas)
    assert len(found) == 2
    assert found[0].startswith('aten.tanh_backward.default changed: aten::tanh_backward(')
    assert found[1] == 'aten._foreach_nothing.Scalar is missing'


def test_the_public_twins_compute_what_the_private_calls_compute():
    g = torch.Generator().manual_seed(0)
    grad = torch.randn(64, 16, generator=g, dtype=torch.float64)
    relu_out = torch.randn(64, 16, generator=g, dtype=torch.float64).relu_()
    tanh_out = torch.randn(64, 3, generator=g, dtype=torch.float64).tanh_()
    assert torch.equal(kernels.plain_relu_backward(grad, relu_out, 0.0),
                       torch.ops.aten.threshold_backward.default(grad, relu_out, 0.0))
    torch.testing.assert_close(kernels.plain_tanh_backward(grad[:, :3], tanh_out),
                               torch.ops.aten.tanh_backward.default(grad[:, :3], tanh_out),
                               rtol=1e-14, atol=1e-16)  # a few float64 roundings
    tensors = [torch.randn(n, generator=g, dtype=torch.float64) for n in (5, 17, 1)]
    for a, b in zip(kernels.plain_foreach_norm(tensors), torch._foreach_norm(tensors)):
        torch.testing.assert_close(a, b, rtol=1e-15, atol=0.0)
    scales = [torch.tensor(s, dtype=torch.float64) for s in (0.5, 2.0, -1.0)]
    mine, theirs = [t.clone() for t in tensors], [t.clone() for t in tensors]
    kernels.plain_foreach_mul_(mine, scales)
    torch._foreach_mul_(theirs, scales)
    assert all(torch.equal(a, b) for a, b in zip(mine, theirs))
    sources = [torch.randn(t.shape, generator=g, dtype=torch.float64) for t in tensors]
    kernels.plain_foreach_lerp_(mine, sources, 0.1)
    torch._foreach_lerp_(theirs, sources, 0.1)
    for a, b in zip(mine, theirs):
        torch.testing.assert_close(a, b, rtol=1e-15, atol=1e-17)


_WITHOUT_TWO_PRIVATE_CALLS = """
import json, sys, warnings
import torch
torch.optim.Adam([torch.zeros(1, requires_grad=True)])  # torch's own imports, before faking

class Changed:  # tanh_backward with another signature
    class default:
        _schema = 'aten::tanh_backward(Tensor grad_output, Tensor output, int new) -> Tensor'

class Missing:  # no _fused_adam_ at all
    pass

torch.ops.aten.tanh_backward = Changed
torch.ops.aten._fused_adam_ = Missing
with warnings.catch_warnings(record=True) as caught:
    warnings.simplefilter('always')
    from omni_ddpg_agent.learning import kernels
from omni_ddpg_agent.learning.ddpg import Agent
from omni_ddpg_agent.learning.config import AgentConfig
from omni_ddpg_agent.learning.reference import ReferenceLearner
torch.set_default_dtype(torch.float64)
cfg = AgentConfig(algo='td3', hidden=(16, 8), tau=0.1, grad_clip=0.05)
agent, ref = Agent(5, 3, cfg, seed=0), ReferenceLearner(5, 3, cfg, seed=0)
g = torch.Generator().manual_seed(1)
for _ in range(4):
    batch = (torch.randn(32, 5, generator=g), torch.rand(32, 3, generator=g) * 2 - 1,
             torch.randn(32, generator=g), torch.randn(32, 5, generator=g), torch.zeros(32))
    agent.update(batch)
    ref.update(batch)
diff = max(float((a - b).abs().max()) for a, b in zip(agent.actor.parameters(),
                                                      ref.actor.parameters()))
json.dump({'fell_back': list(kernels.FELL_BACK), 'fused': agent.critic_optimizer.fused,
           'tanh_is_twin': kernels.tanh_backward is kernels.plain_tanh_backward,
           'warnings': [str(w.message) for w in caught], 'max_diff': diff}, sys.stdout)
"""


def test_without_the_checked_private_calls_the_update_runs_their_public_twins():
    """A torch whose tanh_backward changed signature and that lacks _fused_adam_ (faked
    in a subprocess): one warning names both, the update uses the public equivalents and
    still equals the textbook update."""
    proc = subprocess.run([sys.executable, '-c', _WITHOUT_TWO_PRIVATE_CALLS],
                          capture_output=True, text=True, timeout=120)
    assert proc.returncode == 0, proc.stderr
    out = json.loads(proc.stdout)
    assert out['fell_back'] == ['_fused_adam_.default', 'tanh_backward.default']
    assert out['fused'] is False and out['tanh_is_twin'] is True
    assert len(out['warnings']) == 1 and '_fused_adam_.default' in out['warnings'][0]
    assert f'torch {kernels.CHECKED_TORCH}' in out['warnings'][0]
    assert out['max_diff'] < 1e-12


# --- settings ----------------------------------------------------------------------------------

def test_the_learner_settings_are_defined_once():
    """TrainSettings is AgentConfig plus the run's fields: same names, same defaults, and
    agent_config() hands every learner field through."""
    agent_fields = {f.name: f.default for f in fields(AgentConfig)}
    train_fields = {f.name: f.default for f in fields(TrainSettings)}
    assert set(agent_fields) == AGENT_FIELDS and AGENT_FIELDS < set(train_fields)
    assert {k: train_fields[k] for k in agent_fields} == agent_fields
    changed = {'algo': 'td3', 'hidden': (32, 16), 'gamma': 0.9, 'tau': 0.02, 'actor_lr': 3e-4,
               'critic_lr': 2e-4, 'weight_decay': 1e-4, 'grad_clip': 0.5,
               'grad_clip_method': 'global-l2norm', 'policy_delay': 3, 'target_noise': 0.1,
               'target_noise_clip': 0.3, 'caps_temporal': 0.1, 'caps_spatial': 0.2,
               'caps_sigma': 0.1, 'action_penalty': 0.05, 'actor_warmup': 100,
               'actor_zero_init': True, 'critic_extra': 6, 'n_step': 3}
    assert set(changed) == AGENT_FIELDS
    # (a privileged critic needs a realistic plant, a run field)
    assert TrainSettings(**changed, plant_family='plausible').agent_config() == \
        AgentConfig(**changed)
    assert TrainSettings(algo='td3').resolved_policy_delay == 2
    assert TrainSettings(algo='ddpg').agent_config().resolved_policy_delay == 1
    with pytest.raises(ValueError, match='tau'):
        TrainSettings(tau=0.0)


@pytest.mark.parametrize('bad, message', [
    (dict(actor_lr=-1e-3), 'actor_lr must be positive'),
    (dict(critic_lr=0.0), 'critic_lr must be positive'),
    (dict(weight_decay=-1e-5), 'weight_decay'),
    (dict(reward_weights='{"w_pos": -1}'), 'w_pos must be a number >= 0'),
    (dict(reward_weights='{"w_speed": 1}'), r"unknown \['w_speed'\]"),
    (dict(reward_weights='{"e0": 0}'), 'e0 must be positive'),
    (dict(reward_weights='[1, 2]'), 'reward_weights must be a mapping'),
    (dict(reward_weights='{"w_heading": 1}', reward='r2'), "the 'tracking' reward's"),
    (dict(lr_schedule='cosine'), 'lr_schedule must be one of'),
])
def test_a_setting_out_of_range_is_refused_naming_it(bad, message):
    with pytest.raises(ValueError, match=message):
        TrainSettings(**bad)


def test_reward_weights_change_the_training_reward_and_are_recorded():
    """A zero heading weight leaves a pure heading error unpunished; the default does not."""
    from omni_ddpg_agent.training.trainer import task_config
    from omni_sim.tracking import step_reward
    from omni_sim.trajectories import RefSample
    state = np.array([[0.0, 0.0, 0.3, 0.0, 0.0, 0.0]])  # on the reference's point, 0.3 rad off
    ref = RefSample(np.zeros((1, 3)), np.zeros((1, 3)), np.zeros((1, 3)))
    still = np.zeros((1, 3))
    rewards = {}
    for text in ('', '{"w_heading": 0, "w_heading_log": 0}'):
        s = TrainSettings(reward_weights=text)
        rewards[text] = float(step_reward(task_config(s), state, ref, still, still)[0][0])
        assert TrainSettings.from_dict(s.to_dict()) == s
        assert ('reward_weights' in s.to_dict()) == bool(text)
    assert rewards[''] < -0.5 and rewards['{"w_heading": 0, "w_heading_log": 0}'] == 0.0

def test_a_linear_learning_rate_schedule_ends_at_zero_and_is_recorded_only_when_on(tmp_path):
    """Both learning rates fall with the steps left: at the run's last step they are 0 (a
    constant run keeps its own), and the two runs of one seed learn different actors."""
    params = {}
    for schedule in ('constant', 'linear'):
        s = tiny(lr_schedule=schedule, actor_lr=2e-3, critic_lr=1e-3)
        t = Trainer(s, tmp_path / schedule)
        t.run()
        lrs = t.agent.actor_optimizer.lr, t.agent.critic_optimizer.lr
        assert lrs == ((2e-3, 1e-3) if schedule == 'constant' else (0.0, 0.0))
        params[schedule] = torch.cat([p.flatten() for p in t.agent.actor.parameters()])
        assert TrainSettings.from_dict(s.to_dict()) == s
        assert ('lr_schedule' in s.to_dict()) == (schedule == 'linear')
    assert not torch.equal(params['constant'], params['linear'])


def test_help_documents_every_flag_and_prints_each_default_once():
    text = build_parser('omni-train', '').format_help()
    names = [f.name for f in fields(TrainSettings)]
    assert 'default: None' not in text
    assert ' '.join(text.split()).count('(default: ') == len(names)
    for name in ('task', 'algo', 'preset', 'seed', 'steps', 'envs', 'out', 'hidden', 'gamma',
                 'tau', 'actor_lr', 'critic_lr', 'weight_decay', 'grad_clip',
                 'grad_clip_method', 'batch_size', 'buffer_size', 'learning_starts',
                 'updates_per_step', 'noise', 'noise_sigma', 'noise_theta', 'noise_ts',
                 'policy_delay', 'target_noise', 'target_noise_clip', 'observation', 'reward',
                 'episode_length', 'init_pose_noise', 'eval_every', 'settle', 'stop_metric',
                 'stop_threshold', 'stop_window', 'checkpoint_every', 'max_minutes',
                 'threads'):  # the flags omni-train has always had
        assert name in names
        assert f'--{name.replace("_", "-")} ' in text, name
    assert '--no-flush-denormals' in text and '--no-progress' in text
    assert 'the learner (DDPG/TD3)' in text and 'every step' not in text
    assert 'targets move this fraction' in ' '.join(text.split())


# --- checkpoint and logs -----------------------------------------------------------------------

def test_a_checkpoint_before_the_logs_are_opened_has_its_wall_time(tmp_path):
    t = Trainer(tiny(), tmp_path / 'run')
    t.checkpoint()  # the logs were never opened
    saved = float(safe_load(tmp_path / 'run' / 'checkpoint.pt')['wall_time'])
    assert 0.0 <= saved <= t.wall_time()
    resumed = Trainer.resume(tmp_path / 'run')
    assert resumed.wall_before == saved and resumed.wall_time() >= saved
    with pytest.raises(RuntimeError, match='open_logs'):
        resumed.log('charts/x', 1.0)


def test_pack_round_trips_arrays_in_nested_state():
    state = {'a': np.arange(6.0).reshape(2, 3)[:, ::2], 'b': [np.int64(3), (np.ones(2), 'x')],
             'c': {'d': np.zeros(0, dtype=np.uint32)}, 'e': 1.5}
    packed = pack(state)
    assert isinstance(packed['a']['__ndarray__'], torch.Tensor)
    back = unpack(packed)
    np.testing.assert_array_equal(back['a'], state['a'])
    assert back['b'][0] == 3 and back['b'][1][1] == 'x' and isinstance(back['b'][1], tuple)
    assert back['c']['d'].dtype == np.uint32 and back['e'] == 1.5


def test_trimming_the_logs_keeps_the_rows_up_to_the_checkpoint(tmp_path):
    rows = ['step,wall_time_s,tag,value\n'] + [f'{s},0.1,charts/x,1\n' for s in (100, 200, 300)]
    (tmp_path / 'scalars.csv').write_text(''.join(rows))
    (tmp_path / 'eval.jsonl').write_text(''.join(json.dumps({'step': s, 'rmse_m': 0.1}) + '\n'
                                                 for s in (100, 200, 300)))
    trim_logs(tmp_path, 200)
    assert (tmp_path / 'scalars.csv').read_text() == ''.join(rows[:3])
    assert [json.loads(ln)['step'] for ln in
            (tmp_path / 'eval.jsonl').read_text().splitlines()] == [100, 200]


def test_the_progress_bar_shows_one_step_rate(tmp_path, capsys):
    """The bar showed two rates: tqdm's own (step/s) and one more in its postfix (steps/s
    since the last evaluation), which disagreed. One rate, the bar's; the postfix holds the
    return and the evaluation."""
    trainer = Trainer(tiny(progress=True), tmp_path / 'run')
    trainer.run()
    bar = capsys.readouterr().err.replace('\r', '\n').splitlines()
    shown = [line for line in bar if 'eval rmse' in line]
    assert shown, bar[-3:]
    assert all(line.count('/s') == 1 and 'step/s' in line for line in shown), shown[-1]


def test_a_fine_tune_starts_from_the_actor_it_is_given_and_never_ships_worse(tmp_path):
    """init_actor: the new run's actor starts with the file's weights (evaluated at step 0
    with the file's own score), explores from it, and its best actor is the start where
    nothing beat it; a file of another kind of run is refused, naming what differs;
    actor_warmup holds the actor still while the critic learns its values."""
    import torch

    from omni_ddpg_agent.actors.torch_actor import ActorPolicy
    from omni_ddpg_agent.training.trainer import Trainer

    first = Trainer(tiny(residual='pid', residual_scale=0.05), tmp_path / 'a')
    first.run()
    start = ActorPolicy(tmp_path / 'a' / 'actor.pt')
    s = tiny(residual='pid', residual_scale=0.05, init_actor=str(tmp_path / 'a' / 'actor.pt'),
             steps=800, learning_starts=400, actor_warmup=10_000, seed=5)
    tuned = Trainer(s, tmp_path / 'b')
    for a, b in zip(tuned.agent.actor.parameters(), start.actor.parameters(), strict=True):
        assert torch.equal(a, b)
    assert not (tuned.explore(tuned.obs) == tuned.explore(tuned.obs)).all()  # noise, no uniform
    tuned.run()
    evals = [json.loads(line)
             for line in (tmp_path / 'b' / 'eval.jsonl').read_text().splitlines()]
    assert evals[0]['step'] == 0
    assert evals[0]['rmse_m'] == pytest.approx(first.best_rmse, rel=1e-9)
    # the actor never moved (warm-up longer than the run): the best is the start's weights
    kept = ActorPolicy(tmp_path / 'b' / 'actor.pt')
    for a, b in zip(kept.actor.parameters(), start.actor.parameters(), strict=True):
        assert torch.equal(a, b)
    assert tuned.agent.updates > 0
    with pytest.raises(ValueError, match=r'not an actor of this run: residual'):
        Trainer(tiny(init_actor=str(tmp_path / 'a' / 'actor.pt')), tmp_path / 'c')


def test_a_zero_initialised_residual_actor_starts_as_its_base_alone(tmp_path):
    """actor_zero_init: the new actor outputs 0 for any observation, so the residual
    controller is its base; the run evaluates it at step 0, and two seeds (different hidden
    weights) score the same there; training then moves it."""
    import numpy as np

    from omni_ddpg_agent.training.trainer import Trainer

    runs = []
    for seed in (0, 1):
        t = Trainer(tiny(residual='pid', residual_scale=0.05, actor_zero_init=True, seed=seed),
                    tmp_path / f's{seed}')
        obs = np.random.default_rng(seed).normal(size=(5, t.obs.shape[1])).astype(np.float32)
        assert not t.agent.act(obs).any()
        t.run()
        runs.append([json.loads(line) for line in
                     (tmp_path / f's{seed}' / 'eval.jsonl').read_text().splitlines()])
        assert t.agent.act(obs).any()  # learning moved it
    assert runs[0][0]['step'] == runs[1][0]['step'] == 0
    assert runs[0][0]['rmse_m'] == pytest.approx(runs[1][0]['rmse_m'], rel=1e-12)
    assert runs[0][-1]['rmse_m'] != runs[0][0]['rmse_m']


def test_a_privileged_critic_sees_the_estimators_error_and_the_actor_does_not(tmp_path):
    """critic_extra: the buffer holds the actor's observation followed by the estimator's
    error (TrackingVecEnv.privileged, also at an episode's end), the critic takes both and
    the actor only its own; a setting without a realistic plant is refused."""
    import numpy as np

    from omni_ddpg_agent.actors.torch_actor import ActorPolicy
    from omni_ddpg_agent.training.trainer import Trainer
    from omni_sim.tracking import PRIVILEGED_SIZE

    s = tiny(task='random', plant_family='plausible', residual='pid', residual_scale=0.05,
             envs=2, steps=400, learning_starts=100, eval_every=400, episode_length=0.2,
             critic_extra=PRIVILEGED_SIZE)
    t = Trainer(s, tmp_path / 'p')
    n = t.env.obs_size
    assert t.buffer.obs_size == n + PRIVILEGED_SIZE
    assert t.agent.actor.net[0].in_features == n
    assert t.agent.qfs[0].net[0].in_features == n + PRIVILEGED_SIZE + 3
    t.open_logs()
    for _ in range(25):  # 10 periods an episode: two episode ends per robot
        before = t.base_env.privileged()
        row, obs = t.buffer.pos, t.obs.copy()
        t.step()
        stored = t.buffer.data[row:row + 2]
        np.testing.assert_array_equal(stored[:, :n], obs)
        np.testing.assert_array_equal(stored[:, n:n + PRIVILEGED_SIZE], before)
    cols = t.buffer._cols['next_obs']
    nxt = t.buffer.data[:t.buffer.size, cols][:, n:]
    assert np.abs(nxt).max() > 0.0  # the estimator does err
    assert np.isfinite(nxt).all()
    t.close_logs()
    # at an episode's end the next row holds the error there, not the restarted robot's
    env = t.base_env
    while True:
        _, _, term, trunc, info = env.step(np.zeros((2, 3)))
        if (term | trunc).any():
            break
    assert info['final_privileged'].shape == (len(info['done_idx']), PRIVILEGED_SIZE)
    assert np.abs(info['final_privileged']).max() > 0.0
    Trainer(s, tmp_path / 'q').run()
    assert ActorPolicy(tmp_path / 'q' / 'actor.pt').obs_size == n
    with pytest.raises(ValueError, match='needs a realistic plant'):
        tiny(critic_extra=PRIVILEGED_SIZE)
    with pytest.raises(ValueError, match='critic_extra must be 0 or 6'):
        tiny(plant_family='plausible', critic_extra=3)
