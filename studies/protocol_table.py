"""Every controller on the evaluation protocol (docs/protocol.md) and what learning adds:
the table and figure of docs/learning_vs_baselines.md.

    python -m studies.protocol_table [--run] [--jobs 2] [--only NAME,NAME]
        [--out studies/results/protocol]

With ``--run`` each controller of `CONTROLLERS` that has no finished record in
``OUT/<name>/`` runs the protocol there (``omni-eval --protocol``, one process per
controller, ``--jobs`` at a time; an interrupted one goes on where it stopped). Then the
records are collected: per plant set the median and 90th percentile with their 95 %
intervals, the best deployable baseline (lowest median; the oracle is not deployable), the
oracle's gap, and for each learned controller the issue's bars: its median at most the best
baseline's minus half the gap to the oracle, its 90th percentile no worse than the best
baseline's, its median at most 0.8 x its own base's, with the verdicts (better, worse, tie:
a margin under 1 mm or inside an interval) against each baseline. Writes
``OUT/comparison.json``, ``OUT/README.md`` and ``OUT/comparison.png``.
"""

from __future__ import annotations

import argparse
import json
import multiprocessing
import os
import subprocess
import sys
import time
from pathlib import Path
from typing import Any

from studies.study_output import progress

DEFAULT_OUT = Path('studies/results/protocol')
POLICIES = Path('ros_ws/src/omni_ddpg_agent/policies')
BASELINES = POLICIES / 'baselines'
#: name: (policy, base_only, kind) with kind 'baseline', 'oracle', 'learned' or 'diagnostic'
#: (not deployable and not the floor: the oracle's halves)
CONTROLLERS: dict[str, tuple[str, bool, str]] = {
    'pid': (str(BASELINES / 'pid.json'), False, 'baseline'),
    'mpc': (str(BASELINES / 'mpc.json'), False, 'baseline'),
    'mpc-sysid': (str(BASELINES / 'mpc-sysid.json'), False, 'baseline'),
    'mpc-oracle': (str(BASELINES / 'mpc-oracle.json'), False, 'oracle'),
    'mpc-truestate': (str(BASELINES / 'mpc-truestate.json'), False, 'diagnostic'),
    'mpc-truemodel': (str(BASELINES / 'mpc-truemodel.json'), False, 'diagnostic'),
    'realistic tracker': (str(POLICIES / 'ablations' / 'realistic_ddpg.pt'), False, 'learned'),
    'general tracker': (str(POLICIES / 'general_ddpg.pt'), False, 'learned'),
    'its base alone': (str(POLICIES / 'general_ddpg.pt'), True, 'baseline'),
    'computed-torque': (str(BASELINES / 'computed-torque.json'), False, 'baseline'),
}
#: the oracle's name (the floor the issue's bar is measured from)
ORACLE = next(n for n, (_, _, kind) in CONTROLLERS.items() if kind == 'oracle')
#: a learned controller's own base (the residual's classical controller alone)
OWN_BASE = {'general tracker': 'its base alone', 'realistic tracker': 'pid'}


def _slug(name: str) -> str:
    return name.replace(' ', '_')


def run_one(name: str, out: Path) -> tuple[str, float]:
    """``omni-eval --protocol`` for one controller (a subprocess, its log beside)."""
    policy, base_only, _ = CONTROLLERS[name]
    folder = out / _slug(name)
    folder.mkdir(parents=True, exist_ok=True)
    cmd = [sys.executable, '-m', 'omni_ddpg_agent.cli.evaluate', '--protocol', '--policy',
           policy, '--out', str(folder)] + (['--base-only'] if base_only else [])
    start = time.perf_counter()
    with (folder / 'run.log').open('a') as log:
        subprocess.run(cmd, stdout=log, stderr=subprocess.STDOUT, check=True,
                       env={**os.environ, 'OMP_NUM_THREADS': '1'})
    return name, time.perf_counter() - start


def _run(args: tuple[str, Path]) -> tuple[str, float]:
    return run_one(*args)


def _bar(best_m: float, floor_m: float) -> float:
    """The issue's median bar: the best baseline's median minus half its gap to the floor."""
    return best_m - 0.5 * (best_m - floor_m)


def collect(out: Path) -> dict[str, Any]:
    from omni_ddpg_agent.evaluation.protocol import verdict

    records = {}
    for name in CONTROLLERS:
        path = out / _slug(name) / 'protocol.json'
        if path.exists():
            records[name] = json.loads(path.read_text())
    sets: list[str] = []
    for r in records.values():
        sets += [s for s in r['plant_sets'] if s not in sets]
    analysis: dict[str, Any] = {}
    for s in sets:
        have = {n: r['plant_sets'][s]['rmse_m_summary'] for n, r in records.items()
                if s in r['plant_sets']}
        deployable = {n: v for n, v in have.items() if CONTROLLERS[n][2] == 'baseline'}
        if not deployable:
            continue
        best = min(deployable, key=lambda n: deployable[n]['median'])
        oracle = ORACLE if ORACLE in have else None
        row: dict[str, Any] = {'best_baseline': best,
                               'best_median_m': deployable[best]['median'],
                               'best_p90_m': deployable[best]['p90']}
        if oracle:
            row['oracle_median_m'] = have[oracle]['median']
            row['bar_median_m'] = _bar(deployable[best]['median'], have[oracle]['median'])
        # the oracle's halves can beat it (its fitted true model predicts worse than the
        # nominal one): the lowest non-deployable median is the floor actually measured
        floor = min((n for n in have if CONTROLLERS[n][2] in ('oracle', 'diagnostic')),
                    key=lambda n: have[n]['median'], default=None)
        if floor:
            row['floor'] = floor
            row['floor_median_m'] = have[floor]['median']
            row['bar_from_floor_m'] = _bar(deployable[best]['median'], have[floor]['median'])
        learned = {}
        for n, v in have.items():
            if CONTROLLERS[n][2] != 'learned':
                continue
            own = OWN_BASE.get(n)
            checks = {'verdicts': {b: verdict(v, have[b]) for b in deployable}}
            if 'bar_median_m' in row:
                checks['median_bar_met'] = v['median'] <= row['bar_median_m']
            if 'bar_from_floor_m' in row:
                checks['floor_bar_met'] = v['median'] <= row['bar_from_floor_m']
            checks['p90_no_worse'] = v['p90'] <= deployable[best]['p90'] \
                or verdict(v, deployable[best], 'p90') == 'tie'
            if own in have:
                checks['own_base_ratio'] = v['median'] / have[own]['median']
                checks['own_base_bar_met'] = checks['own_base_ratio'] <= 0.8
            learned[n] = checks
        row['learned'] = learned
        analysis[s] = row
    return {'records': {n: {'policy': r['policy'], 'base_only': r['base_only'],
                            'not_run': r['not_run'], 'plant_sets': {
                                s: {k: v for k, v in d.items() if k != 'rmse_m'}
                                for s, d in r['plant_sets'].items()}}
                        for n, r in records.items()},
            'analysis': analysis, 'plant_sets': sets}


def readme(result: dict[str, Any], records: dict[str, Any]) -> str:
    from omni_ddpg_agent.evaluation.protocol import markdown
    lines = ['# Every controller on the evaluation protocol', '',
             f"`{result['command']}`", '',
             'Position RMSE on the ground truth (cm): median / 90th percentile over the '
             "plant set's episodes, each with its bootstrap 95 % interval "
             '([docs/protocol.md](../../../docs/protocol.md)). The oracle (`mpc-oracle`) '
             'runs on the true state and model: not deployable; its halves `mpc-truestate` '
             "(the nominal model on the true state) and `mpc-truemodel` (the true model on "
             "the EKF's state) are diagnostics, not deployable either.", '',
             markdown(records), '',
             "## The learned controller's bars", '']
    for s, row in result['analysis'].items():
        lines.append(f"**{s}**: best deployable baseline `{row['best_baseline']}` "
                     f"{100 * row['best_median_m']:.2f} cm")
        if 'oracle_median_m' in row:
            lines[-1] += (f", oracle {100 * row['oracle_median_m']:.2f} cm, bar "
                          f"{100 * row['bar_median_m']:.2f} cm")
        if row.get('floor') not in (None, ORACLE):
            lines[-1] += (f"; lowest non-deployable `{row['floor']}` "
                          f"{100 * row['floor_median_m']:.2f} cm, bar from it "
                          f"{100 * row['bar_from_floor_m']:.2f} cm")
        for n, c in row['learned'].items():
            verdicts = ', '.join(f'{v} than {b}' if v != 'tie' else f'tie with {b}'
                                 for b, v in c['verdicts'].items())
            own = (f"{c['own_base_ratio']:.2f} x its base "
                   f"({'met' if c['own_base_bar_met'] else 'missed'} 0.8)"
                   if 'own_base_ratio' in c else 'its base alone not run')
            lines.append(f"- {n}: median bar {'met' if c.get('median_bar_met') else 'missed'}"
                         f"; p90 {'no worse' if c['p90_no_worse'] else 'worse'}; {own}; "
                         f'{verdicts}')
        lines.append('')
    return '\n'.join(lines) + '\n'


def validation(policies: list[str], out: Path) -> dict[str, float]:
    """Each policy's median RMSE (m) on what the realistic trainer evaluates on (the
    validation draws 800000 paper and 800001 plausible x the validation references: never
    the protocol's), as `Trainer.evaluate` runs it; written to ``out/validation.json``."""
    import numpy as np

    from omni_ddpg_agent.evaluation.evaluate import make_controller
    from omni_ddpg_agent.evaluation.rollout import Plant, rollout
    from omni_ddpg_agent.training.settings import TrainSettings
    from omni_ddpg_agent.training.trainer import eval_tasks, evaluation_plants, sim_config

    s = TrainSettings(task='random', trajectory='{"max_yaw_rate": 2.5}', plant_family='both')
    result = {}
    for policy in policies:
        rmse = []
        for plant in evaluation_plants(s):
            for task in eval_tasks(s):
                ctrl, _, task = make_controller(policy, task)
                run = rollout(ctrl, task, Plant(
                    sim_config=sim_config(s), realistic=plant), settle=s.settle)
                rmse.append(run['metrics']['rmse_m'])
        result[policy] = float(np.median(rmse))
        progress(f'{policy}: validation median {100 * result[policy]:.3f} cm')
    out.mkdir(parents=True, exist_ok=True)
    path = out / 'validation.json'
    old = json.loads(path.read_text()) if path.exists() else {}
    path.write_text(json.dumps({**old, **result}, indent=1) + '\n')
    return result


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split('\n')[0])
    ap.add_argument('--out', type=Path, default=DEFAULT_OUT)
    ap.add_argument('--run', action='store_true', help='run the missing protocols first')
    ap.add_argument('--jobs', type=int, default=2)
    ap.add_argument('--only', default='', help='comma-separated controllers to run')
    ap.add_argument('--validation', nargs='+', metavar='POLICY',
                    help="only these policies' figures on the trainer's validation set "
                         '(OUT/validation.json)')
    args = ap.parse_args(argv)
    if args.validation:
        validation(args.validation, args.out)
        return 0
    names = [n for n in args.only.split(',') if n] or list(CONTROLLERS)
    unknown = set(names) - set(CONTROLLERS)
    if unknown:
        ap.error(f'unknown controllers {sorted(unknown)}; known: {list(CONTROLLERS)}')
    if args.run:
        todo = [n for n in names if not (args.out / _slug(n) / 'protocol.json').exists()]
        with multiprocessing.get_context('spawn').Pool(args.jobs) as pool:
            for name, wall in pool.imap_unordered(_run, [(n, args.out) for n in todo]):
                progress(f'{name}: protocol done in {wall:.0f} s')
    result = collect(args.out)
    result['command'] = 'python -m studies.protocol_table ' + ' '.join(
        sys.argv[1:] if argv is None else argv)
    records = {n: json.loads((args.out / _slug(n) / 'protocol.json').read_text())
               for n in result['records']}
    args.out.mkdir(parents=True, exist_ok=True)
    (args.out / 'comparison.json').write_text(json.dumps(result, indent=1) + '\n')
    (args.out / 'README.md').write_text(readme(result, records))
    from omni_ddpg_agent.evaluation.protocol import plot_protocol
    plot_protocol(records, args.out / 'comparison.png')
    print(f'wrote {args.out}/comparison.json, README.md, comparison.png')
    return 0


if __name__ == '__main__':
    sys.exit(main())
