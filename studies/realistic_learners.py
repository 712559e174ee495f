"""The learners tried on the realistic plant, each against its base on the trainer's
validation set (never the protocol's draws).

    python -m studies.realistic_learners [--collect]

Runs each recipe of `RECIPES` (seed 0, side by side, at most 14 minutes each; ``--only
NAME ...`` runs those and keeps the others' curves from the record) into
``runs/realistic_learners/NAME`` and collects the validation curve of each
(``eval.jsonl``: the median RMSE over the validation draws 800000/800001 x the 5
validation references at every evaluation) into
``studies/results/realistic_learners/learners.json`` and ``learners.md``. ``--collect``
only collects runs already there.

Every recipe is the realistic tracker's (`policies/reproduce.sh`, ``realistic_ddpg``)
with the residual's actor starting at zero (``--actor-zero-init``: its evaluation at step
0 is the PID base alone), the critic learning 5000 updates before the actor moves, and a
lower actor learning rate; they differ in what the actor sees, in its action penalty and
in what the critic sees.
"""

from __future__ import annotations

import argparse
import json
import subprocess
import sys
import time
from pathlib import Path
from typing import Any

from studies.study_output import progress, write_study

OUT = Path('studies/results/realistic_learners')
RUNS = Path('runs/realistic_learners')
REALISTIC_DDPG = [
    '--task', 'random', '--trajectory', '{"max_yaw_rate":2.5}', '--plant-family', 'both',
    '--residual', 'pid', '--residual-base-file',
    'ros_ws/src/omni_ddpg_agent/policies/baselines/pid.json', '--residual-scale', '0.05',
    '--caps-temporal', '0.1', '--caps-spatial', '0.5', '--caps-sigma', '0.01',
    '--reward-weights', '{"w_heading":0.5,"w_heading_log":0.125}', '--algo', 'ddpg',
    '--envs', '8', '--steps', '150000', '--checkpoint-every', '50000', '--max-minutes', '14',
    '--seed', '0']
SAFE_START = ['--actor-zero-init', '--actor-warmup', '5000', '--actor-lr', '3e-4',
              '--eval-every', '25000']
#: name: (what it tries, extra arguments)
RECIPES: dict[str, tuple[str, list[str]]] = {
    'zero-start': ('the residual from zero, on the error observation', SAFE_START),
    'history-4': ('the same, and the last 4 periods of body velocity and action (the rapid '
                  'motor adaptation idea)', [*SAFE_START, '--residual-history', '4']),
    'history-4-penalty': ('history-4 with an action penalty of 0.2',
                          [*SAFE_START, '--residual-history', '4', '--action-penalty', '0.2']),
    'zero-start-privileged': ("zero-start with a critic that also sees the estimator's error "
                              '(asymmetric actor-critic: --critic-extra 6)',
                              [*SAFE_START, '--critic-extra', '6']),
    'history-4-penalty-privileged': ('history-4-penalty with that critic',
                                     [*SAFE_START, '--residual-history', '4',
                                      '--action-penalty', '0.2', '--critic-extra', '6']),
    'zero-start-nstep3': ('zero-start with 3-step returns (--n-step 3: the critic sums three '
                          'rewards before it bootstraps, as the 3-minute general recipe)',
                          [*SAFE_START, '--n-step', '3']),
    'history-4-penalty-privileged-nstep3': ('history-4-penalty-privileged with 3-step returns',
                                            [*SAFE_START, '--residual-history', '4',
                                             '--action-penalty', '0.2', '--critic-extra', '6',
                                             '--n-step', '3']),
}


def command(name: str) -> list[str]:
    return ['omni-train', *REALISTIC_DDPG, *RECIPES[name][1], '--out', str(RUNS / name),
            '--no-progress']


def train_all(names: list[str]) -> float:
    RUNS.mkdir(parents=True, exist_ok=True)
    start = time.perf_counter()
    procs = []
    for name in names:
        cmd = command(name)
        cmd[0] = str(Path(sys.executable).parent / cmd[0])
        progress(f'{name}: training (log {RUNS / name}.log)')
        procs.append((name, subprocess.Popen(cmd, stdout=(RUNS / f'{name}.log').open('w'),
                                             stderr=subprocess.STDOUT)))
    for name, p in procs:
        if p.wait() != 0:
            raise SystemExit(f'{name}: omni-train failed; see {RUNS / name}.log')
    return time.perf_counter() - start


def collect(names: list[str]) -> dict[str, Any]:
    learners = {}
    for name in names:
        what = RECIPES[name][0]
        path = RUNS / name / 'eval.jsonl'
        if not path.exists():
            raise SystemExit(f'{path}: missing; run without --collect first')
        evals = [json.loads(line) for line in path.read_text().splitlines()]
        if evals[0]['step'] != 0:
            raise SystemExit(f'{path}: no evaluation at step 0 (the base alone)')
        base = evals[0]['rmse_m']
        best = min(evals, key=lambda e: e['rmse_m'])
        learners[name] = {
            'tries': what, 'command': ' '.join(command(name)),
            'curve': [{'step': e['step'], 'rmse_m': e['rmse_m'],
                       'slip_share': e.get('slip_share')} for e in evals],
            'base_alone_m': base, 'best_step': best['step'], 'best_m': best['rmse_m'],
            'last_m': evals[-1]['rmse_m'], 'best_over_base': best['rmse_m'] / base,
            'last_over_base': evals[-1]['rmse_m'] / base}
    return {'learners': learners}


def markdown(r: dict[str, Any], command_line: str) -> str:
    lines = ['# Learners on the realistic plant: validation curves', '', f'    {command_line}',
             '', "Median RMSE on the trainer's validation set (cm); step 0 is the PID base "
             'alone (the actor starts at zero).', '']
    steps = sorted({c['step'] for v in r['learners'].values() for c in v['curve']})
    lines += ['| recipe | ' + ' | '.join(f'{s // 1000}k' for s in steps) + ' | best / base |',
              '|---' * (len(steps) + 2) + '|']
    for name, v in r['learners'].items():
        by = {c['step']: c['rmse_m'] for c in v['curve']}
        cells = [f'{100 * by[s]:.3f}' if s in by else '' for s in steps]
        lines.append(f'| {name} | ' + ' | '.join(cells) + f' | {v["best_over_base"]:.3f} |')
    lines += ['']
    for name, v in r['learners'].items():
        lines.append(f'* `{name}`: {v["tries"]}.')
    return '\n'.join(lines) + '\n'


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split('\n')[0])
    ap.add_argument('--collect', action='store_true', help='only collect the runs there')
    ap.add_argument('--only', nargs='+', choices=tuple(RECIPES), default=None, metavar='NAME',
                    help='train (or collect) these recipes only; the others keep the curves '
                         'already in OUT/learners.json')
    ap.add_argument('--out', type=Path, default=OUT)
    args = ap.parse_args(argv)
    names = args.only or list(RECIPES)
    wall = None if args.collect else train_all(names)
    result = collect(names)
    if args.only:
        kept = args.out / 'learners.json'
        if not kept.exists():
            raise SystemExit(f'{kept}: missing; --only adds to an earlier record')
        earlier = json.loads(kept.read_text())
        result = {'learners': {**{k: v for k, v in earlier['learners'].items()
                                  if k not in names}, **result['learners']}}
        result['runs'] = {**earlier.get('runs', {}),
                          **{k: ' '.join(argv if argv is not None else sys.argv[1:])
                             for k in names}}
    if wall is not None:
        result['wall_s'] = round(wall, 1)
    for name, v in result['learners'].items():
        progress(f'{name}: base {100 * v["base_alone_m"]:.3f} cm, best {100 * v["best_m"]:.3f} '
                 f'cm at step {v["best_step"]}, last {100 * v["last_m"]:.3f} cm')
    write_study(args.out, 'learners', 'realistic_learners', argv, result, markdown)
    return 0


if __name__ == '__main__':
    sys.exit(main())
