"""Time to track: wall time and environment steps until the deterministic evaluation on
the circle reaches RMSE <= 5 cm and <= 2 cm, for omni-train against Stable-Baselines3's
DDPG and TD3 training on OmniTrack-v0, 3 seeds each, a fixed wall-time budget, in the
same run.

Same values on both sides: network 128-128, batch 256, gamma 0.99, tau 0.005, learning
rates 1e-3, Gaussian action noise of 0.1, the same task, reward and observation. SB3
keeps its documented defaults for everything else (one environment, one gradient step
per environment step, learning_starts 100, buffer 1e6); ours keeps its defaults (8
robots, 0.25 updates per step, learning_starts 5000). Both run with one torch thread.
Evaluations (every 2,500 environment steps on both sides, the same deterministic rollout
code) are not counted in the wall time.

    python bench/time_to_track.py [--quick] [--budget 300] [--seeds 0 1 2]
"""

from __future__ import annotations

import argparse
import json
import multiprocessing as mp
import statistics
import sys
import tempfile
import time
from pathlib import Path
from typing import Any

sys.path.insert(0, str(Path(__file__).resolve().parent))
from _common import versions, write  # noqa: E402

THRESHOLDS = (0.05, 0.02)


def _first_hits(evals: list[dict]) -> dict:
    out = {}
    for thr in THRESHOLDS:
        hit = next((e for e in evals if e['rmse_m'] <= thr), None)
        out[f'{thr:g}'] = None if hit is None else {'wall_s': hit['train_wall_s'],
                                                    'steps': hit['step']}
    return out


def run_ours(seed: int, budget: float) -> dict:
    import torch

    from omni_ddpg_agent.settings import TrainSettings
    from omni_ddpg_agent.train import Trainer
    torch.set_num_threads(1)
    out = Path(tempfile.mkdtemp())
    s = TrainSettings(task='circle', seed=seed, steps=10_000_000, progress=False,
                      out=str(out), checkpoint_every=10_000_000, eval_every=2_500)
    t = Trainer(s, out)
    t.open_logs()
    evals, train_wall, t0 = [], 0.0, time.monotonic()
    try:
        while train_wall < budget:
            t.step()
            if t.global_step % s.eval_every < s.envs:
                train_wall += time.monotonic() - t0
                row = t.evaluate()
                evals.append({'step': t.global_step, 'train_wall_s': train_wall,
                              'rmse_m': row['rmse_m']})
                if row['rmse_m'] <= min(THRESHOLDS):
                    break
                t0 = time.monotonic()
    finally:
        t.close_logs()
    return {'evals': evals, 'hits': _first_hits(evals)}


def run_sb3(algo: str, seed: int, budget: float, eval_every: int = 2_500) -> dict:
    import gymnasium as gym
    import numpy as np
    import torch
    from stable_baselines3 import DDPG, TD3
    from stable_baselines3.common.callbacks import BaseCallback
    from stable_baselines3.common.noise import NormalActionNoise

    import omni_sim.envs  # noqa: F401
    from omni_ddpg_agent.rollout import PolicyController, rollout
    from omni_sim.tracking import TaskConfig
    torch.set_num_threads(1)
    env = gym.make('OmniTrack-v0', task='circle')
    cls = TD3 if algo == 'td3' else DDPG
    model = cls('MlpPolicy', env, policy_kwargs={'net_arch': [128, 128]}, batch_size=256,
                learning_rate=1e-3, gamma=0.99, tau=0.005, seed=seed, device='cpu',
                action_noise=NormalActionNoise(np.zeros(3), 0.1 * np.ones(3)), verbose=0)
    evals: list[dict] = []
    task = TaskConfig(task='circle')

    class Eval(BaseCallback):
        def _on_training_start(self) -> None:
            self.train_wall, self.t0 = 0.0, time.monotonic()

        def _on_step(self) -> bool:
            if self.num_timesteps % eval_every:
                return True
            self.train_wall += time.monotonic() - self.t0
            policy = PolicyController(lambda o: model.predict(o, deterministic=True)[0], 40.0)
            rmse = rollout(policy, task)['metrics']['rmse_m']
            evals.append({'step': self.num_timesteps, 'train_wall_s': self.train_wall,
                          'rmse_m': rmse})
            self.t0 = time.monotonic()
            return self.train_wall < budget and rmse > min(THRESHOLDS)

    model.learn(total_timesteps=10_000_000, callback=Eval())
    return {'evals': evals, 'hits': _first_hits(evals)}


def summarize(table: dict[str, dict], budget: float) -> dict[str, dict]:
    """Per threshold and learner: wall times per seed and their median, a seed that
    missed the threshold counting as the budget (a censored median: reported as '>=')."""
    figures = {}
    for thr in (f'{t:g}' for t in THRESHOLDS):
        row: dict[str, Any] = {}
        for kind, runs in table.items():
            walls = [r['hits'][thr]['wall_s'] if r['hits'][thr] else None for r in runs.values()]
            censored = sorted(w if w is not None else budget for w in walls)
            med = statistics.median(censored)
            row[kind] = {'wall_s': walls, 'reached': f'{sum(w is not None for w in walls)}/'
                         f'{len(walls)}', 'median_wall_s': med,
                         'median_is_lower_bound': med >= budget,
                         'steps': [r['hits'][thr]['steps'] if r['hits'][thr] else None
                                   for r in runs.values()]}
        peer = min((row[k] for k in ('sb3_ddpg', 'sb3_td3')), key=lambda v: v['median_wall_s'])
        ours = row['ours']
        row['speedup_vs_faster_peer'] = peer['median_wall_s'] / ours['median_wall_s']
        row['speedup_is_lower_bound'] = peer['median_is_lower_bound'] and not \
            ours['median_is_lower_bound']
        figures[f'rmse<={thr}m'] = row
    return figures


def _worker(args):
    kind, seed, budget = args
    if kind == 'ours':
        return kind, seed, run_ours(seed, budget)
    return kind, seed, run_sb3(kind.split('_')[1], seed, budget)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split('\n')[0])
    ap.add_argument('--quick', action='store_true', help='one seed, 10 s budget')
    ap.add_argument('--budget', type=float, default=300.0, help='training wall s per run')
    ap.add_argument('--seeds', type=int, nargs='+', default=[0, 1, 2])
    ap.add_argument('--jobs', type=int, default=2, help='runs in parallel (one core each)')
    ap.add_argument('--resummarize', action='store_true',
                    help='recompute the figures of bench/results/time_to_track.json')
    args = ap.parse_args()
    if args.resummarize:
        path = Path(__file__).resolve().parent / 'results' / 'time_to_track.json'
        d = json.loads(path.read_text())
        d['figures'] = summarize(d['runs'], d['budget_s'])
        two = d['figures']['rmse<=0.02m']['speedup_vs_faster_peer']
        d['target'] = {'speedup_min': 5.0, 'measured_at_2cm': two, 'met': bool(two >= 5.0)}
        path.write_text(json.dumps(d, indent=2) + '\n')
        print(json.dumps(d['figures'], indent=2))
        return
    seeds, budget = ([0], 10.0) if args.quick else (args.seeds, args.budget)
    jobs = [(k, s, budget) for s in seeds for k in ('ours', 'sb3_ddpg', 'sb3_td3')]
    with mp.get_context('spawn').Pool(args.jobs) as pool:
        results = pool.map(_worker, jobs)
    table: dict[str, dict] = {}
    for kind, seed, r in results:
        table.setdefault(kind, {})[str(seed)] = r
    figures = summarize(table, budget)
    two = figures['rmse<=0.02m'].get('speedup_vs_faster_peer')
    write('time_to_track', {
        'description': 'wall time to RMSE thresholds on the circle: omni-train vs SB3',
        'versions': versions('torch', 'stable-baselines3', 'gymnasium'),
        'budget_s': budget, 'seeds': seeds, 'parallel_jobs': args.jobs, 'figures': figures,
        'target': {'speedup_min': 5.0, 'measured_at_2cm': two,
                   'met': bool(two is not None and two >= 5.0)},
        'runs': json.loads(json.dumps(table)),
    }, args.quick)


if __name__ == '__main__':
    main()
