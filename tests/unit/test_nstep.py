"""n-step returns (``--n-step``): the buffer's rows against returns summed by hand, the
target's path against the one-step target, and runs that resume and batch exactly."""

from __future__ import annotations

import copy

import numpy as np
import pytest
import torch
from train_helpers import tiny

from omni_ddpg_agent.learning.config import AgentConfig
from omni_ddpg_agent.learning.ddpg import (
    Agent,
    Batch,
    NStepReplayBuffer,
    ReplayBuffer,
    replay_buffer,
)
from omni_ddpg_agent.training.seed_group import SeedGroup
from omni_ddpg_agent.training.trainer import Trainer

GAMMA, N = 0.9, 3


def _feed(buf, rewards, terminated, truncated):
    """Steps t of robots e, obs = [t, e], next_obs = [t + 1, e] (as the robots' own
    observations would be, an ended episode's last one included)."""
    steps, robots = rewards.shape
    for t in range(steps):
        e = np.arange(robots, dtype=np.float32)
        obs = np.stack([np.full(robots, t, np.float32), e], 1)
        nxt = np.stack([np.full(robots, t + 1, np.float32), e], 1)
        buf.add(obs, np.tile(obs[:, :1], (1, 1)), rewards[t], nxt,
                terminated[t].astype(np.float32), terminated[t] | truncated[t])


def test_each_row_holds_the_discounted_return_to_its_window_or_its_episodes_end():
    rng = np.random.default_rng(0)
    steps, robots = 9, 3
    rewards = rng.standard_normal((steps, robots))
    terminated = np.zeros((steps, robots), bool)
    truncated = np.zeros((steps, robots), bool)
    terminated[3, 1] = True  # robot 1's episode ends at step 3 (no bootstrap)
    truncated[4, 0] = True   # robot 0's at step 4 (bootstraps from the true last obs)
    terminated[5, 2] = truncated[5, 2] = True  # both: terminated wins
    buf = NStepReplayBuffer(100, 2, 1, GAMMA, N)
    _feed(buf, rewards, terminated, truncated)
    ends = terminated | truncated
    expected = {}
    for e in range(robots):
        for t in range(steps):
            m, term = 0, False  # steps in the window, and whether it ends in a termination
            while m < N and t + m < steps:
                m += 1
                if ends[t + m - 1, e]:
                    term = bool(terminated[t + m - 1, e])
                    break
            episode_over = term or ends[t + m - 1, e]
            if m < N and not episode_over:
                continue  # its window is still open: not stored yet
            ret = sum(GAMMA ** k * rewards[t + k, e] for k in range(m))
            expected[(t, e)] = (ret, t + m, 0.0 if term else GAMMA ** m, float(term and m == 1))
    got = {}
    for i in range(buf.size):
        key = (int(buf.obs[i, 0]), int(buf.obs[i, 1]))
        assert key not in got, f'step {key} stored twice'
        assert buf.next_obs[i, 0] == key[0] + 1 and buf.boot_obs[i, 1] == key[1]
        got[key] = (buf.rewards[i], int(buf.boot_obs[i, 0]), buf.discounts[i], buf.dones[i])
    assert got.keys() == expected.keys()
    for key, (ret, boot, disc, done) in expected.items():
        r, b, d, dn = got[key]
        assert r == pytest.approx(ret, rel=1e-6) and b == boot and dn == done, key
        assert d == pytest.approx(disc, rel=1e-6), key
    # a robot that ended restarts its windows: robot 1's steps 4.. come three at a time
    assert (4, 1) in got and got[(4, 1)][1] == 7
    batch = buf.sample(8)
    assert batch.boot_obs.shape == (8, 2) and batch.discounts.shape == (8,)
    assert buf.bytes_per_transition == 4 * (3 * 2 + 1 + 3)


def test_one_step_is_the_plain_buffer_and_a_wrong_shape_or_checkpoint_is_refused():
    assert type(replay_buffer(10, 4, 3, 0.99, 1)) is ReplayBuffer
    buf = replay_buffer(10, 2, 1, GAMMA, N)
    z = np.zeros((2, 2), np.float32)
    buf.add(z, z[:, :1], np.zeros(2), z, np.zeros(2), np.zeros(2, bool))
    with pytest.raises(ValueError, match='one step of each of its 2 robots'):
        buf.add(z[:1], z[:1, :1], np.zeros(1), z[:1], np.zeros(1), np.zeros(1, bool))
    with pytest.raises(ValueError, match='n_step'):
        NStepReplayBuffer(10, 2, 1, GAMMA, 5).load_state_dict(buf.state_dict())
    with pytest.raises(ValueError, match='n_step must be in'):
        AgentConfig(n_step=0)


def test_a_target_with_its_own_discounts_is_the_one_step_target_when_they_are_gamma():
    cfg = AgentConfig(hidden=(32, 32), caps_temporal=0.1, caps_spatial=0.5)
    plain, nstep = Agent(6, 3, cfg, seed=1), Agent(6, 3, cfg, seed=1)
    rng = np.random.default_rng(2)
    for _ in range(5):
        obs, nxt = (torch.from_numpy(rng.standard_normal((64, 6)).astype(np.float32))
                    for _ in range(2))
        act = torch.from_numpy(rng.uniform(-1, 1, (64, 3)).astype(np.float32))
        rew = torch.from_numpy(rng.standard_normal(64).astype(np.float32))
        done = torch.from_numpy((rng.uniform(size=64) < 0.1).astype(np.float32))
        a = plain.update(Batch(obs, act, rew, nxt, done))
        b = nstep.update(Batch(obs, act, rew, nxt, done, nxt.clone(),
                               torch.rsub(done, 1.0).mul_(cfg.gamma)))
        assert a == b
    for x, y in zip(plain.actor.parameters(), nstep.actor.parameters()):
        assert torch.equal(x, y)
    # and a different bootstrap observation gives a different critic
    other = copy.deepcopy(nstep)
    other.update(Batch(obs, act, rew, nxt, done, nxt + 1.0, torch.full_like(done, 0.5)))
    nstep.update(Batch(obs, act, rew, nxt, done, nxt.clone(), torch.full_like(done, 0.5)))
    assert not all(torch.equal(x, y) for x, y in zip(other.qfs.parameters(),
                                                      nstep.qfs.parameters()))


def _params(agent):
    return [p.detach().clone() for m in (agent.actor, agent.qfs) for p in m.parameters()]


def test_an_n_step_run_resumes_exactly_and_batches_as_its_seeds_alone(tmp_path):
    kw = dict(n_step=3, noise='ou', caps_temporal=0.1)
    straight = Trainer(tiny(**kw), tmp_path / 'straight')
    straight.run()
    assert isinstance(straight.buffer, NStepReplayBuffer)
    one_step = Trainer(tiny(noise='ou', caps_temporal=0.1), tmp_path / 'one')
    one_step.run()
    assert not all(torch.equal(x, y) for x, y in zip(_params(straight.agent),
                                                      _params(one_step.agent)))
    # 302 steps of 4 robots with 50-step episodes: each robot has two steps waiting
    first = Trainer(tiny(steps=1208, **kw), tmp_path / 'split')
    first.run()
    resumed = Trainer.resume(tmp_path / 'split', steps=2400)
    assert resumed.buffer.n_step == 3 and (resumed.buffer._t - resumed.buffer._start > 0).any()
    resumed.run()
    assert resumed.global_step == straight.global_step
    assert all(torch.equal(x, y) for x, y in zip(_params(straight.agent),
                                                 _params(resumed.agent)))
    group = SeedGroup.create(tiny(**kw), [0, 5], str(tmp_path / 'g'))
    group.run()
    alone = Trainer(tiny(seed=5, **kw), tmp_path / 'alone5')
    alone.run()
    assert all(torch.equal(x, y) for x, y in zip(_params(alone.agent),
                                                 _params(group.trainers[1].agent)))
    assert all(torch.equal(x, y) for x, y in zip(_params(straight.agent),
                                                 _params(group.trainers[0].agent)))


def test_learning_from_the_first_step_waits_for_the_first_complete_window(tmp_path):
    t = Trainer(tiny(n_step=3, learning_starts=0, steps=400, eval_every=400,
                     checkpoint_every=400), tmp_path / 'run')
    t.run()
    assert t.global_step == 400 and t.agent.updates > 0


@pytest.mark.parametrize('algo', ['ddpg', 'td3'])
def test_the_n_step_update_is_the_textbook_autograd_update(algo):
    """With its own bootstrap observations and discounts the written-out update gives what
    autograd gives (`omni_ddpg_agent.learning.reference`), to float64 rounding."""
    from omni_ddpg_agent.learning.reference import ReferenceLearner
    old = torch.get_default_dtype()
    torch.set_default_dtype(torch.float64)
    try:
        cfg = AgentConfig(algo=algo, hidden=(16, 8), tau=0.1, caps_temporal=0.1,
                          caps_spatial=0.5, caps_sigma=0.3, critic_extra=2, n_step=3)
        agent, ref = Agent(5, 3, cfg, seed=0), ReferenceLearner(5, 3, cfg, seed=0)
        rng = np.random.default_rng(1)
        for _ in range(4):
            batch = Batch(*(torch.as_tensor(v) for v in (
                rng.normal(size=(32, 7)), rng.uniform(-1, 1, (32, 3)), rng.normal(size=32),
                rng.normal(size=(32, 7)), (rng.random(32) < 0.2).astype(float),
                rng.normal(size=(32, 7)), rng.choice([0.0, 0.9, 0.81, 0.729], 32))))
            assert agent.update(batch)['qf_loss'] == pytest.approx(ref.update(batch)['qf_loss'],
                                                                   rel=1e-12)
        for mine, theirs in ((agent.actor, ref.actor), (agent.qfs, ref.qfs)):
            for a, b in zip(mine.parameters(), theirs.parameters()):
                torch.testing.assert_close(a, b, rtol=1e-9, atol=1e-12)
    finally:
        torch.set_default_dtype(old)
