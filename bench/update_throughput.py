"""Gradient updates per second: our DDPG and TD3 against Stable-Baselines3's and against a
plain PyTorch loop of the same update (CleanRL's, `omni_ddpg_agent.learning.reference`), same
network sizes and batch 128, on the CPU with one torch thread, in the same run.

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

from omni_ddpg_agent.learning.config import AgentConfig  # noqa: E402
from omni_ddpg_agent.learning.ddpg import Agent, ReplayBuffer
from omni_ddpg_agent.learning.reference import ReferenceLearner  # noqa: E402

OBS, ACT, BATCH = 14, 3, 128


def fill(buf_add, n: int = 20_000) -> None:
    rng = np.random.default_rng(0)
    buf_add(rng.normal(size=(n, OBS)).astype(np.float32), rng.uniform(-1, 1, (n, ACT)),
            rng.normal(size=n), rng.normal(size=(n, OBS)).astype(np.float32), np.zeros(n))


def _config(algo: str, hidden: tuple[int, ...]) -> AgentConfig:
    return AgentConfig(algo=algo, hidden=hidden)  # TD3: actor every 2nd update


def _timed(learner: Agent | ReferenceLearner, n: int, losses_every: int = 1) -> float:
    """Updates per second of ``learner`` on minibatches from a full replay buffer, its
    losses computed on one update in ``losses_every`` (every one by default)."""
    buf = ReplayBuffer(20_000, OBS, ACT)
    fill(buf.add)

    def update(u: int) -> None:
        if losses_every == 1:
            learner.update(buf.sample(BATCH))
        else:
            learner.update(buf.sample(BATCH), stats=u % losses_every == losses_every - 1)
    for u in range(20):
        update(u)
    t0 = time.perf_counter()
    for u in range(n):
        update(u)
    return n / (time.perf_counter() - t0)


def ours(algo: str, hidden: tuple[int, ...], n: int) -> float:
    return _timed(Agent(OBS, ACT, _config(algo, hidden), seed=0), n)


def plain_torch(algo: str, hidden: tuple[int, ...], n: int) -> float:
    """The textbook update (`omni_ddpg_agent.learning.reference`, CleanRL's with autograd and
    torch.optim.Adam, the one the tests check ours against): the floor of a
    straightforward PyTorch loop."""
    return _timed(ReferenceLearner(OBS, ACT, _config(algo, hidden), seed=0), n)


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
    from stable_baselines3.common.logger import Logger
    model.set_logger(Logger(folder=None, output_formats=[]))  # configure() makes a folder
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
