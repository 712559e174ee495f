"""Tune the realistic robot's estimator (the EKF every controller is fed by) on training
plant draws, as a robot_localization user tunes its process noise.

    python -m studies.tune_estimator [--budget 64] [--jobs 2]
        [--out studies/results/tune_estimator]

The search: `START` first, random settings of its process noises and
odometry's model error (log-uniform within `SPACE`, seeded) up to half the budget, then
rounds of settings near the best so far (`local`) for the other half. Each is scored on
the baselines' **tuning set** (`studies.tune_baselines`: their training draws and
references, one noise seed, 15 s episodes) with the tuned PID
(``policies/baselines/pid.json``) in the loop. The score is the median over the episodes
of the estimator's position RMSE from the truth after the settling time (the tracking
RMSE is kept beside it): the estimator's own error, whichever controller it feeds. The
best setting is then checked on a **check set** of other training draws and references
(`CHECK_SEED_START` on) against `START` and the first, hand-set values (`HAND_SET`); the
evaluation protocol's plants and references (seeds from 900000) are never touched.

Last, the three settings with other controllers in the loop (`robustness`: the MPC and
the PID with their default gains, on the paper base). Writes ``candidates.jsonl`` (every setting's
score, kept as it comes: an interrupted search goes on), ``tune_estimator.json`` and
``tune_estimator.md``. `EkfConfig`'s defaults are not the winner (docs/realism.md, "The
estimator", says why).
"""

from __future__ import annotations

import argparse
import dataclasses
import json
import math
import multiprocessing
import sys
import time
from pathlib import Path
from typing import Any

import numpy as np

from studies.study_output import progress, read_jsonl, write_study
from studies.tune_baselines import (
    TUNE_DRAWS,
    TUNE_EPISODE_S,
    TUNE_NOISE_SEED,
    TUNE_REFERENCES,
    TUNE_SEED_START,
)

DEFAULT_OUT = Path('studies/results/tune_estimator')
PID = 'ros_ws/src/omni_ddpg_agent/policies/baselines/pid.json'
#: the process noises searched (log-uniform between the bounds; units: `EkfConfig`)
SPACE: dict[str, tuple[float, float]] = {
    'position_noise': (1e-4, 3e-2),
    'heading_noise': (1e-4, 3e-2),
    'accel_noise': (0.05, 5.0),
    'angular_accel_noise': (0.1, 10.0),
    'bias_walk': (1e-6, 1e-3),
    'twist_linear_noise': (1e-4, 0.1),
    'twist_angular_noise': (1e-3, 3.0),
}
#: the check set: other training draws (per base) and training references
CHECK_SEED_START = 200
CHECK_DRAWS = 8
CHECK_REFERENCES: tuple[dict[str, Any], ...] = (
    {'task': 'random', 'trajectory': {'seed': 2001}},
    {'task': 'random', 'trajectory': {'seed': 2002}},
    {'task': 'random', 'trajectory': {'seed': 2003}},
    {'task': 'circle', 'trajectory': {'radius': 0.6, 'omega': 0.9, 'heading': 'tangent'}},
)
CHECK_NOISE_SEED = 8
#: the estimator's first settings, set by hand from the sensors' nominal figures (kept on
#: the check set for comparison)
HAND_SET: dict[str, float] = {'position_noise': 0.01, 'heading_noise': 0.01,
                              'accel_noise': 0.5, 'angular_accel_noise': 1.0,
                              'bias_walk': 1e-4, 'twist_linear_noise': 0.0,
                              'twist_angular_noise': 0.0}
#: where the search starts: the best of an earlier search of the five process noises alone
#: (48 settings, the same tuning set and scoring; its record is not kept: this search's
#: first row and the check set's rows give its figures)
START: dict[str, float] = {'position_noise': 0.00312, 'heading_noise': 0.00887,
                           'accel_noise': 4.12, 'angular_accel_noise': 0.700,
                           'bias_walk': 2.65e-6, 'twist_linear_noise': 0.0,
                           'twist_angular_noise': 0.0}
#: draws and controllers (default gains) of the robustness check (`robustness`)
ROBUST_DRAWS = 8
ROBUST_CONTROLLERS = ('mpc', 'pid')
#: the local search's step: each noise times exp(N(0, this))
LOCAL_SIGMA = 0.5


def candidates(budget: int, seed: int = 0) -> list[dict[str, float]]:
    """The first half of the ``budget`` settings: `START`, then random ones (log-uniform
    within `SPACE`)."""
    rng = np.random.default_rng([seed, sum(map(ord, 'estimator'))])
    out = [dict(START)]
    for _ in range(max(0, (budget + 1) // 2 - 1)):
        out.append({k: float(math.exp(rng.uniform(math.log(lo), math.log(hi))))
                    for k, (lo, hi) in SPACE.items()})
    return out


def local(best: dict[str, float], count: int, seed: int, round_: int) -> list[dict[str, float]]:
    """``count`` settings near ``best``: each noise times ``exp(N(0, LOCAL_SIGMA))``, within
    `SPACE` (a zero stays zero: a knob left off is not switched on)."""
    rng = np.random.default_rng([seed, sum(map(ord, 'local')), round_])
    out = []
    for _ in range(count):
        out.append({k: float(min(hi, max(lo, best[k] * math.exp(LOCAL_SIGMA * rng.normal()))))
                    if best[k] > 0.0 else 0.0 for k, (lo, hi) in SPACE.items()})
    return out


def score(noises: dict[str, float], draws: int = TUNE_DRAWS, seed_start: int = TUNE_SEED_START,
          references: tuple[dict[str, Any], ...] = TUNE_REFERENCES,
          noise_seed: int = TUNE_NOISE_SEED) -> dict[str, Any]:
    """One setting on a set of training draws x references (in a worker process): the
    medians and 90th percentiles of the estimator's and the tracking's position RMSE."""
    from omni_ddpg_agent.evaluation.evaluate import make_controller
    from omni_ddpg_agent.evaluation.realistic import PlantSpec, evaluate_plants
    from omni_sim.realistic.estimator import EkfConfig
    from omni_sim.tracking import TaskConfig

    start = time.perf_counter()
    ekf = dataclasses.replace(EkfConfig(), **noises)
    est, rmse = [], []
    for base in ('paper', 'plausible'):
        spec = PlantSpec('realistic', base, draws, seed_start, allow_training_seeds=True)
        for ref in references:
            task = TaskConfig(task=ref['task'], trajectory=dict(ref['trajectory']),
                              start='reference', episode_length=TUNE_EPISODE_S)
            ctrl, drive, task = make_controller(PID, task)
            res = evaluate_plants(lambda c=ctrl: c, task, drive, spec, seed=noise_seed,
                                  ekf=ekf)
            est += [m['estimate_rmse_m'] for m in res['per_plant']]
            rmse += [m['rmse_m'] for m in res['per_plant']]
    return {'noises': noises, 'estimate_median_m': float(np.median(est)),
            'estimate_p90_m': float(np.percentile(est, 90)),
            'tracking_median_m': float(np.median(rmse)),
            'tracking_p90_m': float(np.percentile(rmse, 90)), 'episodes': len(est),
            'wall_s': time.perf_counter() - start}


def check(noises: dict[str, float]) -> dict[str, Any]:
    """``score`` on the check set."""
    return score(noises, CHECK_DRAWS, CHECK_SEED_START, CHECK_REFERENCES, CHECK_NOISE_SEED)


def robustness(noises: dict[str, float]) -> dict[str, Any]:
    """Other controllers in the loop: each of `ROBUST_CONTROLLERS` with its default gains
    (``omni-eval --policy NAME``) on the paper's circle from its first pose (10 s), on the
    check set's first `ROBUST_DRAWS` draws of the paper base; the tracking RMSE of each."""
    from omni_ddpg_agent.evaluation.evaluate import make_controller
    from omni_ddpg_agent.evaluation.realistic import PlantSpec, evaluate_plants
    from omni_sim.realistic.estimator import EkfConfig
    from omni_sim.tracking import TaskConfig

    out: dict[str, Any] = {'noises': noises}
    spec = PlantSpec('realistic', 'paper', ROBUST_DRAWS, CHECK_SEED_START,
                     allow_training_seeds=True)
    for name in ROBUST_CONTROLLERS:
        task = TaskConfig(task='circle', start='reference', episode_length=10.0)
        ctrl, drive, task = make_controller(name, task)
        res = evaluate_plants(lambda c=ctrl: c, task, drive, spec, seed=CHECK_NOISE_SEED,
                              ekf=dataclasses.replace(EkfConfig(), **noises))
        rmse = [m['rmse_m'] for m in res['per_plant']]
        out[name] = {'rmse_m': rmse, 'median_m': float(np.median(rmse)),
                     'max_m': float(max(rmse))}
    return out


def _markdown(result: dict[str, Any], command: str) -> str:
    def cm(row, key):
        return f'{100 * row[key + "_median_m"]:.3f} / {100 * row[key + "_p90_m"]:.3f}'

    best, default = result['best'], result['candidates'][0]
    lines = [
        "# The estimator's process noise, tuned on training draws", '', f'`{command}`', '',
        f"{result['budget']} settings of `EkfConfig`'s process noises (the start, then "
        "random ones, then ones near the best so far), each on the baselines' tuning set "
        f"({result['tuning_set']['episodes']} episodes) with the tuned PID in the loop; "
        "scored on the estimator's position RMSE from the truth. Then the winner against "
        "the start and the first, hand-set values on a check set of other training draws "
        f"({result['check_set']['episodes']} episodes). Figures in cm, median / 90th "
        'percentile.', '',
        '| setting | ' + ' | '.join(SPACE) + ' | estimator | tracking (PID) |',
        '|---|' + '---|' * (len(SPACE) + 2)]
    for name, row in (('start (tuning set)', default), ('best (tuning set)', best),
                      ('first, set by hand (check set)', result['check']['hand-set']),
                      ('start (check set)', result['check']['start']),
                      ('best (check set)', result['check']['best'])):
        lines.append(f'| {name} | ' + ' | '.join(f'{row["noises"][k]:.3g}' for k in SPACE)
                     + f' | {cm(row, "estimate")} | {cm(row, "tracking")} |')
    lines += ['', '**Other controllers in the loop** (`robustness`): '
              + ' and '.join(f'`--policy {c}`' for c in ROBUST_CONTROLLERS)
              + " with their default gains on the paper's circle from its first pose, on the "
              f"paper base's first {ROBUST_DRAWS} check draws; the tracking RMSE (cm) per "
              'draw:', '',
              '| setting | controller | RMSE per draw | median | worst |',
              '|---|---|---|---|---|']
    for name, row in result['robustness'].items():
        for c in ROBUST_CONTROLLERS:
            r = row[c]
            lines.append(f'| {name} | {c} | ' + ', '.join(f'{100 * v:.2f}' for v in r['rmse_m'])
                         + f' | {100 * r["median_m"]:.2f} | {100 * r["max_m"]:.2f} |')
    lines += ['', 'Every setting, best first:', '',
              '| ' + ' | '.join(SPACE) + ' | estimator | tracking |',
              '|' + '---|' * (len(SPACE) + 2)]
    for row in sorted(result['candidates'], key=lambda r: r['estimate_median_m']):
        lines.append('| ' + ' | '.join(f'{row["noises"][k]:.3g}' for k in SPACE)
                     + f' | {cm(row, "estimate")} | {cm(row, "tracking")} |')
    return '\n'.join(lines) + '\n'


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split('\n')[0])
    ap.add_argument('--budget', type=int, default=64, help='settings tried')
    ap.add_argument('--jobs', type=int, default=2)
    ap.add_argument('--seed', type=int, default=0)
    ap.add_argument('--out', type=Path, default=DEFAULT_OUT)
    args = ap.parse_args(argv)
    if args.budget < 1 or args.jobs < 1:
        ap.error('--budget and --jobs must be at least 1')
    args.out.mkdir(parents=True, exist_ok=True)
    settings = candidates(args.budget, args.seed)
    log = args.out / 'candidates.jsonl'
    seen = {json.dumps(row['noises'], sort_keys=True): row for row in read_jsonl(log)}

    def key(noises):
        return json.dumps(noises, sort_keys=True)

    def run(batch: list[dict[str, float]], pool, done: int) -> int:
        todo = [x for x in batch if key(x) not in seen]
        for noises, res in zip(todo, pool.imap(score, todo)):
            done += 1
            seen[key(noises)] = res
            with log.open('a') as f:
                f.write(json.dumps(res) + '\n')
            progress(f'[{done}/{args.budget}] estimator {100 * res["estimate_median_m"]:.3f} '
                     f'cm, tracking {100 * res["tracking_median_m"]:.3f} cm '
                     f'({res["wall_s"]:.0f} s) {noises}')
        return done

    def rank(row):
        return (row['estimate_median_m'], row['estimate_p90_m'])

    with multiprocessing.get_context('spawn').Pool(args.jobs) as pool:
        done = run(settings, pool, sum(key(x) in seen for x in settings))
        # the local half: rounds of ``jobs`` settings near the best so far
        round_ = 0
        while len(settings) < args.budget:
            best = min((seen[key(x)] for x in settings), key=rank)
            batch = local(best['noises'], min(args.jobs, args.budget - len(settings)),
                          args.seed, round_)
            settings += batch
            done = run(batch, pool, done)
            round_ += 1
        rows = [seen[key(x)] for x in settings]
        best = min(rows, key=rank)
        settings3 = [HAND_SET, rows[0]['noises'], best['noises']]
        hand, current, best_check = pool.map(check, settings3)
        robust = dict(zip(('hand-set', 'start', 'best'), pool.map(robustness, settings3)))
    result = {'budget': args.budget, 'space': {k: list(v) for k, v in SPACE.items()},
              'controller': PID,
              'tuning_set': {'draws_per_base': TUNE_DRAWS, 'seed_start': TUNE_SEED_START,
                             'references': list(TUNE_REFERENCES), 'episode_s': TUNE_EPISODE_S,
                             'noise_seed': TUNE_NOISE_SEED, 'episodes': rows[0]['episodes']},
              'check_set': {'draws_per_base': CHECK_DRAWS, 'seed_start': CHECK_SEED_START,
                            'references': list(CHECK_REFERENCES),
                            'noise_seed': CHECK_NOISE_SEED, 'episodes': current['episodes']},
              'best': best,
              'check': {'hand-set': hand, 'start': current, 'best': best_check},
              'robustness': robust,
              'candidates': rows}
    write_study(args.out, 'tune_estimator', 'tune_estimator', argv, result, _markdown)
    print(f'best: estimator {100 * best["estimate_median_m"]:.3f} cm on the tuning set '
          f'(start {100 * rows[0]["estimate_median_m"]:.3f}), on the check set '
          f'{100 * best_check["estimate_median_m"]:.3f} (start '
          f'{100 * current["estimate_median_m"]:.3f}, first set by hand '
          f'{100 * hand["estimate_median_m"]:.3f}); {best["noises"]}')
    return 0


if __name__ == '__main__':
    sys.exit(main())
