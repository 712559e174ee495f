"""Why omni-train's defaults: training wall time and environment steps until the
deterministic evaluation on the circle reaches RMSE <= 5 cm and <= 2 cm, for the
defaults and for the defaults with one or two settings changed back, on tuning seeds
(10-15) that the time-to-track benchmark (seeds 0-2) does not use, in the same run.

Each variant is a set of TrainSettings fields over the defaults; the run is the
time-to-track benchmark's (`time_to_track.run_ours`: evaluations every 2,500 steps, not
counted in the wall time, two runs at a time on one core each). A seed that misses a
threshold within the budget counts as the budget in the median.

    python bench/defaults_sweep.py [--quick] [--budget 60] [--seeds 10 11 12 13 14 15]
        [--only VARIANT ... [--tag TAG]]
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent))
from _common import versions, write  # noqa: E402
from time_to_track import THRESHOLDS, run_jobs, run_ours, threshold_figures  # noqa: E402

VARIANTS: dict[str, dict] = {
    'defaults (batch 128)': {},
    'batch 256 (the earlier default)': {'batch_size': 256},
    'actor and targets every second critic update': {'policy_delay': 2},
    'batch 64': {'batch_size': 64},
    # the time-to-track recipe search against rl-baselines3-zoo's settings (their gamma,
    # more updates per step, an earlier start); run with --only
    'gamma 0.98': {'gamma': 0.98},
    'updates per step 0.5': {'updates_per_step': 0.5},
    'gamma 0.98, updates per step 0.5': {'gamma': 0.98, 'updates_per_step': 0.5},
    'learning_starts 2500': {'learning_starts': 2_500},
    'gamma 0.98, learning_starts 2500': {'gamma': 0.98, 'learning_starts': 2_500},
    'gamma 0.97': {'gamma': 0.97},
    'gamma 0.95': {'gamma': 0.95},
    'gamma 0.98, tau 0.01': {'gamma': 0.98, 'tau': 0.01},
    'gamma 0.98, 16 robots': {'gamma': 0.98, 'envs': 16},
    'updates per step 0.125': {'updates_per_step': 0.125},
    'gamma 0.98, updates per step 0.125': {'gamma': 0.98, 'updates_per_step': 0.125},
    # fewer, larger updates on the same samples per step (batch x updates per step = 32),
    # the learning rates scaled by the square root of the batch's growth
    'batch 256, updates per step 0.125, learning rates 1.41e-3': {
        'batch_size': 256, 'updates_per_step': 0.125, 'actor_lr': 1.41e-3,
        'critic_lr': 1.41e-3},
    'batch 512, updates per step 0.0625, learning rates 2e-3': {
        'batch_size': 512, 'updates_per_step': 0.0625, 'actor_lr': 2e-3, 'critic_lr': 2e-3},
}
#: the variants a run without --only sweeps (the defaults' own record)
DEFAULT_SWEEP = ('defaults (batch 128)', 'batch 256 (the earlier default)',
                 'actor and targets every second critic update', 'batch 64')


def _worker(job: tuple[str, int, float]) -> tuple[str, int, dict]:
    name, seed, budget = job
    return name, seed, run_ours(seed, budget, VARIANTS[name])


def summarize(runs: dict[str, dict[str, dict]], budget: float) -> dict[str, dict]:
    return {name: {f'rmse<={thr:g}m': threshold_figures(by_seed, f'{thr:g}', budget)
                   for thr in THRESHOLDS} for name, by_seed in runs.items()}


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split('\n')[0])
    ap.add_argument('--quick', action='store_true', help='two variants, one seed, 5 s budget')
    ap.add_argument('--budget', type=float, default=60.0, help='training wall s per run')
    ap.add_argument('--seeds', type=int, nargs='+', default=[10, 11, 12, 13, 14, 15])
    ap.add_argument('--jobs', type=int, default=2, help='runs in parallel (one core each)')
    ap.add_argument('--only', nargs='+', choices=list(VARIANTS), metavar='VARIANT',
                    help='these variants (and the defaults, the baseline of the same run); '
                    'results in defaults_sweep.TAG.json')
    ap.add_argument('--tag', default='only', help="the results' name with --only")
    args = ap.parse_args()
    if args.only:
        base = DEFAULT_SWEEP[0]  # the defaults, the same run's baseline
        names = [base] + [n for n in args.only if n != base]
    else:
        names = list(DEFAULT_SWEEP)[:2] if args.quick else list(DEFAULT_SWEEP)
    seeds, budget = ([10], 5.0) if args.quick else (args.seeds, args.budget)
    jobs = [(n, s, budget) for n in names for s in seeds]
    runs = run_jobs(_worker, jobs, args.jobs)
    figures = summarize(runs, budget)
    write('defaults_sweep' + (f'.{args.tag}' if args.only else ''), {
        'description': 'wall time to RMSE thresholds on the circle: defaults vs variants',
        'versions': versions('torch'), 'budget_s': budget, 'seeds': seeds,
        'parallel_jobs': args.jobs, 'variants': {n: VARIANTS[n] for n in names},
        'figures': figures, 'runs': runs,
    }, args.quick)


if __name__ == '__main__':
    main()
