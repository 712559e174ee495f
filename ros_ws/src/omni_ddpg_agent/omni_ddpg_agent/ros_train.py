"""Train over ROS topics, as the paper trained inside Simulink, and record the result.

Runs the ``train`` set-up (`omni_ddpg_agent.setups`: sim_node in lockstep, reference_node
and agent_node ``mode:=train``, all for ``--task``) in one process on real rclpy and DDS,
lets the agent learn for ``--steps`` steps, and writes the run folder plus
``ros_train.json``: the policy's deterministic evaluation RMSE before the first step and
after the last.

    python -m omni_ddpg_agent.ros_train --out runs/ros-train --steps 30000 [--task point]
        [--record FILE] [--bag FILE]
"""

from __future__ import annotations

import argparse
import json
import shutil
import sys
import time
from pathlib import Path

from .runner import Runner
from .train import report_on_sigusr1


def train_over_topics(out: Path, task: str, train_args: str, timeout: float = 3600.0,
                      resume: bool = False, bag: Path | None = None) -> dict:
    """Train ``task`` over topics into ``out``; the ``ros_train.json`` record, completed.

    :param train_args: omni-train flags besides ``--task`` (the set-up adds it).
    :param timeout: s of wall time before giving up (TimeoutError).
    :param bag: also record the topics into this MCAP file.
    """
    args = {'task': task, 'train_args': train_args, 'train_out': str(out),
            'resume': resume, 'bag': str(bag) if bag else ''}
    with Runner('train', args) as r:
        agent, sim = r.node('agent_node'), r.node('sim_node')
        t0 = time.monotonic()
        with report_on_sigusr1(agent.learner.trainer):  # kill -USR1: where it is
            done = r.spin_until(lambda: agent.training_done, timeout)
        if not done:
            raise TimeoutError(f'training over topics did not finish in {timeout} s')
        wall = time.monotonic() - t0
        record = json.loads((out / 'ros_train.json').read_text())
        record['wall_time_s'] = wall
        record['train_args'] = f'--task {task} {train_args}'
        record['simulator_ticks'] = sim.tick
        record['episodes'] = sim.episode
    (out / 'ros_train.json').write_text(json.dumps(record, indent=2) + '\n')
    return record


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split('\n')[0])
    ap.add_argument('--out', type=Path, default=Path('runs/ros-train'))
    ap.add_argument('--steps', type=int, default=30_000)
    ap.add_argument('--seed', type=int, default=0)
    ap.add_argument('--task', choices=('circle', 'point'), default='circle')
    ap.add_argument('--checkpoint-every', type=int, default=5000)
    ap.add_argument('--resume', action='store_true', help='continue the run in --out')
    ap.add_argument('--record', type=Path, default=None, help='copy ros_train.json here')
    ap.add_argument('--bag', type=Path, default=None, help='record the topics to this MCAP')
    args = ap.parse_args(argv)
    if (args.out / 'checkpoint.pt').exists() and not args.resume:
        print(f'error: {args.out} already holds a run; add --resume', file=sys.stderr)
        return 2
    train_args = (f'--seed {args.seed} --steps {args.steps} '
                  f'--eval-every 5000 --checkpoint-every {args.checkpoint_every}')
    record = train_over_topics(args.out, args.task, train_args, resume=args.resume,
                               bag=args.bag)
    if args.record:
        shutil.copyfile(args.out / 'ros_train.json', args.record)
    print(f"{record['steps']} steps over topics in {record['wall_time_s']:.0f} s: evaluation "
          f"RMSE {100 * record['before']['rmse_m']:.1f} cm before, "
          f"{100 * record['after']['rmse_m']:.1f} cm after")
    return 0


if __name__ == '__main__':
    sys.exit(main())
