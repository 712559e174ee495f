"""omni-sweep: seeds and hyperparameter searches of omni-train runs, on Ray Tune.

    omni-sweep sweep.yaml [--out sweeps/NAME] [--address HOST:PORT] [--cpus N]

Each trial is an ordinary omni-train run (`omni_ddpg_agent.train.Trainer`) with its own run
folder, ``OUT/runs/<trial id>/`` (checkpoints, TensorBoard, CSV, ``eval.jsonl``, actors),
reported to Tune after each evaluation. Without ``--address`` a local Ray is started on
this machine (``--cpus``, default all; one CPU and one torch thread per trial); with it,
the trials run on that existing Ray cluster (``OUT`` must then be on a filesystem that
every node sees).

The sweep file (YAML)::

    name: circle-lr            # default: the file's stem; OUT defaults to sweeps/<name>
    settings:                  # TrainSettings fields fixed for every trial (a preset first,
      task: circle             #   as omni-train: its values, then these)
      eval_every: 2000
    space:                     # TrainSettings fields to vary
      actor_lr: {loguniform: [1.0e-4, 1.0e-3]}
      batch_size: {grid: [64, 128]}
      noise: {choice: [gaussian, ou]}
      tau: {uniform: [0.002, 0.01]}
    seeds: [0, 1]              # every setting once per seed (default [0])
    samples: 1                 # draws of the choice/uniform/loguniform fields per grid point
    metric: rmse               # rmse: the evaluation RMSE (m; for task random the median
                               #   over the validation references); suite: the evaluation
                               #   suite's median RMSE of the trial's best actor, once at
                               #   its end (omni_ddpg_agent.suite)
    budget: {steps: 20000, minutes: 2}   # per trial: environment steps, wall-time limit
    asha: {grace_period: 2, reduction_factor: 2}  # optional early stopping, in evaluations
    cpus_per_trial: 1

Killed and run again with the same command, the sweep continues (Tune's restore): finished
and failed trials are kept, unfinished ones resume from their run's checkpoint. A trial that
fails (an invalid setting, a NaN stop) is reported as failed; the others go on.

Writes into ``OUT``: ``results.md`` and ``results.csv`` (per trial: status, the varied
settings, seed, best metric, steps, training time), ``curves.png`` (the evaluation RMSE of
every trial against steps), ``best/`` (the best trial's ``actor.pt``, ``actor.onnx``,
``settings.json``, ``summary.json`` and ``trial.json``), ``sweep.json`` (the sweep as read,
compared on a rerun) and ``tune/`` (Tune's experiment).

Exit status: 0 when a trial gave a best actor, 1 when none did (every trial failed or
was stopped), 2 for a sweep file that cannot be run or a folder that holds another sweep.

Ray is optional (requirements-scale.txt): only this module imports it, and only in
functions.
"""

from __future__ import annotations

import argparse
import csv
import dataclasses
import hashlib
import json
import math
import os
import shutil
import sys
from pathlib import Path
from typing import Any

from .run_log import read_evals
from .settings import PRESETS, TrainSettings

DISTRIBUTIONS = ('grid', 'choice', 'uniform', 'loguniform')
METRICS = ('rmse', 'suite')
KEYS = {'name', 'settings', 'space', 'seeds', 'samples', 'metric', 'budget', 'asha',
        'cpus_per_trial'}
#: fields the sweep sets itself in every trial
OWNED = {'seed', 'steps', 'max_minutes', 'out', 'progress', 'threads'}
EXPERIMENT = 'tune'
NO_RAY = ('omni-sweep needs Ray Tune, an optional extra: pip install -r requirements-scale.txt '
          '-c constraints.txt')


class SweepError(ValueError):
    """A sweep file that cannot be run, or a sweep folder that holds another sweep."""


# --- the sweep file ------------------------------------------------------------------------

def load_sweep(path: Path) -> dict[str, Any]:
    """The sweep file ``path`` read and checked (`check_sweep`), its defaults filled in."""
    import yaml
    try:
        raw = yaml.safe_load(path.read_text())
    except OSError as err:
        raise SweepError(f'cannot read the sweep file: {err}') from None
    except yaml.YAMLError as err:
        raise SweepError(f'{path} is not YAML: {err}') from None
    if not isinstance(raw, dict):
        raise SweepError(f'{path}: a sweep file is a mapping (name, settings, space, ...)')
    raw.setdefault('name', path.stem)
    return check_sweep(raw)


def check_sweep(raw: dict[str, Any]) -> dict[str, Any]:
    """The sweep with its defaults; SweepError naming what is wrong. The settings' values
    are not validated here: a trial with a bad value fails and is reported as failed."""
    unknown = set(raw) - KEYS
    if unknown:
        raise SweepError(f'unknown sweep keys {sorted(unknown)}; known: {sorted(KEYS)}')
    names = {f.name for f in dataclasses.fields(TrainSettings)}
    sweep = {'name': str(raw.get('name') or 'sweep'), 'settings': dict(raw.get('settings') or {}),
             'space': dict(raw.get('space') or {}), 'seeds': raw.get('seeds', [0]),
             'samples': raw.get('samples', 1), 'metric': raw.get('metric', 'rmse'),
             'budget': dict(raw.get('budget') or {}), 'asha': raw.get('asha'),
             'cpus_per_trial': raw.get('cpus_per_trial', 1)}
    for key in ('settings', 'space'):
        bad = set(sweep[key]) - names
        if bad:
            raise SweepError(f'{key}: {sorted(bad)} are not TrainSettings fields '
                             '(omni-train --help lists them, as --flag-names)')
        owned = set(sweep[key]) & OWNED
        if owned:
            raise SweepError(f'{key}: {sorted(owned)} are set by the sweep (seeds, budget, '
                             'cpus_per_trial)')
    both = set(sweep['settings']) & set(sweep['space'])
    if both:
        raise SweepError(f'{sorted(both)} are both fixed (settings) and varied (space)')
    for field, dist in sweep['space'].items():
        if not (isinstance(dist, dict) and len(dist) == 1
                and next(iter(dist)) in DISTRIBUTIONS):
            raise SweepError(f'space.{field}: one of {{grid: [...]}}, {{choice: [...]}}, '
                             f'{{uniform: [low, high]}}, {{loguniform: [low, high]}}; '
                             f'got {dist!r}')
        (kind, values), = dist.items()
        if not isinstance(values, list) or not values:
            raise SweepError(f'space.{field}.{kind}: a non-empty list, got {values!r}')
        if kind in ('uniform', 'loguniform'):
            if len(values) != 2 or not all(isinstance(v, (int, float)) for v in values) \
                    or not values[0] < values[1]:
                raise SweepError(f'space.{field}.{kind}: [low, high] numbers with low < high, '
                                 f'got {values!r}')
            if kind == 'loguniform' and values[0] <= 0:
                raise SweepError(f'space.{field}.loguniform: low must be > 0, got {values[0]}')
    seeds = sweep['seeds']
    if not (isinstance(seeds, list) and seeds and all(isinstance(s, int) for s in seeds)):
        raise SweepError(f'seeds: a non-empty list of integers, got {seeds!r}')
    if not (isinstance(sweep['samples'], int) and sweep['samples'] > 0):
        raise SweepError(f"samples: a positive integer, got {sweep['samples']!r}")
    if sweep['metric'] not in METRICS:
        raise SweepError(f"metric: one of {METRICS}, got {sweep['metric']!r}")
    budget = sweep['budget']
    if set(budget) - {'steps', 'minutes'}:
        raise SweepError(f'budget: steps and minutes only, got {sorted(budget)}')
    if not (isinstance(budget.get('steps', 1), int) and budget.get('steps', 1) > 0):
        raise SweepError(f"budget.steps: a positive integer, got {budget['steps']!r}")
    if not (isinstance(budget.get('minutes', 0), (int, float)) and budget.get('minutes', 0) >= 0):
        raise SweepError(f"budget.minutes: a number >= 0, got {budget['minutes']!r}")
    asha = sweep['asha']
    if asha is not None:
        if not isinstance(asha, dict) or set(asha) - {'grace_period', 'reduction_factor'}:
            raise SweepError(f'asha: a mapping of grace_period and reduction_factor, got {asha!r}')
        sweep['asha'] = {'grace_period': int(asha.get('grace_period', 1)),
                         'reduction_factor': float(asha.get('reduction_factor', 2))}
        if sweep['asha']['grace_period'] < 1 or sweep['asha']['reduction_factor'] <= 1:
            raise SweepError('asha: grace_period >= 1 and reduction_factor > 1')
    if not (isinstance(sweep['cpus_per_trial'], int) and sweep['cpus_per_trial'] > 0):
        raise SweepError(f"cpus_per_trial: a positive integer, got {sweep['cpus_per_trial']!r}")
    preset = sweep['settings'].get('preset', 'default')
    if preset not in PRESETS:
        raise SweepError(f'settings.preset must be one of {sorted(PRESETS)}, got {preset!r}')
    return sweep


def base_settings(sweep: dict[str, Any]) -> dict[str, Any]:
    """The fields every trial shares: the preset's, the sweep's settings, the budget."""
    s = sweep['settings']
    base = {**PRESETS[s.get('preset', 'default')], **s, 'progress': False,
            'threads': sweep['cpus_per_trial']}
    if 'steps' in sweep['budget']:
        base['steps'] = sweep['budget']['steps']
    if 'minutes' in sweep['budget']:
        base['max_minutes'] = float(sweep['budget']['minutes'])
    return base


def trial_settings(sweep: dict[str, Any], config: dict[str, Any], out: Path) -> TrainSettings:
    """One trial's settings (ValueError on a bad value, naming it)."""
    d = {**base_settings(sweep), **config, 'out': str(out)}
    defaults = TrainSettings()
    for k, v in d.items():  # YAML lists for tuple fields (hidden)
        if isinstance(getattr(defaults, k, None), tuple) and isinstance(v, list):
            d[k] = tuple(v)
    return TrainSettings.from_dict(d)


def param_space(sweep: dict[str, Any]) -> dict[str, Any]:
    """Tune's search space: the varied fields and the seeds (a grid)."""
    from ray import tune
    defaults = TrainSettings()
    space: dict[str, Any] = {}
    for field, dist in sweep['space'].items():
        (kind, values), = dist.items()
        integer = type(getattr(defaults, field)) is int
        if kind == 'grid':
            space[field] = tune.grid_search(values)
        elif kind == 'choice':
            space[field] = tune.choice(values)
        elif kind == 'uniform':
            space[field] = tune.randint(int(values[0]), int(values[1]) + 1) if integer \
                else tune.uniform(*values)
        else:
            space[field] = tune.lograndint(int(values[0]), int(values[1]) + 1) if integer \
                else tune.loguniform(*values)
    space['seed'] = tune.grid_search(sweep['seeds'])
    return space


# --- one trial (runs in a Ray worker) -------------------------------------------------------

def _scalars(row: dict[str, Any]) -> dict[str, Any]:
    """The numbers of an evaluation row (what Tune gets)."""
    return {k: v for k, v in row.items()
            if isinstance(v, (int, float)) and not isinstance(v, bool)}


def suite_median(actor: Path) -> float:
    """The evaluation suite's median RMSE (m) of an actor file, over the entries it can run."""
    from statistics import median

    from .suite import run_suite
    result = run_suite(str(actor))
    rmses = [e['nominal']['rmse_m'] for e in result['entries'] if e['status'] == 'ok']
    if not rmses:
        raise ValueError(f'{actor}: no suite entry could be run')
    return float(median(rmses))


def run_trial(config: dict[str, Any], sweep: dict[str, Any], out: str) -> None:
    """One trial: an omni-train run in ``out/runs/<trial id>``, reported to Tune after each
    evaluation (``rmse_m``, ``best_rmse_m``, ``step``, ...). Resumes the run from its
    checkpoint where one is there (a sweep that was stopped); a run that had finished is not
    trained again, its result is reported. An error is written to the run's ``error.txt``
    and raised (Tune marks the trial failed)."""
    from ray import tune

    from . import checkpoint as ckpt
    from .train import Trainer
    trial_id = tune.get_context().get_trial_id()
    run = Path(out) / 'runs' / trial_id
    run.mkdir(parents=True, exist_ok=True)
    (run / 'trial.json').write_text(json.dumps({'trial_id': trial_id, 'config': config},
                                               indent=2) + '\n')
    try:
        summary_path = run / 'summary.json'
        if not summary_path.exists():
            if (run / ckpt.FILE).exists():
                trainer = Trainer.resume(run)
            else:
                s = trial_settings(sweep, config, run)
                trainer = Trainer(s, run)
                (run / 'settings.json').write_text(json.dumps(s.to_dict(), indent=2))

            def report(row: dict[str, Any]) -> None:
                tune.report({**_scalars(row), 'best_rmse_m': trainer.best_rmse})

            trainer.on_evaluation = report
            trainer.run()
        summary = json.loads(summary_path.read_text())
        final = dict(_scalars(summary['last_eval'] or {}))
        final['best_rmse_m'] = summary['best_eval']['rmse_m'] if summary['best_eval'] \
            else math.nan
        final['done'] = True
        if sweep['metric'] == 'suite':
            final['suite_median_rmse_m'] = suite_median(run / 'actor.pt')
            (run / 'suite_median.json').write_text(json.dumps(
                {'suite_median_rmse_m': final['suite_median_rmse_m']}) + '\n')
        tune.report(final)
    except Exception as err:
        (run / 'error.txt').write_text(f'{type(err).__name__}: {err}\n')
        raise


def trial_dirname(trial: Any) -> str:
    """Tune's folder of a trial: its id (as its run folder's name)."""
    return str(trial.trial_id)


# --- results ---------------------------------------------------------------------------------

def trial_rows(out: Path, sweep: dict[str, Any], statuses: dict[str, str]) -> list[dict[str, Any]]:
    """Per trial (by id): status ('done', 'stopped' early by ASHA, 'failed', or Tune's
    status), its config, best metric, steps, training time and error."""
    rows = []
    for trial_id in sorted(statuses):
        run = out / 'runs' / trial_id
        rec = json.loads((run / 'trial.json').read_text()) if (run / 'trial.json').exists() \
            else {'config': {}}
        evals = read_evals(run)
        error = (run / 'error.txt').read_text().strip() if (run / 'error.txt').exists() else ''
        status = statuses[trial_id]
        summary = json.loads((run / 'summary.json').read_text()) \
            if (run / 'summary.json').exists() else None
        if status == 'ERROR':
            state = 'failed'
        elif status == 'TERMINATED':
            state = 'done' if summary else 'stopped'
        else:
            state = status.lower()
        best_rmse = min((e['rmse_m'] for e in evals), default=None)
        suite = None
        if (run / 'suite_median.json').exists():
            suite = json.loads((run / 'suite_median.json').read_text())['suite_median_rmse_m']
        metric = suite if sweep['metric'] == 'suite' else best_rmse
        if state == 'failed':
            metric = None
        rows.append({
            'trial': trial_id, 'status': state,
            **{k: rec['config'].get(k) for k in sweep['space']},
            'seed': rec['config'].get('seed'),
            'metric': metric, 'best_rmse_m': best_rmse,
            'steps': summary['steps'] if summary else (evals[-1]['step'] if evals else 0),
            'time_s': summary['wall_time_s'] if summary else
            (evals[-1]['wall_time_s'] if evals else 0.0),
            'error': error or (f'Tune status {status}' if state == 'failed' else ''),
        })
    return rows


def metric_name(sweep: dict[str, Any]) -> str:
    return 'suite_median_rmse_m' if sweep['metric'] == 'suite' else 'best_rmse_m'


def write_results(out: Path, sweep: dict[str, Any], rows: list[dict[str, Any]]) -> dict | None:
    """``results.csv``, ``results.md``, ``curves.png`` and ``best/``; the best row."""
    name = metric_name(sweep)
    extra = [] if name == 'best_rmse_m' else ['best_rmse_m']  # the evaluations' best too
    cols = ['trial', 'status', *sweep['space'], 'seed', name, *extra, 'steps', 'time_s',
            'error']
    table = [{**{c: r.get(c) for c in cols if c in r}, name: r['metric']} for r in rows]
    with open(out / 'results.csv', 'w', newline='') as f:
        w = csv.DictWriter(f, fieldnames=cols)
        w.writeheader()
        for r in table:
            w.writerow({c: '' if r.get(c) is None else r[c] for c in cols})

    def cell(c: str, v: Any) -> str:
        if v is None or v == '':
            return '-'
        if c in (name, 'best_rmse_m'):
            return f'{100 * v:.2f}'
        if c == 'time_s':
            return f'{v:.1f}'
        if isinstance(v, float):
            return f'{v:.4g}'
        return str(v).replace('|', '/')

    heads = [f'{c[:-2]} [cm]' if c in (name, 'best_rmse_m') else
             ('time [s]' if c == 'time_s' else c) for c in cols]
    ok = [r for r in rows if r['metric'] is not None and math.isfinite(r['metric'])]
    best = min(ok, key=lambda r: r['metric']) if ok else None
    failed = sum(r['status'] == 'failed' for r in rows)
    lines = [f"# Sweep {sweep['name']}", '',
             f"{len(rows)} trials: {sum(r['status'] == 'done' for r in rows)} done, "
             f"{sum(r['status'] == 'stopped' for r in rows)} stopped early, {failed} failed. "
             f"Metric: {name} (lower is better).", '',
             '| ' + ' | '.join(heads) + ' |', '|' + '---|' * len(heads)]
    lines += ['| ' + ' | '.join(cell(c, r.get(c)) for c in cols) + ' |' for r in table]
    if best:
        lines += ['', f"Best: trial {best['trial']} ({name} {100 * best['metric']:.2f} cm); "
                      'its actor and settings in best/.']
    (out / 'results.md').write_text('\n'.join(lines) + '\n')
    plot_curves(out, sweep, rows)
    best_dir = out / 'best'
    if best_dir.exists():
        shutil.rmtree(best_dir)
    if best:
        run = out / 'runs' / best['trial']
        best_dir.mkdir()
        for f in ('actor.pt', 'actor.onnx', 'settings.json', 'summary.json', 'trial.json'):
            if (run / f).exists():
                shutil.copy2(run / f, best_dir / f)
        (best_dir / 'trial.json').write_text(json.dumps(
            {**json.loads((run / 'trial.json').read_text()), 'metric': name,
             'value': best['metric']}, indent=2) + '\n')
    return best


def plot_curves(out: Path, sweep: dict[str, Any], rows: list[dict[str, Any]]) -> None:
    """``curves.png``: the evaluation RMSE (cm, log) of every trial against steps."""
    import matplotlib
    matplotlib.use('Agg')
    import matplotlib.pyplot as plt
    fig, ax = plt.subplots(figsize=(9, 5))
    for r in rows:
        evals = read_evals(out / 'runs' / r['trial'])
        if not evals:
            continue
        varied = ', '.join(f'{k}={r[k]:.3g}' if isinstance(r[k], float) else f'{k}={r[k]}'
                           for k in sweep['space'])
        ax.semilogy([e['step'] for e in evals], [100 * e['rmse_m'] for e in evals],
                    '--' if r['status'] == 'failed' else '-', marker='o', ms=3,
                    label=f"{r['trial']} seed {r['seed']}" + (f' ({varied})' if varied else '')
                    + ('' if r['status'] == 'done' else f" [{r['status']}]"))
    ax.set_xlabel('environment steps')
    ax.set_ylabel('evaluation RMSE [cm]')
    ax.set_title(f"sweep {sweep['name']}")
    if ax.lines:
        ax.legend(fontsize=7)
    fig.tight_layout()
    fig.savefig(out / 'curves.png', dpi=110)
    plt.close(fig)


# --- the sweep -------------------------------------------------------------------------------

def ray_temp_dir(out: Path) -> Path:
    """A short folder for the local Ray's sessions and sockets (unix socket paths are
    limited to about 107 bytes)."""
    digest = hashlib.sha1(str(out.resolve()).encode()).hexdigest()[:8]
    return Path('/tmp') / f'omni-sweep-{digest}'


def is_loopback(address: str) -> bool:
    """Whether a Ray address (HOST:PORT, ray://HOST:PORT) names this machine's loopback."""
    host = address.split('://')[-1].rsplit(':', 1)[0].strip('[]')
    return host in ('127.0.0.1', 'localhost', '::1')


def start_ray(out: Path, address: str | None, cpus: int | None) -> Any:
    """Ray, usage statistics off: connected to ``address``, or a local one on loopback
    with ``cpus`` CPUs, no dashboard, its temp folder `ray_temp_dir`."""
    os.environ['RAY_USAGE_STATS_ENABLED'] = '0'
    if not address or is_loopback(address):
        # A single-node Ray: its node address, and so every server's, is the loopback one
        # (Ray otherwise turns 127.0.0.1 into the machine's outward address, listens and
        # connects there); the switch is read when ray is imported.
        os.environ['RAY_ENABLE_WINDOWS_OR_OSX_CLUSTER'] = '0'
    if not address:
        os.environ.pop('RAY_ADDRESS', None)
    os.environ.setdefault('TUNE_GLOBAL_CHECKPOINT_S', '1')  # experiment state every second
    os.environ.setdefault('RAY_AIR_NEW_OUTPUT', '0')
    try:
        import ray
    except ImportError:
        raise SystemExit(f'omni-sweep: error: {NO_RAY}') from None
    if address:
        ray.init(address=address, log_to_driver=False)
    else:
        ray.init(num_cpus=cpus or os.cpu_count(), include_dashboard=False,
                 _node_ip_address='127.0.0.1', _temp_dir=str(ray_temp_dir(out)),
                 object_store_memory=100 * 1024 * 1024, log_to_driver=False,
                 configure_logging=False)
    return ray


def run_sweep(sweep: dict[str, Any], out: Path, address: str | None = None,
              cpus: int | None = None) -> dict[str, Any]:
    """Run (or continue) the sweep into ``out``; the results (`write_results`) and the
    trials' rows."""
    out = out.resolve()
    out.mkdir(parents=True, exist_ok=True)
    stored = out / 'sweep.json'
    if stored.exists() and json.loads(stored.read_text()) != sweep:
        raise SweepError(f'{out} holds another sweep (its sweep.json differs from this file); '
                         'use another --out')
    stored.write_text(json.dumps(sweep, indent=2) + '\n')
    ray = start_ray(out, address, cpus)
    try:
        from ray import tune
        trainable = tune.with_resources(
            tune.with_parameters(run_trial, sweep=sweep, out=str(out)),
            {'cpu': sweep['cpus_per_trial']})
        path = out / EXPERIMENT
        if tune.Tuner.can_restore(str(path)):
            print(f'omni-sweep: continuing the sweep in {out}', file=sys.stderr)
            tuner = tune.Tuner.restore(str(path), trainable, resume_unfinished=True,
                                       resume_errored=False, restart_errored=False)
        else:
            scheduler = None
            if sweep['asha']:
                base, defaults = base_settings(sweep), TrainSettings()
                steps = base.get('steps', defaults.steps)
                every = base.get('eval_every', defaults.eval_every)
                scheduler = tune.schedulers.ASHAScheduler(
                    time_attr='training_iteration', metric='rmse_m', mode='min',
                    max_t=max(1, steps // every) + 1, **sweep['asha'])
            tuner = tune.Tuner(
                trainable, param_space=param_space(sweep),
                tune_config=tune.TuneConfig(num_samples=sweep['samples'], scheduler=scheduler,
                                            trial_dirname_creator=trial_dirname),
                run_config=tune.RunConfig(name=EXPERIMENT, storage_path=str(out), verbose=1,
                                          failure_config=tune.FailureConfig(max_failures=0)))
        grid = tuner.fit()
        statuses = {}
        for result in grid:
            trial_id = Path(result.path).name
            statuses[trial_id] = 'ERROR' if result.error else 'TERMINATED'
    finally:
        ray.shutdown()
        if not address:  # the local Ray's sessions and logs (Tune's are in OUT/tune)
            shutil.rmtree(ray_temp_dir(out), ignore_errors=True)
    rows = trial_rows(out, sweep, statuses)
    best = write_results(out, sweep, rows)
    return {'rows': rows, 'best': best}


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(prog='omni-sweep', description=__doc__.split('\n')[0])
    ap.add_argument('sweep', type=Path, help='the sweep file (YAML; see the module docstring)')
    ap.add_argument('--out', type=Path, default=None,
                    help='sweep folder (default: sweeps/<name>); rerun with the same to continue')
    ap.add_argument('--address', default=None,
                    help="an existing Ray cluster's address (HOST:PORT or 'auto'); default: a "
                         'local Ray on this machine')
    ap.add_argument('--cpus', type=int, default=None,
                    help='CPUs of the local Ray (default: all of this machine)')
    args = ap.parse_args(argv)
    if args.cpus is not None and args.cpus < 1:
        ap.error('--cpus must be positive')
    try:
        sweep = load_sweep(args.sweep)
        out = args.out or Path('sweeps') / sweep['name']
        result = run_sweep(sweep, out, args.address, args.cpus)
    except SweepError as err:
        print(f'omni-sweep: error: {err}', file=sys.stderr)
        return 2
    rows, best = result['rows'], result['best']
    print((out / 'results.md').read_text())
    print(json.dumps({'trials': len(rows),
                      'done': sum(r['status'] == 'done' for r in rows),
                      'stopped': sum(r['status'] == 'stopped' for r in rows),
                      'failed': sum(r['status'] == 'failed' for r in rows),
                      'best': best and {'trial': best['trial'],
                                        metric_name(sweep): best['metric']},
                      'out': str(out)}))
    return 0 if best else 1


if __name__ == '__main__':
    sys.exit(main())
