"""Tune the model-based baselines of the realistic robot, each with the same budget, on
training plant draws and training references only; write their controller files.

    python -m studies.tune_baselines [--controllers pid,computed-torque,mpc]
        [--budget 16] [--jobs 2] [--out ros_ws/src/omni_ddpg_agent/policies/baselines]

Every controller gets the same search: its default gains, then ``--budget - 1`` random
candidates (log-uniform within the ranges of `SPACES`, seeded), each scored on the same
**tuning set**: `TUNE_DRAWS` realistic draws per base from training seeds (below
`omni_sim.realistic.effects.PLANT_TRAIN_SEED_END`) x `TUNE_REFERENCES` (random smooth
references of training seeds and a circle that is not the suite's) x one noise seed,
15 s episodes, every controller fed by the estimator and scored on the ground truth. The
score is the median position RMSE over the tuning set's episodes (the 90th percentile
breaks ties); the evaluation protocol's plants and references (seeds from 900000) are
never touched. The winner of each is written as ``<name>.json`` (``omni-eval --policy
FILE`` runs it) with its search's record; the MPC's weights also give ``mpc-sysid.json``
(the same MPC on the model ``omni-sysid`` identifies for each plant) and
``mpc-oracle.json`` (on the true plant and the true state: not deployable, the floor)
and the oracle's halves ``mpc-truestate.json`` and ``mpc-truemodel.json``.
"""

from __future__ import annotations

import argparse
import json
import math
import multiprocessing
import sys
import time
from pathlib import Path
from typing import Any

import numpy as np

from studies.study_output import progress, read_jsonl

DEFAULT_OUT = Path('ros_ws/src/omni_ddpg_agent/policies/baselines')
#: the MPC's variants that share its tuned weights: the identified model, the oracle, and
#: the oracle's two halves (the true state on the nominal model, the true model on the
#: estimator's state)
MPC_VARIANTS = {'mpc-sysid': {'model': 'sysid'}, 'mpc-oracle': {'model': 'truth'},
                'mpc-truestate': {'state': 'truth'},
                'mpc-truemodel': {'model': 'truth', 'state': 'estimate'}}
#: training draws per base (seeds 0..)
TUNE_DRAWS = 3
TUNE_SEED_START = 100
#: training references: random smooth references of training seeds and a circle
TUNE_REFERENCES: tuple[dict[str, Any], ...] = (
    {'task': 'random', 'trajectory': {'seed': 1001}},
    {'task': 'random', 'trajectory': {'seed': 1002}},
    {'task': 'random', 'trajectory': {'seed': 1003}},
    {'task': 'circle', 'trajectory': {'radius': 0.8, 'omega': 0.7, 'heading': 'tangent'}},
)
TUNE_EPISODE_S = 15.0
TUNE_NOISE_SEED = 7
#: per controller: its fixed settings and the ranges searched (lo, hi, 'log'|'lin'|'int'
#: or a tuple of choices)
SPACES: dict[str, dict[str, Any]] = {
    'pid': {
        'fixed': {'anti_windup': True},
        'search': {'kp': (1.0, 12.0, 'log'), 'ki': (0.0, 6.0, 'lin'),
                   'ki_body': (0.0, 6.0, 'lin'), 'kp_phi': (1.0, 12.0, 'log'),
                   'kd': (0.0, 0.3, 'lin'), 'integral_zone': (0.02, 0.2, 'log'),
                   'accel_ff': (0.0, 0.15, 'lin')}},
    'computed-torque': {
        'fixed': {},
        'search': {'kp': (5.0, 150.0, 'log'), 'kd': (2.0, 25.0, 'log'),
                   'kp_phi': (5.0, 150.0, 'log'), 'kd_phi': (2.0, 25.0, 'log'),
                   'observer_bandwidth': (2.0, 40.0, 'log')},
        'defaults': {'observer_bandwidth': 10.0}},
    'mpc': {
        'fixed': {},
        'search': {'horizon': (5, 8, 12, 16), 'q_phi': (0.01, 1.0, 'log'),
                   'r_u': (1e-8, 1e-4, 'log'), 'r_du': (1e-7, 1e-3, 'log'),
                   'observer_gain': (0.02, 0.6, 'log')}},
}


def candidates(name: str, budget: int, seed: int = 0) -> list[dict[str, Any]]:
    """The ``budget`` gain sets tried for ``name``: its defaults first, then random ones."""
    space = SPACES[name]
    rng = np.random.default_rng([seed, sum(map(ord, name))])
    out = [{**space['fixed'], **space.get('defaults', {})}]
    for _ in range(budget - 1):
        gains = dict(space['fixed'])
        for key, rng_spec in space['search'].items():
            if isinstance(rng_spec[-1], str):
                lo, hi, kind = rng_spec
                if kind == 'log':
                    gains[key] = float(math.exp(rng.uniform(math.log(lo), math.log(hi))))
                else:
                    gains[key] = float(rng.uniform(lo, hi))
            else:
                gains[key] = rng_spec[int(rng.integers(len(rng_spec)))]
        out.append(gains)
    return out


def score(job: tuple[str, dict[str, Any]]) -> dict[str, Any]:
    """One candidate on the tuning set (in a worker process)."""
    name, gains = job
    from omni_ddpg_agent.control.controllers import CLASSICAL, make_classical
    from omni_ddpg_agent.evaluation.realistic import PlantSpec, evaluate_plants
    from omni_sim.tracking import TaskConfig

    start = time.perf_counter()
    drive = CLASSICAL[name].drive_mode
    rmse = []
    for base in ('paper', 'plausible'):
        spec = PlantSpec('realistic', base, TUNE_DRAWS, TUNE_SEED_START,
                         allow_training_seeds=True)
        for ref in TUNE_REFERENCES:
            task = TaskConfig(task=ref['task'], trajectory=dict(ref['trajectory']),
                              start='reference', episode_length=TUNE_EPISODE_S)
            res = evaluate_plants(lambda: make_classical(name, **gains), task, drive, spec,
                                  seed=TUNE_NOISE_SEED)
            rmse += [m['rmse_m'] for m in res['per_plant']]
    return {'gains': gains, 'median_m': float(np.median(rmse)),
            'p90_m': float(np.percentile(rmse, 90)), 'episodes': len(rmse),
            'wall_s': time.perf_counter() - start}


def write(out: Path, name: str, gains: dict[str, Any], record: dict[str, Any]) -> Path:
    path = out / f'{name}.json'
    path.write_text(json.dumps({'controller': record['controller'], 'gains': gains,
                                'tuning': record}, indent=1) + '\n')
    return path


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split('\n')[0])
    ap.add_argument('--controllers', default='pid,computed-torque,mpc')
    ap.add_argument('--budget', type=int, default=16, help='gain sets tried per controller')
    ap.add_argument('--jobs', type=int, default=2)
    ap.add_argument('--seed', type=int, default=0)
    ap.add_argument('--out', type=Path, default=DEFAULT_OUT)
    ap.add_argument('--log', type=Path, default=Path('studies/results/tune_baselines'),
                    help="the candidates' scores (candidates.jsonl), kept as they come")
    args = ap.parse_args(argv)
    names = [n for n in args.controllers.split(',') if n]
    unknown = set(names) - set(SPACES)
    if unknown or args.budget < 1:
        ap.error(f'controllers are {sorted(SPACES)} and the budget at least 1')
    args.out.mkdir(parents=True, exist_ok=True)
    jobs = [(n, g) for n in names for g in candidates(n, args.budget, args.seed)]
    command = 'python -m studies.tune_baselines ' + ' '.join(
        sys.argv[1:] if argv is None else argv)
    # every candidate's score is kept as it comes: an interrupted search goes on
    log = args.log / 'candidates.jsonl'
    args.log.mkdir(parents=True, exist_ok=True)
    seen = {(row['controller'], json.dumps(row['gains'], sort_keys=True)): row
            for row in read_jsonl(log)}
    def key(job):
        return (job[0], json.dumps(job[1], sort_keys=True))
    todo = [j for j in jobs if key(j) not in seen]
    with multiprocessing.get_context('spawn').Pool(args.jobs) as pool:
        for i, (job, res) in enumerate(zip(todo, pool.imap(score, todo)), 1):
            res['controller'] = job[0]
            seen[key(job)] = res
            with log.open('a') as f:
                f.write(json.dumps(res) + '\n')
            progress(f'[{i}/{len(todo)}] {job[0]}: median {100 * res["median_m"]:.3f} cm, '
                     f'p90 {100 * res["p90_m"]:.3f} cm ({res["wall_s"]:.0f} s) {res["gains"]}')
    results: dict[str, list] = {n: [seen[key(j)] for j in jobs if j[0] == n] for n in names}
    for name, rows in results.items():
        best = min(rows, key=lambda r: (r['median_m'], r['p90_m']))
        record = {'controller': name, 'command': command, 'budget': args.budget,
                  'tuning_set': {'draws_per_base': TUNE_DRAWS, 'seed_start': TUNE_SEED_START,
                                 'references': list(TUNE_REFERENCES),
                                 'episode_s': TUNE_EPISODE_S, 'noise_seed': TUNE_NOISE_SEED},
                  'best': best, 'candidates': rows}
        paths = [write(args.out, name, best['gains'], record)]
        if name == 'mpc':
            for variant, change in MPC_VARIANTS.items():
                paths.append(write(args.out, variant, {**best['gains'], **change}, record))
        print(f'{name}: median {100 * best["median_m"]:.3f} cm with {best["gains"]}; wrote '
              + ', '.join(map(str, paths)))
    return 0


if __name__ == '__main__':
    sys.exit(main())
