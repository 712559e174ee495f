"""Gradient updates per second: our DDPG and TD3 against Stable-Baselines3's and against a
plain PyTorch loop of the same update (CleanRL's), same network sizes and batch 128, on
the CPU with one torch thread, in the same run.

An update = one critic step (and, every ``policy_delay`` critic steps, one actor step and
the soft target update), sampling its minibatch from a full replay buffer.

    python bench/update_throughput.py [--quick]
"""

from __future__ import annotations

import argparse
import sys
import time
from pathlib import Path

import numpy as np
import torch

sys.path.insert(0, str(Path(__file__).resolve().parent))
from _common import summary, versions, write  # noqa: E402

from omni_ddpg_agent.ddpg import Agent, AgentConfig, ReplayBuffer  # noqa: E402

OBS, ACT, BATCH = 14, 3, 128


def fill(buf_add, n: int = 20_000) -> None:
    rng = np.random.default_rng(0)
    buf_add(rng.normal(size=(n, OBS)).astype(np.float32), rng.uniform(-1, 1, (n, ACT)),
            rng.normal(size=n), rng.normal(size=(n, OBS)).astype(np.float32), np.zeros(n))


def ours(algo: str, hidden: tuple[int, ...], n: int) -> float:
    agent = Agent(OBS, ACT, AgentConfig(algo=algo, hidden=hidden,
                                        policy_delay=2 if algo == 'td3' else 1), seed=0)
    buf = ReplayBuffer(20_000, OBS, ACT)
    fill(buf.add)
    for _ in range(20):
        agent.update(buf.sample(BATCH))
    t0 = time.perf_counter()
    for _ in range(n):
        agent.update(buf.sample(BATCH))
    return n / (time.perf_counter() - t0)


def plain_torch(algo: str, hidden: tuple[int, ...], n: int) -> float:
    """CleanRL's update, written out: the floor of a straightforward PyTorch loop."""
    import torch.nn as nn
    import torch.nn.functional as F

    def mlp(i, o, tanh=False):
        layers, d = [], i
        for h in hidden:
            layers += [nn.Linear(d, h), nn.ReLU()]
            d = h
        layers.append(nn.Linear(d, o))
        if tanh:
            layers.append(nn.Tanh())
        return nn.Sequential(*layers)

    torch.manual_seed(0)
    actor, actor_t = mlp(OBS, ACT, True), mlp(OBS, ACT, True)
    n_q = 2 if algo == 'td3' else 1
    qfs = [mlp(OBS + ACT, 1) for _ in range(n_q)]
    qfs_t = [mlp(OBS + ACT, 1) for _ in range(n_q)]
    actor_t.load_state_dict(actor.state_dict())
    for q, qt in zip(qfs, qfs_t):
        qt.load_state_dict(q.state_dict())
    q_opt = torch.optim.Adam([p for q in qfs for p in q.parameters()], lr=1e-3)
    a_opt = torch.optim.Adam(actor.parameters(), lr=1e-3)
    rng = np.random.default_rng(0)
    data = {k: torch.as_tensor(v, dtype=torch.float32) for k, v in {
        'o': rng.normal(size=(20_000, OBS)), 'a': rng.uniform(-1, 1, (20_000, ACT)),
        'r': rng.normal(size=20_000), 'o2': rng.normal(size=(20_000, OBS)),
        'd': np.zeros(20_000)}.items()}
    delay = 2 if algo == 'td3' else 1

    def step(k):
        idx = torch.randint(0, 20_000, (BATCH,))
        o, a, r, o2, d = (data[x][idx] for x in ('o', 'a', 'r', 'o2', 'd'))
        with torch.no_grad():
            a2 = actor_t(o2)
            if algo == 'td3':
                a2 = (a2 + (torch.randn_like(a2) * 0.2).clamp(-0.5, 0.5)).clamp(-1, 1)
            tq = torch.min(torch.stack([qt(torch.cat([o2, a2], 1)) for qt in qfs_t]), 0)[0]
            y = r + (1 - d) * 0.99 * tq.view(-1)
        loss = sum(F.mse_loss(q(torch.cat([o, a], 1)).view(-1), y) for q in qfs)
        q_opt.zero_grad()
        loss.backward()
        q_opt.step()
        if k % delay == 0:
            a_loss = -qfs[0](torch.cat([o, actor(o)], 1)).mean()
            a_opt.zero_grad()
            a_loss.backward()
            a_opt.step()
            for net, tgt in [(actor, actor_t)] + list(zip(qfs, qfs_t)):
                for p, tp in zip(net.parameters(), tgt.parameters()):
                    tp.data.copy_(0.005 * p.data + 0.995 * tp.data)

    for k in range(20):
        step(k)
    t0 = time.perf_counter()
    for k in range(n):
        step(k)
    return n / (time.perf_counter() - t0)


def sb3(algo: str, hidden: tuple[int, ...], n: int) -> float | None:
    try:
        import gymnasium as gym
        from stable_baselines3 import DDPG, TD3

        import omni_sim.envs  # noqa: F401
    except ImportError:
        return None
    env = gym.make('OmniTrack-v0', task='circle')
    cls = TD3 if algo == 'td3' else DDPG
    model = cls('MlpPolicy', env, policy_kwargs={'net_arch': list(hidden)}, batch_size=BATCH,
                learning_rate=1e-3, gamma=0.99, tau=0.005, learning_starts=0, seed=0,
                device='cpu', verbose=0, buffer_size=20_000)
    from stable_baselines3.common.logger import configure
    model.set_logger(configure(None, []))
    rng = np.random.default_rng(0)
    for _ in range(2_000):
        o = rng.normal(size=(1, OBS)).astype(np.float32)
        model.replay_buffer.add(o, o, rng.uniform(-1, 1, (1, ACT)).astype(np.float32),
                                np.zeros(1), np.zeros(1), [{}])
    model.train(gradient_steps=20, batch_size=BATCH)
    t0 = time.perf_counter()
    model.train(gradient_steps=n, batch_size=BATCH)
    return n / (time.perf_counter() - t0)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split('\n')[0])
    ap.add_argument('--quick', action='store_true')
    args = ap.parse_args()
    torch.set_num_threads(1)
    n, repeats = (50, 1) if args.quick else (600, 5)
    figures = {}
    for hidden in ((128, 128), (400, 300)):
        for algo in ('ddpg', 'td3'):
            runs: dict[str, list[float]] = {'ours': [], 'sb3': [], 'plain_torch': []}
            for _ in range(repeats):
                runs['ours'].append(ours(algo, hidden, n))
                runs['plain_torch'].append(plain_torch(algo, hidden, n))
                s = sb3(algo, hidden, n)
                if s is not None:
                    runs['sb3'].append(s)
            fig = {k: summary(v) for k, v in runs.items() if v}
            if 'sb3' in fig:
                fig['ratio_to_sb3'] = fig['ours']['median'] / fig['sb3']['median']
            fig['ratio_to_plain_torch'] = fig['ours']['median'] / fig['plain_torch']['median']
            figures[f'{algo}_{hidden[0]}x{hidden[1]}'] = fig
    default = figures['ddpg_128x128'].get('ratio_to_sb3')
    write('update_throughput', {
        'description': 'gradient updates/s, batch 128, 1 torch thread, CPU',
        'versions': versions('torch', 'stable-baselines3', 'numpy'), 'updates_per_repeat': n,
        'figures': figures,
        'target': {'ratio_to_sb3_at_default_min': 2.0, 'measured': default,
                   'met': bool(default is not None and default >= 2.0)},
    }, args.quick)


if __name__ == '__main__':
    main()
