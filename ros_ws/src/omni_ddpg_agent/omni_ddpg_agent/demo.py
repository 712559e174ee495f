"""omni-demo: train a tracking policy, then drive the ROS nodes with it.

By default it trains DDPG from scratch on the vectorized task (``omni-train``'s trainer,
fixed seed, minibatches of 256 as the shipped circle actor, which end more precise than
the default 128, stopping once three evaluations average 1.5 cm or less, or at
``--train-steps``), then runs sim_node, reference_node and agent_node in one process on
real rclpy and DDS (loopback only, as the Makefile sets) with the learned actor, and with
the PID controller for comparison, and prints the tracking table measured from the
odometry/reference pairs the agent acted on. ``--policy shipped`` skips training and
loads the actor shipped in the package; ``--policy pid`` or a file runs that.

Then (unless ``--no-general``) the shipped general tracker (`shipped.GENERAL`, trained on
random references, never on these) runs through the same nodes on the paper's circle and
on the evaluation suite's ``waypoints`` path (`omni_ddpg_agent.suite`), against PID on
each, in a second table.
"""

from __future__ import annotations

import argparse
import json
import sys
import time
from pathlib import Path

import numpy as np

from omni_msgs_util.metrics import format_table, tracking_metrics
from omni_msgs_util.node_tools import bound_middleware_memory

from .runner import Runner
from .shipped import GENERAL, shipped_policy


def run_loop(task: str = 'circle', duration: float = 15.0, lockstep: bool = True,
             settle: float = 5.0, timeout: float = 120.0, policy: str = 'pid',
             bag: Path | None = None, trajectory: dict | None = None) -> dict:
    """Run the ``run_policy`` set-up (the agent resets the simulator first) until
    ``duration`` s of simulated time, or ``timeout`` s of wall time; return a summary.
    ``trajectory``: the kind's parameters (reference_node's ``trajectory``)."""
    args = {'task': task, 'policy': policy, 'lockstep': lockstep, 'reset_on_start': True,
            'bag': str(bag) if bag is not None else '',
            'trajectory': json.dumps(trajectory) if trajectory else ''}
    with Runner('run_policy', args) as r:
        sim, ref, agent = r.node('sim_node'), r.node('reference_node'), r.node('agent_node')
        agent.keep_log = True
        target_ticks = int(round(duration / sim.config.control_dt))

        def done() -> bool:
            log = agent.log
            return bool(log) and sim.episode >= 2 and \
                (log[-1].stamp_ns - sim.episode_start_ns) >= target_ticks * sim.period_ns

        t0 = time.monotonic()
        r.spin_until(done, timeout)
        wall = time.monotonic() - t0
        if bag is not None:  # let the recorder take what is still in flight, then close
            r.spin_for(0.5)
            r.node('recorder_node').close()
        start = sim.episode_start_ns
        end = start + target_ticks * sim.period_ns
        log = [row for row in agent.log if start <= row.stamp_ns <= end]
        if not log:
            raise RuntimeError('no odometry/reference pair reached the agent')
        t = np.array([row.stamp_ns - start for row in log]) * 1e-9
        pose = np.array([row.state[:3] for row in log])
        ref_pose = np.array([row.ref_pose for row in log])
        cmd = np.array([row.command for row in log])
        metrics = tracking_metrics(t, pose, ref_pose, cmd, settle=settle)
        return {'task': task, 'controller': policy, 'lockstep': lockstep,
                'sim_time_s': float(t[-1]), 'wall_time_s': wall,
                'metrics': metrics, 'sim_counters': sim.filter.counts(),
                'commands': agent.commands, 'references': ref.published}


#: The general tracker's runs: the paper's circle and one path of the evaluation suite.
GENERAL_RUNS = ('circle', 'waypoints')


def general_runs(duration: float, settle: float, lockstep: bool,
                 done: dict[str, dict] | None = None) -> dict[str, dict]:
    """The shipped general tracker and PID through the nodes on `GENERAL_RUNS` (the suite's
    entries, both starting at rest at the origin, where the simulator resets). ``done``:
    runs already made with the same duration and settings, by ``'<policy> / <entry>'``
    (the first table's PID run on the paper's circle), taken as they are."""
    from . import suite
    general = str(shipped_policy(GENERAL))
    runs = {}
    for entry in suite.entries(GENERAL_RUNS):
        cfg = entry.config()
        for name, p in ((GENERAL, general), ('pid', 'pid')):
            key = f'{name} / {entry.name}'
            if done and key in done:
                runs[key] = done[key]
                continue
            print(f'{name} on {entry.name} through the nodes ...', flush=True)
            runs[key] = run_loop(
                cfg.task, min(duration, cfg.episode_length or duration), lockstep, settle,
                policy=p, trajectory=entry.trajectory)
    return runs


def train_policy(task: str, steps: int, out: Path) -> Path:
    from .settings import TrainSettings
    from .train import Trainer
    s = TrainSettings(task=task, seed=0, steps=steps, out=str(out), batch_size=256,
                      stop_threshold=0.015, stop_window=3, progress=sys.stderr.isatty())
    print(f'training DDPG on {task} (seed 0, batch 256, at most {steps} steps) into {out} ...',
          flush=True)
    summary = Trainer(s, out).run()
    best = summary['best_eval']
    print(f"trained {summary['steps']} steps in {summary['wall_time_s']:.0f} s "
          f"({summary['stop_reason']}); best evaluation RMSE {100 * best['rmse_m']:.2f} cm",
          flush=True)
    return out / 'actor.pt'


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(prog='omni-demo', description=__doc__.split('\n')[0])
    ap.add_argument('--task', choices=('circle', 'point'), default='circle')
    ap.add_argument('--policy', default='train',
                    help="'train' (default), 'shipped', 'pid', 'computed-torque' or a file")
    ap.add_argument('--train-steps', type=int, default=200_000)
    ap.add_argument('--out', type=Path, default=None, help='run folder (default runs/demo-...)')
    ap.add_argument('--duration', type=float, default=20.0, help='simulated seconds')
    ap.add_argument('--settle', type=float, default=5.0, help='s left out of the RMSE')
    ap.add_argument('--fixed-rate', action='store_true',
                    help='run the simulator at 50 Hz wall time instead of lockstep')
    ap.add_argument('--json', action='store_true', help='print the summary as JSON')
    ap.add_argument('--general', action=argparse.BooleanOptionalAction, default=True,
                    help='also run the shipped general tracker on the circle and a suite '
                         'path, against PID')
    args = ap.parse_args(argv)
    if args.duration <= 0:
        ap.error('--duration must be positive')
    bound_middleware_memory()  # before the process's first rclpy.init, as run_node does
    out = args.out or Path('runs') / time.strftime('demo-%Y%m%d-%H%M%S')
    if args.policy == 'train':
        policy = str(train_policy(args.task, args.train_steps, out))
    elif args.policy == 'shipped':
        policy = str(shipped_policy(f'{args.task}_ddpg'))
    else:
        policy = args.policy
    out.mkdir(parents=True, exist_ok=True)
    runs = {}
    bag_path = out / 'ros_run.mcap'
    for name, p in ((Path(policy).stem if policy not in ('pid', 'computed-torque') else policy,
                     policy), ('pid', 'pid')):
        if name in runs:
            continue
        runs[name] = run_loop(args.task, args.duration, lockstep=not args.fixed_rate,
                              settle=args.settle, policy=p,
                              bag=bag_path if not runs else None)
    from omni_msgs_util.analysis import analyze, plot
    analysis = analyze(bag_path, args.settle, until=args.duration)
    files = plot(analysis, out / 'analysis')
    public = {k: v for k, v in analysis.items() if not k.startswith('_')}
    (out / 'analysis' / 'analysis.json').write_text(json.dumps(public, indent=2) + '\n')
    # the paper's circle entry is the demo's circle task: its PID run is the one above
    done = {'pid / circle': runs['pid']} if args.task == 'circle' else {}
    general = general_runs(args.duration, args.settle, not args.fixed_rate, done) \
        if args.general else {}
    if args.json:
        print(json.dumps({**runs, **general}, indent=2))
        return 0
    mode = 'lockstep' if not args.fixed_rate else 'fixed rate 50 Hz'
    print(f'\nsim_node + reference_node + agent_node, task {args.task}, {mode}, '
          f'{args.duration:g} s, errors measured from /odom against /reference:')
    print(format_table({f'{name} / {args.task}': r['metrics'] for name, r in runs.items()}))
    for name, r in runs.items():
        c = r['sim_counters']
        print(f"{name}: {r['sim_time_s']:.1f} s simulated in {r['wall_time_s']:.1f} s wall; "
              f"wheel commands {c['accepted']} accepted, {c['clipped']} clipped, "
              f"{c['rejected']} rejected")
    print(f'policy: {policy}')
    if general:
        print('\nthe shipped general tracker (trained on random references, never on these) '
              f'and PID through the same nodes, {mode}:')
        print(format_table({k: r['metrics'] for k, r in general.items()}))
    m = analysis['metrics']
    print(f'\nrun folder {out}: bag {bag_path} (first run above), its analysis by omni-bag '
          f"(RMSE {100 * m['rmse_m']:.2f} cm, {analysis['pairs']} pairs) in "
          f"{out / 'analysis'}: " + ', '.join(f.name for f in files) + ', analysis.json')
    return 0


if __name__ == '__main__':
    sys.exit(main())
