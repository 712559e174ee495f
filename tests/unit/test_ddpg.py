"""The DDPG/TD3 core, the trainer (checkpoints, resume, determinism) and the policy files."""

from __future__ import annotations

import csv
import json
import math
import os
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
import torch
from train_helpers import tiny

from omni_ddpg_agent.actors.record import PolicyFileError
from omni_ddpg_agent.actors.torch_actor import ActorPolicy, safe_load
from omni_ddpg_agent.cli.train import main as train_main
from omni_ddpg_agent.learning import kernels
from omni_ddpg_agent.learning.config import AgentConfig
from omni_ddpg_agent.learning.ddpg import (
    ALIGN,
    Agent,
    GaussianNoise,
    OrnsteinUhlenbeckNoise,
    ReplayBuffer,
)
from omni_ddpg_agent.training import run_log
from omni_ddpg_agent.training.settings import PRESETS, build_parser, settings_from_args
from omni_ddpg_agent.training.trainer import Trainer, configure_torch


def actor_params(agent: Agent) -> list[torch.Tensor]:
    return [p.detach().clone() for p in agent.actor.parameters()]


# --- pieces ---------------------------------------------------------------------------------

def test_replay_buffer_is_preallocated_wraps_and_round_trips():
    buf = ReplayBuffer(10, obs_size=14, act_size=3, seed=0)
    assert buf.bytes_per_transition == 4 * (2 * 14 + 3 + 2) == 132
    assert buf.nbytes == 10 * buf.bytes_per_transition
    for k in range(3):
        n = 4
        obs = np.full((n, 14), k, dtype=np.float32)
        buf.add(obs, np.zeros((n, 3)), np.full(n, k), obs + 1, np.zeros(n))
    assert buf.size == 10 and buf.pos == 2
    assert buf.obs[0, 0] == 2 and buf.obs[2, 0] == 0  # the oldest were overwritten
    batch = buf.sample(5)
    assert batch.obs.shape == (5, 14) and batch.obs.dtype == torch.float32
    copy = ReplayBuffer(10, 14, 3)
    copy.load_state_dict(buf.state_dict())
    np.testing.assert_array_equal(copy.obs, buf.obs)
    np.testing.assert_array_equal(copy.sample(5).obs, buf.sample(5).obs)


def test_ou_noise_follows_matlabs_update():
    ou = OrnsteinUhlenbeckNoise((2,), sigma=0.3, theta=0.15, ts=0.1, mu=0.5, seed=4)
    rng = np.random.default_rng(4)
    v = np.full(2, 0.5)
    for _ in range(5):
        v = v + 0.15 * (0.5 - v) * 0.1 + 0.3 * math.sqrt(0.1) * rng.standard_normal(2)
        np.testing.assert_allclose(ou(), v)
    ou.reset()
    np.testing.assert_array_equal(ou.value, [0.5, 0.5])
    # theta = 1, Ts = 1 (the paper): uncorrelated N(0, sigma^2)
    g = GaussianNoise((20000,), sigma=0.1, seed=0)
    a, b = g(), g()
    assert abs(a.std() - 0.1) < 0.003 and abs(np.corrcoef(a, b)[0, 1]) < 0.03


def test_soft_update_weight_decay_and_clipping():
    cfg = AgentConfig(tau=0.1, weight_decay=1e-3, grad_clip=0.5, hidden=(8,))
    agent = Agent(4, 3, cfg, seed=0)
    source = [p.detach().clone() for p in agent.actor.parameters()]
    with torch.no_grad():
        for p in agent.actor_target.parameters():
            p.zero_()
    agent._soft_update()
    for t, s in zip(agent.actor_target.parameters(), source):
        torch.testing.assert_close(t, 0.1 * s)
    # the modules' parameters are views of the flat tensors, each at an aligned offset,
    # weight decay on weights only, the gaps between them zero
    flat = agent.actor_params
    assert all(p.data_ptr() >= flat.flat.data_ptr() for p in agent.actor.parameters())
    assert flat.size == sum(p.numel() for p in agent.actor.parameters())
    assert flat.flat.numel() % ALIGN == 0 and flat.flat.numel() > flat.size
    used = torch.zeros(flat.flat.numel(), dtype=torch.bool)
    for p in agent.actor.parameters():
        lo = (p.data_ptr() - flat.flat.data_ptr()) // 4
        assert lo % ALIGN == 0
        used[lo:lo + p.numel()] = True
        assert torch.all(flat.decay[lo:lo + p.numel()] == (1e-3 if p.dim() == 2 else 0.0))
    assert torch.all(flat.flat[~used] == 0.0) and torch.all(flat.decay[~used] == 0.0)
    torch.testing.assert_close(flat.pack(flat.flat),
                               torch.cat([p.reshape(-1) for p in agent.actor.parameters()]))
    for g in flat.grads:
        g.fill_(10.0)
    agent._clip(flat)  # per tensor (MATLAB's l2norm)
    assert all(abs(float(g.norm()) - 0.5) < 1e-5 for g in flat.grads)
    agent.config.grad_clip_method = 'global-l2norm'
    for g in flat.grads:
        g.fill_(10.0)
    agent._clip(flat)
    assert abs(float(flat.grad.norm()) - 0.5) < 1e-5


@pytest.mark.parametrize('algo,clip,method,wd,caps', [
    ('ddpg', 0.0, 'l2norm', 0.0, (0.0, 0.0, 0.0)), ('ddpg', 0.05, 'l2norm', 1e-3, (0.0, 0.0, 0.0)),
    ('td3', 0.05, 'global-l2norm', 1e-2, (0.0, 0.0, 0.0)),
    ('td3', 0.0, 'l2norm', 0.0, (0.0, 0.0, 0.0)), ('ddpg', 0.0, 'l2norm', 0.0, (0.3, 0.0, 0.0)),
    ('ddpg', 0.05, 'l2norm', 1e-3, (0.0, 0.5, 0.0)), ('td3', 0.0, 'l2norm', 0.0, (0.3, 0.5, 0.0)),
    ('ddpg', 0.0, 'global-l2norm', 0.0, (2.0, 1.0, 0.0)),
    ('ddpg', 0.0, 'l2norm', 0.0, (0.0, 0.0, 0.5)), ('td3', 0.05, 'l2norm', 0.0, (0.3, 0.5, 2.0))])
@pytest.mark.parametrize('fused', [True, False], ids=['fused-adam', 'adam-in-seven-calls'])
@pytest.mark.parametrize('extra,warmup', [(0, 0), (2, 2)], ids=['symmetric', 'privileged'])
def test_update_matches_the_autograd_update(algo, clip, method, wd, caps, fused, extra,
                                            warmup):
    """The written-out forward/backward passes, flat Adam (the fused kernel and the
    fallback) and flat soft update give what autograd and torch.optim.Adam give
    (`omni_ddpg_agent.learning.reference`), to float64 rounding, over several updates; also with
    the CAPS smoothness terms and the action penalty (temporal, spatial and penalty weights
    ``caps``) in the actor loss; and with ``extra`` privileged columns that only the critic
    sees (the actor's first update after ``warmup`` critic updates)."""
    from omni_ddpg_agent.learning.ddpg import FlatAdam
    from omni_ddpg_agent.learning.reference import ReferenceLearner
    old = torch.get_default_dtype()
    torch.set_default_dtype(torch.float64)
    try:
        cfg = AgentConfig(algo=algo, hidden=(16, 8), tau=0.1, weight_decay=wd, grad_clip=clip,
                          grad_clip_method=method, caps_temporal=caps[0],
                          caps_spatial=caps[1], caps_sigma=0.3, action_penalty=caps[2],
                          critic_extra=extra, actor_warmup=warmup)
        assert cfg.resolved_policy_delay == (2 if algo == 'td3' else 1)
        agent = Agent(5, 3, cfg, seed=0)
        assert agent.critic_optimizer.fused == (kernels.fused_adam_ is not None)
        agent.actor_optimizer = FlatAdam(agent.actor_params, cfg.actor_lr, fused=fused)
        agent.critic_optimizer = FlatAdam(agent.critic_params, cfg.critic_lr, fused=fused)
        ref = ReferenceLearner(5, 3, cfg, seed=0)

        def pairs():
            return ((agent.actor, ref.actor), (agent.actor_target, ref.actor_target),
                    (agent.qfs, ref.qfs), (agent.qf_targets, ref.qf_targets))
        for mine, theirs in pairs():  # the same seed builds the same networks
            assert all(torch.equal(a, b) for a, b in zip(mine.parameters(),
                                                         theirs.parameters()))
        rng = np.random.default_rng(1)
        for _ in range(5):
            batch = tuple(torch.as_tensor(v) for v in (
                rng.normal(size=(32, 5 + extra)), rng.uniform(-1, 1, (32, 3)),
                rng.normal(size=32), rng.normal(size=(32, 5 + extra)),
                (rng.random(32) < 0.2).astype(float)))
            ref_out = ref.update(batch)
            out = agent.update(batch)
            assert out['qf_loss'] == pytest.approx(ref_out['qf_loss'], rel=1e-12)
            if 'actor_loss' in ref_out:  # the actor's step, with its smoothness and penalty
                assert out['actor_loss'] == pytest.approx(ref_out['actor_loss'], rel=1e-9)
            for mine, theirs in pairs():
                for a, b in zip(mine.parameters(), theirs.parameters()):
                    assert a.dtype == torch.float64
                    torch.testing.assert_close(a, b, rtol=1e-9, atol=1e-12)
        assert agent.updates == ref.updates == 5
        assert agent.actor.net[0].in_features == 5
        assert agent.qfs[0].net[0].in_features == 5 + extra + 3
    finally:
        torch.set_default_dtype(old)


@pytest.mark.parametrize('algo', ['ddpg', 'td3'])
def test_an_update_without_its_losses_is_the_same_update(algo):
    agents = [Agent(4, 3, AgentConfig(algo=algo, hidden=(8, 8)), seed=0) for _ in range(2)]
    buf = ReplayBuffer(100, 4, 3)
    rng = np.random.default_rng(0)
    buf.add(rng.normal(size=(100, 4)), rng.uniform(-1, 1, (100, 3)), rng.normal(size=100),
            rng.normal(size=(100, 4)), np.zeros(100))
    for _ in range(4):
        batch = buf.sample(16)
        full, bare = agents[0].update(batch), agents[1].update(batch, stats=False)
        assert math.isfinite(full['qf_loss']) and math.isnan(bare['qf_loss'])
        assert math.isnan(bare['qf1_values'])
    for a, b in zip(agents[0].state_dict()['qfs'].values(),
                    agents[1].state_dict()['qfs'].values()):
        assert torch.equal(a, b)
    assert all(torch.equal(a, b) for a, b in zip(actor_params(agents[0]),
                                                 actor_params(agents[1])))


def test_td3_has_twin_critics_and_delays_the_actor():
    agent = Agent(4, 3, AgentConfig(algo='td3', policy_delay=2, hidden=(8,)), seed=0)
    assert len(agent.qfs) == 2
    buf = ReplayBuffer(100, 4, 3)
    buf.add(np.random.randn(100, 4), np.random.rand(100, 3), np.random.randn(100),
            np.random.randn(100, 4), np.zeros(100))
    before = actor_params(agent)
    agent.update(buf.sample(16))
    assert all(torch.equal(a, b) for a, b in zip(before, actor_params(agent)))
    agent.update(buf.sample(16))
    assert not all(torch.equal(a, b) for a, b in zip(before, actor_params(agent)))


@pytest.mark.parametrize('bad', [{'algo': 'sac'}, {'tau': 0.0}, {'gamma': 1.5},
                                 {'grad_clip_method': 'max'}, {'hidden': ()}])
def test_bad_agent_settings_are_refused(bad):
    with pytest.raises(ValueError):
        AgentConfig(**bad)


def test_presets_and_flags():
    ap = build_parser('omni-train', '')
    s = settings_from_args(ap.parse_args(['--preset', 'paper']))
    for k, v in PRESETS['paper'].items():
        assert getattr(s, k) == v, k
    s = settings_from_args(ap.parse_args(['--preset', 'paper', '--tau', '0.01',
                                          '--hidden', '64', '64']))
    assert s.tau == 0.01 and s.hidden == (64, 64) and s.batch_size == 128
    with pytest.raises(SystemExit):  # not a preset: the flag's choices refuse it
        ap.parse_args(['--preset', 'nope'])
    assert settings_from_args(ap.parse_args(['--no-progress'])).progress is False


def test_policy_delay_zero_means_the_textbook_value_and_a_flag_overrides_it():
    ap = build_parser('omni-train', '')
    delay = {args: settings_from_args(ap.parse_args(args.split())).resolved_policy_delay
             for args in ('--algo ddpg', '--algo td3', '--algo ddpg --preset paper',
                          '--algo td3 --preset paper', '--algo ddpg --policy-delay 2',
                          '--algo td3 --policy-delay 1')}
    assert delay == {'--algo ddpg': 1, '--algo td3': 2, '--algo ddpg --preset paper': 1,
                     '--algo td3 --preset paper': 2, '--algo ddpg --policy-delay 2': 2,
                     '--algo td3 --policy-delay 1': 1}
    with pytest.raises(ValueError, match='policy_delay'):
        settings_from_args(ap.parse_args(['--policy-delay', '-1']))


# --- the trainer ------------------------------------------------------------------------------

def test_the_command_sets_the_subnormal_mode_and_threads_the_trainer_leaves_them(tmp_path):
    """configure_torch (what omni-train, a sweep trial and agent_node call first) flushes
    subnormal floats unless told not to and sets the thread count; a Trainer changes
    neither (a library object does not change the process behind its caller)."""
    # the setting is process-wide and earlier tests may have set it: start from off
    torch.set_flush_denormal(False)
    threads = torch.get_num_threads()
    subnormal = torch.tensor([1e-39])
    assert float((subnormal * 1.0)[0]) > 0.0
    try:
        Trainer(tiny(threads=threads + 1), tmp_path / 'a')
        assert float((subnormal * 1.0)[0]) > 0.0 and torch.get_num_threads() == threads
        configure_torch(tiny())
        assert float((subnormal * 1.0)[0]) == 0.0  # read as zero
        assert torch.get_num_threads() == 1
        configure_torch(tiny(flush_denormals=False))
        assert float((subnormal * 1.0)[0]) > 0.0
    finally:
        torch.set_flush_denormal(False)
        torch.set_num_threads(threads)


def test_same_seed_gives_the_same_losses_and_policy(tmp_path):
    runs = []
    for name, seed in (('a', 3), ('b', 3), ('c', 4)):
        t = Trainer(tiny(seed=seed), tmp_path / name)
        t.run()
        with open(tmp_path / name / 'scalars.csv') as f:
            losses = [(r['step'], r['tag'], r['value']) for r in csv.DictReader(f)
                      if r['tag'].startswith('losses/')]
        runs.append((losses, actor_params(t.agent)))
    (la, pa), (lb, pb), (lc, pc) = runs
    assert la and la == lb
    assert all(torch.equal(x, y) for x, y in zip(pa, pb))
    assert not all(torch.equal(x, y) for x, y in zip(pa, pc))


@pytest.mark.parametrize('algo', ['ddpg', 'td3'])
def test_resume_continues_exactly_where_it_stopped(tmp_path, algo):
    straight = Trainer(tiny(algo=algo, noise='ou'), tmp_path / 'straight')
    straight.run()
    first = Trainer(tiny(algo=algo, noise='ou', steps=1200), tmp_path / 'split')
    first.run()
    resumed = Trainer.resume(tmp_path / 'split', steps=2400)
    assert resumed.global_step == 1200
    resumed.run()
    assert resumed.global_step == straight.global_step
    assert all(torch.equal(x, y) for x, y in zip(actor_params(straight.agent),
                                                 actor_params(resumed.agent)))
    for a, b in zip(straight.agent.qfs.parameters(), resumed.agent.qfs.parameters()):
        assert torch.equal(a, b)


def test_non_finite_loss_stops_with_a_message_and_keeps_the_checkpoint(tmp_path, capsys):
    out = tmp_path / 'run'
    code = train_main(['--task', 'point', '--steps', '20000', '--envs', '4',
                       '--learning-starts', '800', '--batch-size', '32', '--hidden', '16',
                       '--checkpoint-every', '400', '--eval-every', '400',
                       '--critic-lr', '1e12', '--actor-lr', '1e12', '--no-progress',
                       '--out', str(out)])
    err = capsys.readouterr().err
    assert code == 3 and 'diverged' in err and 'non-finite' in err
    state = safe_load(out / 'checkpoint.pt')  # the last good one, loadable
    assert all(torch.isfinite(v).all() for v in state['agent']['actor'].values())


def test_train_cli_writes_the_run_folder(tmp_path, capsys):
    out = tmp_path / 'run'
    code = train_main(['--task', 'point', '--steps', '1600', '--envs', '4', '--hidden', '16',
                       '--learning-starts', '400', '--eval-every', '800', '--batch-size', '32',
                       '--no-progress', '--out', str(out)])
    assert code == 0
    for name in ('settings.json', 'scalars.csv', 'eval.jsonl', 'checkpoint.pt', 'actor.pt',
                 'actor_last.pt', 'actor.onnx', 'actor_last.onnx', 'learning_curve.png',
                 'summary.json'):
        assert (out / name).is_file(), name
    assert any(p.name.startswith('events.out.tfevents') for p in (out / 'tb').iterdir())
    summary = json.loads((out / 'summary.json').read_text())
    assert summary['steps'] == 1600 and summary['replay_bytes_per_transition'] == 132
    # the wall times' machine: the same facts as the benchmarks record
    assert summary['host']['cpus'] == os.cpu_count()
    assert summary['host']['cpu'] == run_log.cpu_identity()
    assert train_main(['--out', str(out), '--steps', '10']) == 2  # refuses to overwrite


def test_stop_criterion_on_a_windowed_average(tmp_path):
    t = Trainer(tiny(steps=100_000, stop_threshold=10.0, stop_window=2), tmp_path / 'run')
    summary = t.run()
    assert 'stop criterion' in summary['stop_reason'] and t.global_step == 1600


# --- policy files ---------------------------------------------------------------------------

def test_an_actor_acts_the_same_whatever_the_process_flushes(tmp_path):
    """Subnormal weights (weight decay leaves them) are zero in the file and on loading,
    so an actor gives the same actions with subnormal flushing on and off."""
    from omni_ddpg_agent.actors.torch_actor import export_actor
    from omni_ddpg_agent.learning.ddpg import Actor
    torch.manual_seed(0)
    actor = Actor(4, 3, (8,))
    with torch.no_grad():  # the hidden layer sees the input only through subnormal weights
        w = actor.net[0].weight
        w[::2], w[1::2] = 1e-40, 0.0
        actor.net[0].bias.zero_()
        actor.net[-2].bias.zero_()
    meta = {'observation': 'error', 'action_scale': 40.0, 'drive_mode': 'velocity',
            'control_dt': 0.02}
    export_actor(tmp_path / 'a.pt', actor, meta)
    stored = safe_load(tmp_path / 'a.pt')['state_dict']['net.0.weight']
    assert torch.count_nonzero(stored[::2]) == 0 and torch.equal(stored[1::2], w[1::2])
    raw = {'format': safe_load(tmp_path / 'a.pt')['format'], 'obs_size': 4, 'act_size': 3,
           'hidden': [8], 'state_dict': actor.state_dict(), **meta}
    torch.save(raw, tmp_path / 'raw.pt')  # a file written with the subnormals kept
    obs = np.full((1, 4), 1e30, dtype=np.float32)  # with the subnormals: actions ~1e-10
    actions = []
    try:
        for flush in (False, True):
            torch.set_flush_denormal(flush)
            actions += [ActorPolicy(tmp_path / f)(obs) for f in ('a.pt', 'raw.pt')]
    finally:
        torch.set_flush_denormal(False)
    assert all(np.array_equal(actions[0], a) for a in actions[1:])
    assert torch.count_nonzero(ActorPolicy(tmp_path / 'a.pt').actor.net[-2].weight) > 0


def test_exported_actor_loads_and_checks_its_layout(tmp_path):
    t = Trainer(tiny(steps=800), tmp_path / 'run')
    t.run()
    policy = ActorPolicy(tmp_path / 'run' / 'actor_last.pt')
    obs = t.env.reset()
    # the same weights through two forward codes (nn.Sequential, the trainer's flat one):
    # equal to float32 rounding (0.0 measured, native MKL kernels and COMPATIBLE)
    np.testing.assert_allclose(policy(obs), t.agent.act(obs), atol=1e-7)
    assert policy.action_scale == 40.0 and policy.observation == 'error'
    with pytest.raises(PolicyFileError, match='paper'):
        ActorPolicy(tmp_path / 'run' / 'actor_last.pt', expect_observation='paper')
    with pytest.raises(PolicyFileError, match='not an exported actor'):
        ActorPolicy(tmp_path / 'run' / 'checkpoint.pt')
    with pytest.raises(ValueError, match='expects 14'):
        policy(np.zeros(13, dtype=np.float32))


class _Evil:
    def __reduce__(self):
        return (os.system, ('touch pwned',))


def test_a_file_with_pickled_code_is_refused(tmp_path):
    path = tmp_path / 'evil.pt'
    torch.save({'format': 'omni-ddpg-actor/1', 'payload': _Evil()}, path)
    os.chdir(tmp_path)
    with pytest.raises(PolicyFileError, match='refused'):
        ActorPolicy(path)
    assert not (tmp_path / 'pwned').exists()


def test_truncated_or_foreign_files_are_clear_errors(tmp_path):
    t = Trainer(tiny(steps=800), tmp_path / 'run')
    t.run()
    data = (tmp_path / 'run' / 'actor_last.pt').read_bytes()
    (tmp_path / 'half.pt').write_bytes(data[: len(data) // 2])
    with pytest.raises(PolicyFileError, match='truncated'):
        ActorPolicy(tmp_path / 'half.pt')
    (tmp_path / 'text.pt').write_text('hello')
    with pytest.raises(PolicyFileError):
        ActorPolicy(tmp_path / 'text.pt')
    with pytest.raises(PolicyFileError, match='no such file'):
        ActorPolicy(tmp_path / 'missing.pt')
    # a checkpoint of the earlier format is refused by name, not with a KeyError
    ckpt = tmp_path / 'run' / 'checkpoint.pt'
    state = safe_load(ckpt)
    state['format'] = 'omni-ddpg-checkpoint/1'
    torch.save(state, ckpt)
    with pytest.raises(PolicyFileError, match='format omni-ddpg-checkpoint/1'):
        Trainer.resume(tmp_path / 'run')


# --- omni-eval -------------------------------------------------------------------------------

@pytest.mark.parametrize('policy, task', [('pid', 'point'), ('computed-torque', 'circle')])
def test_eval_cli_prints_json_and_writes_a_plot(tmp_path, policy, task):
    png = tmp_path / 'traj.png'
    proc = subprocess.run([sys.executable, '-m', 'omni_ddpg_agent.cli.evaluate', '--policy',
                           policy,
                           '--task', task, '--json', '--png', str(png), '--robust',
                           '--robust-runs', '2'], capture_output=True, text=True, timeout=120)
    assert proc.returncode == 0, proc.stderr
    result = json.loads(proc.stdout)
    m = result['nominal']
    assert m['final_error_m'] < 0.01 and m['rmse_m'] < 0.01
    assert result['perturbed']['runs'] == 2 and png.stat().st_size > 1000
    assert result['perturbed']['worst']['rmse_m'] >= m['rmse_m'] - 1e-9


def test_eval_cli_refuses_a_bad_policy_file(tmp_path):
    (tmp_path / 'x.pt').write_text('not torch')
    proc = subprocess.run([sys.executable, '-m', 'omni_ddpg_agent.cli.evaluate', '--policy',
                           str(tmp_path / 'x.pt')], capture_output=True, text=True, timeout=120)
    assert proc.returncode == 2 and 'error' in proc.stderr and 'Traceback' not in proc.stderr


def test_evaluation_figures_do_not_depend_on_the_callers_thread_count():
    """evaluate() runs the actor on one torch thread and gives the caller's count back:
    with MKL's native kernels and two threads, the paper point actor's RMSE moved from
    0.0013975 to 0.0014113 m (same process, same kernels otherwise)."""
    from omni_ddpg_agent.evaluation.evaluate import evaluate
    from omni_sim.tracking import TaskConfig
    path = (Path(__file__).resolve().parents[2] / 'ros_ws' / 'src' / 'omni_ddpg_agent'
            / 'policies' / 'ablations' / 'point_ddpg_paper.pt')
    threads = torch.get_num_threads()
    try:
        figures = []
        for n in (2, 1):
            torch.set_num_threads(n)
            figures.append(evaluate(str(path), TaskConfig(task='point'))['nominal'])
            assert torch.get_num_threads() == n
        assert figures[0] == figures[1]  # bit-exact: one process, one thread, same kernels
    finally:
        torch.set_num_threads(threads)
