"""K seeds as one batched learner: the batched update equals K lone updates bit for bit,
a seed group trains each seed as it would be trained alone, and resumes exactly."""

from __future__ import annotations

import copy
import csv
import json

import numpy as np
import pytest
import torch
from train_helpers import tiny

from omni_ddpg_agent.cli.train import main as train_main
from omni_ddpg_agent.learning.config import AgentConfig
from omni_ddpg_agent.learning.ddpg import Agent, BatchedAgent, ReplayBuffer, stack_batches
from omni_ddpg_agent.training.seed_group import SeedGroup, seed_folder
from omni_ddpg_agent.training.trainer import Trainer


def _buffers(seeds, obs_size, n=2000):
    out = []
    for s in seeds:
        rng = np.random.default_rng(s)
        b = ReplayBuffer(n, obs_size, 3, seed=s + 2)
        b.add(rng.standard_normal((n, obs_size)).astype(np.float32),
              rng.uniform(-1, 1, (n, 3)).astype(np.float32),
              rng.standard_normal(n).astype(np.float32),
              rng.standard_normal((n, obs_size)).astype(np.float32),
              (rng.random(n) < 0.05).astype(np.float32))
        out.append(b)
    return out


def _equal_states(a: dict, b: dict) -> None:
    assert a.keys() == b.keys()
    for k in a:
        if isinstance(a[k], dict):
            _equal_states(a[k], b[k])
        elif isinstance(a[k], torch.Tensor):
            assert torch.equal(a[k], b[k]), k
        else:
            assert a[k] == b[k], k


CONFIGS = {
    'ddpg': AgentConfig(),
    'td3, global clip, decay': AgentConfig(algo='td3', grad_clip=0.5,
                                           grad_clip_method='global-l2norm', weight_decay=1e-3),
    'caps, penalty, warm-up, per-tensor clip': AgentConfig(
        caps_temporal=0.1, caps_spatial=0.5, caps_sigma=0.01, action_penalty=0.2,
        actor_warmup=5, grad_clip=0.5),
    'privileged critic': AgentConfig(critic_extra=6),
    'odd widths': AgentConfig(algo='td3', hidden=(40, 30)),
}


@pytest.mark.parametrize('name', CONFIGS)
def test_the_batched_learner_equals_its_seeds_alone_bit_for_bit(name):
    cfg, seeds, obs = CONFIGS[name], [3, 4, 5], 14
    lone = [Agent(obs, 3, cfg, seed=s) for s in seeds]
    batched = BatchedAgent([Agent(obs, 3, cfg, seed=s) for s in seeds])
    buffers = _buffers(seeds, obs + cfg.critic_extra)
    twins = copy.deepcopy(buffers)
    for u in range(40):
        stats = u % 10 == 9
        alone = [a.update(b.sample(64), stats=stats) for a, b in zip(lone, buffers)]
        together = batched.updates_per_seed(stack_batches([b.sample(64) for b in twins]),
                                            stats=stats) if stats else None
        if not stats:
            batched.update(stack_batches([b.sample(64) for b in twins]), stats=False)
        else:
            for x, y in zip(alone, together):
                assert x.keys() == y.keys()
                assert all(x[k] == y[k] or (np.isnan(x[k]) and np.isnan(y[k])) for k in x)
    for k, a in enumerate(lone):
        view = batched.seed_view(k)
        _equal_states(a.state_dict(), view.state_dict())
        obs_now = np.random.default_rng(0).standard_normal((5, obs)).astype(np.float32)
        np.testing.assert_array_equal(a.act(obs_now), view.act(obs_now))
        # the learner the batch took over acts with its seed's current weights
        np.testing.assert_array_equal(batched.agents[k].act(obs_now), view.act(obs_now))
    # and back to lone learners that go on as the others do
    for a, back in zip(lone, batched.split()):
        _equal_states(a.state_dict(), back.state_dict())


def test_the_batched_learner_refuses_seeds_that_do_not_fit():
    with pytest.raises(ValueError, match='share their settings'):
        BatchedAgent([Agent(14, 3, AgentConfig(), seed=0),
                      Agent(14, 3, AgentConfig(algo='td3'), seed=1)])
    a, b = Agent(14, 3, AgentConfig(), seed=0), Agent(14, 3, AgentConfig(), seed=1)
    a.update(_buffers([0], 14)[0].sample(16))
    with pytest.raises(ValueError, match='same update'):
        BatchedAgent([a, b])
    with pytest.raises(ValueError, match='at least one'):
        BatchedAgent([])


def _losses(out):
    with open(out / 'scalars.csv') as f:
        return [(r['step'], r['tag'], r['value']) for r in csv.DictReader(f)
                if r['tag'].startswith(('losses/', 'eval/'))]


def _params(agent):
    return [p.detach().clone() for m in (agent.actor, agent.qfs) for p in m.parameters()]


@pytest.mark.parametrize('algo', ['ddpg', 'td3'])
def test_a_group_trains_every_seed_as_it_would_be_trained_alone(tmp_path, algo):
    settings = tiny(algo=algo, noise='ou', caps_temporal=0.1, steps=1600)
    group = SeedGroup.create(settings, [1, 2], str(tmp_path / 'g'))
    summaries = group.run()
    for seed, t, summary in zip((1, 2), group.trainers, summaries):
        assert t.out == seed_folder(str(tmp_path / 'g'), seed)
        alone = Trainer(tiny(algo=algo, noise='ou', caps_temporal=0.1, steps=1600, seed=seed),
                        tmp_path / f'alone{seed}')
        lone_summary = alone.run()
        assert all(torch.equal(x, y) for x, y in zip(_params(alone.agent), _params(t.agent)))
        assert _losses(t.out) == _losses(alone.out) and _losses(t.out)
        timeless = [{k: v for k, v in s['best_eval'].items() if k != 'wall_time_s'}
                    for s in (summary, lone_summary)]
        assert timeless[0] == timeless[1]
        assert summary['steps'] == 1600 and summary['updates'] == lone_summary['updates']
        assert (t.out / 'actor.pt').exists() and (t.out / 'checkpoint.pt').exists()
    # the seeds differ from each other
    a, b = (_params(t.agent) for t in group.trainers)
    assert not all(torch.equal(x, y) for x, y in zip(a, b))


def test_a_resumed_group_continues_exactly_and_catches_a_lagging_seed_up(tmp_path):
    every = dict(eval_every=400, checkpoint_every=400)  # learning starts at 400 steps
    straight = SeedGroup.create(tiny(steps=1200, **every), [0, 1, 2], str(tmp_path / 'straight'))
    straight.run()
    split = SeedGroup.create(tiny(steps=400, **every), [0, 1, 2], str(tmp_path / 'split'))
    split.run()
    # seed 2 went on alone to 800 steps (as if a kill came between the seeds' checkpoints)
    Trainer.resume(seed_folder(str(tmp_path / 'split'), 2), steps=800).run()
    resumed = SeedGroup.resume([seed_folder(str(tmp_path / 'split'), s) for s in (0, 1, 2)],
                               steps=1200)
    assert [t.global_step for t in resumed.trainers] == [400, 400, 800]
    resumed.run()
    for a, b in zip(straight.trainers, resumed.trainers):
        assert b.global_step == a.global_step == 1200
        assert all(torch.equal(x, y) for x, y in zip(_params(a.agent), _params(b.agent)))
        assert a.agent.updates == b.agent.updates


def test_seeds_that_meet_their_stop_criterion_leave_the_group(tmp_path):
    group = SeedGroup.create(tiny(stop_threshold=10.0, stop_window=1, steps=4000), [0, 1],
                             str(tmp_path / 'g'))
    summaries = group.run()
    assert all(s['steps'] == 800 and 'stop criterion' in s['stop_reason'] for s in summaries)
    assert group.batch is None


def test_a_group_refuses_seeds_of_different_recipes(tmp_path):
    a = Trainer(tiny(seed=0), tmp_path / 'a')
    b = Trainer(tiny(seed=1, batch_size=16), tmp_path / 'b')
    with pytest.raises(ValueError, match='batch_size'):
        SeedGroup([a, b])
    with pytest.raises(ValueError, match='must differ'):
        SeedGroup([a, Trainer(tiny(seed=0), tmp_path / 'c')])


def test_omni_train_seeds_trains_and_resumes_the_seeds_in_their_folders(tmp_path, capsys):
    out = tmp_path / 'run'
    flags = ['--task', 'circle', '--envs', '4', '--learning-starts', '400', '--batch-size',
             '32', '--hidden', '16', '16', '--eval-every', '400', '--checkpoint-every', '400',
             '--episode-length', '1', '--no-progress', '--out', str(out)]
    assert train_main([*flags, '--steps', '400', '--seeds', '0', '1']) == 0
    lines = [json.loads(x) for x in capsys.readouterr().out.splitlines() if x.startswith('{')]
    assert [x['seed'] for x in lines] == [0, 1] and all(x['steps'] == 400 for x in lines)
    for seed in (0, 1):
        folder = seed_folder(str(out), seed)
        assert json.loads((folder / 'settings.json').read_text())['seed'] == seed
        assert json.loads((folder / 'summary.json').read_text())['steps'] == 400
    assert train_main([*flags, '--steps', '400', '--seeds', '0', '1']) == 2  # already there
    assert 'already holds a run' in capsys.readouterr().err
    assert train_main(['--resume', str(seed_folder(str(out), 0)),
                       str(seed_folder(str(out), 1)), '--steps', '800']) == 0
    assert 'resuming 2 seeds' in capsys.readouterr().err
    assert all(json.loads((seed_folder(str(out), s) / 'summary.json').read_text())['steps']
               == 800 for s in (0, 1))
    assert train_main([*flags, '--steps', '400', '--seed', '3', '--seeds', '4']) == 2
    assert 'not both' in capsys.readouterr().err
