"""Time to track: wall time and environment steps until the deterministic evaluation on
the circle reaches RMSE <= 5 cm and <= 2 cm, for omni-train against Stable-Baselines3's
DDPG and TD3 training on OmniTrack-v0, 3 seeds each, a fixed wall-time budget, in the
same run.

``--task random``: both learners train on the distribution of random references
(`omni_sim.distribution`, a new seeded reference every episode, ``OmniTrack-v0`` with
``task='random', resample=True``, the task omni-train builds for ``--task random``), and
the figure is the evaluation suite's median RMSE (`omni_ddpg_agent.evaluation.suite`: its 12
references, never trained on, nominal plant, after 5 s), evaluated every 10,000
environment steps on both sides (`suite_median`; at SB3's 50-60 steps/s with the zoo's
settings that is about 170-200 s of its training apart, which bounds how late its time to
a threshold can be read).

Same values on both sides, read from omni-train's defaults: network 128-128, batch 128,
gamma 0.99, tau 0.005, learning rates 1e-3, Gaussian action noise of 0.1, critic updates
per actor and target update (1 for DDPG, 2 for TD3: SB3's own values too; set on the
model from ours, since SB3's DDPG constructor takes none), the same task, reward and
observation. SB3 keeps its documented defaults for everything else (one
environment, one gradient step per environment step, learning_starts 100, buffer 1e6);
ours keeps its defaults (8 robots, 0.25 updates per step, learning_starts 5000). Both
run with one torch thread.
Evaluations (on the circle every 2,500 environment steps on both sides, the same
deterministic rollout code) are not counted in the wall time.

    python bench/time_to_track.py [--quick] [--budget 300] [--seeds 0 1 2]
        [--task circle|random] [--set FIELD=VALUE ...]   (the same comparison with other
        settings on both sides)

``--set drive=voltage``: both learners command the model's inputs u (u / u_max) through the
simulator's voltage drive, and both are evaluated on it (results:
``time_to_track.drive-voltage.json``).

``--ours-set FIELD=VALUE``: omni-train's settings changed on our side only: the recipe
chosen for the task on the tuning seeds (10-15) of ``bench/defaults_sweep.py``, never on
these seeds (``--ours-set gamma=0.98`` beside ``--sb3 zoo``: each side its tuned settings).

``--sb3 zoo``: SB3's learners get rl-baselines3-zoo's tuned hyperparameters instead of ours
(`ZOO`: the set its ``hyperparams/td3.yml`` and ``ddpg.yml`` give the low-dimensional
continuous-control tasks, Pendulum-v1, LunarLanderContinuous-v3 and BipedalWalker-v3: gamma
0.98, buffer 200,000, learning_starts 10,000, Gaussian noise 0.1, learning rate 1e-3, one
gradient step per environment step, network 400-300; SB3's batch of 256 and TD3's policy
delay of 2); results ``time_to_track[.random].sb3-zoo.json``.
"""

from __future__ import annotations

import argparse
import dataclasses
import functools
import json
import multiprocessing as mp
import os
import statistics
import sys
import tempfile
import time
from pathlib import Path
from typing import Any

sys.path.insert(0, str(Path(__file__).resolve().parent))
from _common import RESULTS, mm_rate, utc_now, versions, write  # noqa: E402

#: rl-baselines3-zoo (DLR-RM/rl-baselines3-zoo, hyperparams/td3.yml and ddpg.yml): the tuned
#: values shared by Pendulum-v1, LunarLanderContinuous-v3 and BipedalWalker-v3, the closest
#: tasks it tunes (low-dimensional continuous control); the rest SB3's defaults.
ZOO = {'gamma': 0.98, 'buffer_size': 200_000, 'learning_starts': 10_000, 'learning_rate': 1e-3,
       'train_freq': 1, 'gradient_steps': 1, 'net_arch': [400, 300], 'noise_std': 0.1}
THRESHOLDS = (0.05, 0.02)
#: the learners, ours and the two SB3 peers (``--learners`` runs some of them)
LEARNERS = ('ours', 'sb3_ddpg', 'sb3_td3')
PEERS = LEARNERS[1:]
#: Environment steps between evaluations, per task (the suite's 12 rollouts cost more).
EVAL_EVERY = {'circle': 2_500, 'random': 10_000}


@functools.cache
def _suite_tasks() -> tuple:
    """The suite's tasks, checked for feasibility once per process."""
    from omni_ddpg_agent.evaluation import suite
    return tuple(suite.check_entry(e) for e in suite.SUITE)


def suite_median(controller, plant=None) -> float:
    """The evaluation suite's median RMSE (nominal plant, after 5 s, on ``plant``'s
    drive) of ``controller``."""
    from omni_ddpg_agent.evaluation.rollout import rollout
    return statistics.median(rollout(controller, task, plant, settle=5.0)['metrics']['rmse_m']
                             for task in _suite_tasks())


def _first_hits(evals: list[dict]) -> dict:
    out = {}
    for thr in THRESHOLDS:
        hit = next((e for e in evals if e['rmse_m'] <= thr), None)
        out[f'{thr:g}'] = None if hit is None else {
            'wall_s': hit['train_wall_s'], 'steps': hit['step'], 'updates': hit['updates']}
    return out


def run_ours(seed: int, budget: float, overrides: dict | None = None,
             task: str = 'circle') -> dict:
    """omni-train's defaults (and ``overrides``, TrainSettings fields) on ``task`` until
    2 cm or ``budget`` s of training wall time."""
    import torch

    from omni_ddpg_agent.training.settings import TrainSettings
    from omni_ddpg_agent.training.trainer import Trainer
    torch.set_num_threads(1)
    with tempfile.TemporaryDirectory() as out:
        s = TrainSettings(task=task, seed=seed, steps=10_000_000, progress=False,
                          out=out, checkpoint_every=10_000_000, eval_every=EVAL_EVERY[task],
                          **(overrides or {}))
        s.validate()
        return _train_until_tracking(Trainer(s, Path(out)), budget)


def _train_until_tracking(t, budget: float) -> dict:
    from omni_ddpg_agent.evaluation.rollout import Plant
    from omni_ddpg_agent.training.trainer import sim_config
    s = t.s
    plant = Plant(sim_config=sim_config(s))  # the suite's rollouts on the run's drive
    t.open_logs()
    evals, train_wall, t0 = [], 0.0, time.monotonic()
    try:
        while train_wall < budget:
            t.step()
            if t.global_step % s.eval_every < s.envs:
                train_wall += time.monotonic() - t0
                if s.task == 'random':
                    rmse = suite_median(t.residual.controller(t.agent.act, t.env.action_scale),
                                        plant)
                else:
                    rmse = t.evaluate()['rmse_m']
                evals.append({'step': t.global_step, 'updates': t.agent.updates,
                              'train_wall_s': train_wall, 'rmse_m': rmse})
                if rmse <= min(THRESHOLDS):
                    break
                t0 = time.monotonic()
    finally:
        t.close_logs()
    return {'evals': evals, 'hits': _first_hits(evals)}


def run_sb3(algo: str, seed: int, budget: float, eval_every: int | None = None,
            overrides: dict | None = None, task: str = 'circle', zoo: bool = False) -> dict:
    import gymnasium as gym
    import numpy as np
    import torch
    from stable_baselines3 import DDPG, TD3
    from stable_baselines3.common.callbacks import BaseCallback
    from stable_baselines3.common.logger import Logger
    from stable_baselines3.common.noise import NormalActionNoise

    import omni_sim.envs  # noqa: F401
    from omni_ddpg_agent.control.policy_controller import PolicyController
    from omni_ddpg_agent.evaluation.rollout import Plant, rollout
    from omni_ddpg_agent.training.settings import TrainSettings
    from omni_ddpg_agent.training.trainer import sim_config, task_config
    from omni_sim.tracking import TaskConfig
    torch.set_num_threads(1)
    eval_every = eval_every or EVAL_EVERY[task]
    ours = TrainSettings(task=task, algo=algo, **(overrides or {}))
    assert ours.actor_lr == ours.critic_lr and ours.noise == 'gaussian'
    # the task omni-train builds from the same settings
    cfg = task_config(ours)
    # and its simulator: the same drive (--set drive=voltage: the action is u / u_max)
    plant = Plant(sim_config=sim_config(ours))
    env = gym.make('OmniTrack-v0', sim_config=plant.sim_config,
                   **{f.name: getattr(cfg, f.name) for f in dataclasses.fields(cfg)})
    action_scale = env.unwrapped.core.action_scale
    cls = TD3 if algo == 'td3' else DDPG
    if zoo:
        z = dict(ZOO)
        sigma = z.pop('noise_std') * np.ones(3)
        model = cls('MlpPolicy', env, policy_kwargs={'net_arch': z.pop('net_arch')}, seed=seed,
                    device='cpu', action_noise=NormalActionNoise(np.zeros(3), sigma),
                    verbose=0, **z)
    else:
        sigma = ours.noise_sigma * np.ones(3)
        model = cls('MlpPolicy', env, policy_kwargs={'net_arch': list(ours.hidden)},
                    batch_size=ours.batch_size, learning_rate=ours.actor_lr, gamma=ours.gamma,
                    tau=ours.tau, seed=seed, device='cpu',
                    action_noise=NormalActionNoise(np.zeros(3), sigma), verbose=0)
        model.policy_delay = ours.resolved_policy_delay  # SB3's DDPG constructor fixes 1
    # no log output: SB3's default logger makes a folder under the temp dir for every run
    model.set_logger(Logger(folder=None, output_formats=[]))
    evals: list[dict] = []
    circle = TaskConfig(task='circle')

    class Eval(BaseCallback):
        def _on_training_start(self) -> None:
            self.train_wall, self.t0 = 0.0, time.monotonic()

        def _on_step(self) -> bool:
            if self.num_timesteps % eval_every:
                return True
            self.train_wall += time.monotonic() - self.t0
            policy = PolicyController(lambda o: model.predict(o, deterministic=True)[0],
                                      action_scale)
            rmse = suite_median(policy, plant) if task == 'random' else \
                rollout(policy, circle, plant)['metrics']['rmse_m']
            evals.append({'step': self.num_timesteps, 'updates': model._n_updates,
                          'train_wall_s': self.train_wall, 'rmse_m': rmse})
            self.t0 = time.monotonic()
            return self.train_wall < budget and rmse > min(THRESHOLDS)

    model.learn(total_timesteps=10_000_000, callback=Eval())
    return {'evals': evals, 'hits': _first_hits(evals)}


def threshold_figures(runs: dict[str, dict], thr: str, budget: float) -> dict[str, Any]:
    """One learner's seeds at threshold ``thr``: wall times, steps and updates per seed,
    and the median wall time with a seed that missed counting as the budget: a censored
    median, reported as '>=', wherever a missed seed enters it (with an even number of
    seeds, half of them missing makes it the mean of a time and the budget)."""
    hits = [r['hits'][thr] for r in runs.values()]
    walls = [h['wall_s'] if h else None for h in hits]
    med = statistics.median(budget if w is None else w for w in walls)
    reached = sum(w is not None for w in walls)
    return {'wall_s': walls, 'reached': f'{reached}/{len(walls)}', 'median_wall_s': med,
            'median_is_lower_bound': reached < len(walls) // 2 + 1,
            'steps': [h['steps'] if h else None for h in hits],
            'updates': [(h or {}).get('updates') for h in hits]}


def summarize(table: dict[str, dict], budget: float) -> dict[str, dict]:
    """Per threshold and learner: `threshold_figures`, and ours against the faster peer
    (against the faster of those that ran, named in ``peers``; no ratio without ours or
    without a peer)."""
    figures = {}
    for thr in (f'{t:g}' for t in THRESHOLDS):
        row: dict[str, Any] = {kind: threshold_figures(runs, thr, budget)
                               for kind, runs in table.items()}
        figures[f'rmse<={thr}m'] = row
        peers = [k for k in PEERS if k in row]
        if 'ours' not in row or not peers:
            continue
        row['peers'] = peers
        peer = min((row[k] for k in peers), key=lambda v: v['median_wall_s'])
        ours = row['ours']
        row['speedup_vs_faster_peer'] = peer['median_wall_s'] / ours['median_wall_s']
        row['speedup_is_lower_bound'] = peer['median_is_lower_bound'] and not \
            ours['median_is_lower_bound']
    return figures


def target(figures: dict[str, dict]) -> dict[str, Any]:
    """The target (issue 35; 5x at both thresholds before it): at least 10x sooner than the
    faster peer to 2 cm, neither median a lower bound (the 5 cm ratio is reported beside)."""
    at = f'rmse<={min(THRESHOLDS):g}m'
    row = figures[at]  # files from before --learners name no peers: both ran
    ran = row.get('peers', list(PEERS)) if 'speedup_vs_faster_peer' in row else []
    if ran != list(PEERS):
        return {'speedup_min': 10.0, 'at': at, 'met': False,
                'why': 'ours and both SB3 learners did not all run'}
    ratios = {thr: f['speedup_vs_faster_peer'] for thr, f in figures.items()}
    # the faster peer's median a bound, or ours (`summarize`)
    bounded = row['speedup_is_lower_bound'] or row['ours']['median_is_lower_bound']
    return {'speedup_min': 10.0, 'at': at, 'measured': ratios, 'lower_bound': bounded,
            'met': not bounded and ratios[at] >= 10.0}


def parse_overrides(items: list[str]) -> dict[str, Any]:
    """``['batch_size=256', ...]`` -> TrainSettings fields with their types."""
    from dataclasses import fields

    from omni_ddpg_agent.training.settings import TrainSettings
    defaults, out = TrainSettings(), {}
    names = {f.name for f in fields(TrainSettings)}
    for item in items:
        key, sep, value = item.partition('=')
        if not sep or key not in names:
            raise SystemExit(f'--set takes FIELD=VALUE with a TrainSettings field, got {item!r}')
        kind = type(getattr(defaults, key))
        if kind is bool:
            out[key] = value.lower() in ('1', 'true', 'yes')
        elif kind is tuple:
            out[key] = tuple(int(v) for v in value.split(','))
        else:
            out[key] = kind(value)
    return out


def _indexed(worker, job: tuple[int, tuple]) -> tuple[int, tuple]:
    i, args = job
    return i, worker(args)


def _progress(done: int, total: int, name: str, seed: int, result: dict, t0: float) -> str:
    """One finished run, for the log: its first hit of the finest threshold (or its best)."""
    thr = f'{min(THRESHOLDS):g}'
    hit = result['hits'][thr]
    cm = f'{100 * float(thr):g} cm'
    if hit:
        said = f"{cm} at {hit['steps']:,} steps, {hit['wall_s']:.0f} s of training"
    else:
        best = min((e['rmse_m'] for e in result['evals']), default=float('nan'))
        said = f'{cm} not reached (best {100 * best:.2f} cm)'
    return f'[{done}/{total}, {time.monotonic() - t0:.0f} s] {name} seed {seed}: {said}'


def run_jobs(worker, jobs: list[tuple], parallel: int, done: dict | None = None,
             on_done=None) -> dict[str, dict[str, dict]]:
    """Run ``worker(job) -> (name, seed, result)`` over ``jobs`` (tuples that start with
    name and seed) in ``parallel`` spawned processes, one job at a time per process in the
    order given (put the long ones first), a line on stderr as each ends; the results as
    ``{name: {seed: result}}``, in the order of ``jobs``.

    :param done: results of jobs run before, ``{(name, seed): result}``: not run again.
    :param on_done: ``f(name, seed, result)``, called here as each job ends (to keep it).
    """
    done = done or {}
    results = {i: (j[0], j[1], done[(j[0], j[1])]) for i, j in enumerate(jobs)
               if (j[0], j[1]) in done}
    todo = [(i, j) for i, j in enumerate(jobs) if i not in results]
    t0 = time.monotonic()
    if todo:
        with mp.get_context('spawn').Pool(min(parallel, len(todo))) as pool:
            # chunksize 1: a process takes the next job when it is free (map's default
            # hands each a run of jobs at once, and one can be left with two long jobs)
            for i, (name, seed, r) in pool.imap_unordered(functools.partial(_indexed, worker),
                                                          todo, chunksize=1):
                results[i] = (name, seed, r)
                if on_done is not None:
                    on_done(name, seed, r)
                print(_progress(len(results), len(jobs), name, seed, r, t0), file=sys.stderr,
                      flush=True)
    table: dict[str, dict] = {}
    for i in sorted(results):
        name, seed, r = results[i]
        table.setdefault(name, {})[str(seed)] = r
    return table


class PartialRecord:
    """The runs of a benchmark finished so far, a JSON line each after a header line with
    the arguments, in ``bench/results/<name>.partial.jsonl``: a run stopped part-way (a
    crash, a session's end) goes on with ``--resume`` and loses only its unfinished jobs.
    The benchmark deletes it once its results file is written."""

    def __init__(self, path: Path, args: dict[str, Any]) -> None:
        self.path, self.args = path, args

    def load(self) -> dict[tuple[str, int], dict]:
        """The finished runs, ``{(name, seed): result}``; SystemExit if the record was made
        with other arguments. A last line cut short by a crash is dropped."""
        lines = self.path.read_text().splitlines()
        head = json.loads(lines[0]) if lines else {}
        if head.get('args') != self.args:
            raise SystemExit(f'{self.path} was made with other arguments '
                             f"({head.get('args')}), not {self.args}: delete it to start again")
        done = {}
        for n, line in enumerate(lines[1:], 2):
            try:
                row = json.loads(line)
            except json.JSONDecodeError:
                if n == len(lines):
                    break  # cut short as it was written
                raise
            done[(row['name'], row['seed'])] = row['result']
        return done

    def start(self) -> None:
        self.path.parent.mkdir(parents=True, exist_ok=True)
        self.path.write_text(json.dumps({'args': self.args}) + '\n')

    def add(self, name: str, seed: int, result: dict) -> None:
        with self.path.open('a') as f:
            f.write(json.dumps({'name': name, 'seed': seed, 'result': result,
                                'finished': utc_now()}) + '\n')
            f.flush()
            os.fsync(f.fileno())


def _worker(args):
    """One run, with the one-core matrix-product rate measured just before it (512 x 512,
    GFLOP/s: the machine's speed then, to compare runs made at other times)."""
    kind, seed, budget, overrides, task, zoo, ours_overrides = args
    import torch
    torch.set_num_threads(1)
    peak = mm_rate(512, 512, 512, 0.5) / 1e9
    if kind == 'ours':
        r = run_ours(seed, budget, {**overrides, **ours_overrides}, task)
    else:
        r = run_sb3(kind.split('_')[1], seed, budget, overrides=overrides, task=task, zoo=zoo)
    return kind, seed, {**r, 'peak_gflops_at_start': peak}


BENCHMARK_SEEDS = [0, 1, 2]


def results_name(args: argparse.Namespace) -> str:
    """The results' name (``bench/results/<name>.json``) for the command line ``args``:
    the task, the settings changed, SB3's settings, a subset of learners, and seeds other
    than the benchmark's (a tuning run on seeds 10-13 never takes a benchmark run's name)."""
    return 'time_to_track' + ('.random' if args.task == 'random' else '') + \
        ''.join('.' + item.replace('=', '-') for item in args.set) + \
        ''.join('.ours-' + item.replace('=', '-') for item in args.ours_set) + \
        ('.sb3-zoo' if args.sb3 == 'zoo' else '') + \
        ('' if set(args.learners) == set(LEARNERS) else '.learners-' + '-'.join(args.learners)) + \
        ('' if args.quick or args.seeds == BENCHMARK_SEEDS
         else '.seeds-' + '-'.join(map(str, args.seeds)))


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split('\n')[0])
    ap.add_argument('--quick', action='store_true', help='one seed, 10 s budget')
    ap.add_argument('--budget', type=float, default=None,
                    help='training wall s per run (300; 10 with --quick)')
    ap.add_argument('--seeds', type=int, nargs='+', default=BENCHMARK_SEEDS,
                    help='the benchmark seeds 0 1 2 by default; other seeds (tuning) add '
                    ".seeds-A-B to the results' name")
    ap.add_argument('--jobs', type=int, default=2, help='runs in parallel (one core each)')
    ap.add_argument('--set', nargs='+', default=[], metavar='FIELD=VALUE',
                    help='change omni-train settings on both sides (e.g. batch_size=256); '
                    'the results go to time_to_track.FIELD-VALUE.json')
    ap.add_argument('--ours-set', nargs='+', default=[], metavar='FIELD=VALUE',
                    help="change omni-train's settings on our side only (a recipe tuned for "
                    'the task on the tuning seeds of bench/defaults_sweep.py, as --sb3 zoo '
                    "gives SB3 its tuned one); the results go to "
                    'time_to_track.ours-FIELD-VALUE.json')
    ap.add_argument('--task', choices=sorted(EVAL_EVERY), default='circle',
                    help="'circle' (RMSE on the circle) or 'random' (training on random "
                         "references, the evaluation suite's median RMSE)")
    ap.add_argument('--sb3', choices=('ours', 'zoo'), default='ours',
                    help="SB3's hyperparameters: ours (the same values on both sides) or "
                         "rl-baselines3-zoo's tuned ones (ZOO)")
    ap.add_argument('--learners', nargs='+', choices=LEARNERS, default=list(LEARNERS),
                    help='run only these (a pilot: no ratio unless ours and both SB3 '
                    'learners ran); the results go to time_to_track...learners-A-B.json')
    ap.add_argument('--resume', action='store_true',
                    help='go on with the run its partial record (bench/results/'
                    '<name>.partial.jsonl) holds: the finished runs are kept, the rest run')
    ap.add_argument('--resummarize', metavar='JSON',
                    help='recompute the figures of a results file')
    args = ap.parse_args()
    if args.resummarize:
        path = Path(args.resummarize)
        d = json.loads(path.read_text())
        d['figures'] = summarize(d['runs'], d['budget_s'])
        d['target'] = target(d['figures'])
        path.write_text(json.dumps(d, indent=2) + '\n')
        print(json.dumps(d['figures'], indent=2))
        return
    overrides, ours_overrides = parse_overrides(args.set), parse_overrides(args.ours_set)
    name = results_name(args)
    seeds = [0] if args.quick else args.seeds
    budget = args.budget or (10.0 if args.quick else 300.0)
    # the slower learners first, so that the last jobs to start are the short ones
    jobs = [(k, s, budget, overrides, args.task, args.sb3 == 'zoo', ours_overrides)
            for k in reversed(LEARNERS) if k in args.learners
            for s in seeds]
    record = PartialRecord(
        RESULTS / f"{name}{'.quick' if args.quick else ''}.partial.jsonl",
        {'task': args.task, 'budget_s': budget, 'seeds': seeds, 'sb3': args.sb3,
         'set': args.set, 'ours_set': args.ours_set, 'learners': sorted(args.learners)})
    done = {}
    if record.path.exists() and not args.quick:  # a smoke run starts afresh
        if not args.resume:
            raise SystemExit(f'{record.path} holds an unfinished run of this benchmark: add '
                             '--resume to go on with it, or delete it')
        done = record.load()
        print(f'resuming: {len(done)} of {len(jobs)} runs done', file=sys.stderr)
    else:
        record.start()
    table = run_jobs(_worker, jobs, args.jobs, done, record.add)
    figures = summarize(table, budget)
    write(name, {
        'description': 'wall time to RMSE thresholds on the circle: omni-train vs SB3'
                       if args.task == 'circle' else 'wall time to suite-median RMSE '
                       'thresholds, training on random references: omni-train vs SB3',
        'task': args.task,
        'versions': versions('torch', 'stable-baselines3', 'gymnasium'),
        'budget_s': budget, 'seeds': seeds, 'parallel_jobs': args.jobs,
        'overrides': overrides, 'ours_overrides': ours_overrides,
        'sb3_settings': {'source': 'rl-baselines3-zoo hyperparams (td3.yml, ddpg.yml)',
                         **ZOO} if args.sb3 == 'zoo' else 'ours',
        'figures': figures, 'target': target(figures),
        # runs made by an earlier process of the same run (--resume): their machine
        # speed is in each run's peak_gflops_at_start
        'resumed_runs': [f'{kind} {seed}' for kind, seed in done],
        'runs': json.loads(json.dumps(table)),
    }, args.quick)
    record.path.unlink()


if __name__ == '__main__':
    main()
