"""Train over ROS topics, as the paper trained inside Simulink, and record the result.

Runs sim_node (lockstep), reference_node and agent_node (``mode:=train``) in one process
on real rclpy and DDS, lets the agent learn for ``--steps`` steps, and writes the run
folder plus ``ros_train.json``: the policy's deterministic evaluation RMSE before the
first step and after the last.

    python -m omni_ddpg_agent.ros_train --out runs/ros-train --steps 30000 [--record FILE]
"""

from __future__ import annotations

import argparse
import json
import shutil
import sys
import time
from pathlib import Path

import rclpy
from rclpy.context import Context
from rclpy.executors import SingleThreadedExecutor
from rclpy.parameter import Parameter

from omni_sim.reference_node import ReferenceNode
from omni_sim.sim_node import SimNode

from .agent_node import AgentNode


def train_over_topics(out: Path, train_args: str, timeout: float = 3600.0,
                      resume: bool = False) -> dict:
    ctx = Context()
    rclpy.init(context=ctx)
    nodes = []
    try:
        sim = SimNode(context=ctx, parameter_overrides=[Parameter('lockstep', value=True)])
        ref = ReferenceNode(context=ctx)
        agent = AgentNode(context=ctx, parameter_overrides=[
            Parameter('lockstep', value=True), Parameter('mode', value='train'),
            Parameter('train_out', value=str(out)), Parameter('train_args', value=train_args),
            Parameter('train_resume', value=resume)])
        nodes = [sim, ref, agent]
        ex = SingleThreadedExecutor(context=ctx)
        for n in nodes:
            ex.add_node(n)
        t0 = time.monotonic()
        while not agent.training_done and time.monotonic() - t0 < timeout:
            ex.spin_once(timeout_sec=0.1)
        if not agent.training_done:
            raise TimeoutError(f'training over topics did not finish in {timeout} s')
        record = json.loads((out / 'ros_train.json').read_text())
        record['wall_time_s'] = time.monotonic() - t0
        record['train_args'] = train_args
        record['simulator_ticks'] = sim.tick
        record['episodes'] = sim.episode
        (out / 'ros_train.json').write_text(json.dumps(record, indent=2) + '\n')
        return record
    finally:
        for n in nodes:
            n.destroy_node()
        rclpy.try_shutdown(context=ctx)


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split('\n')[0])
    ap.add_argument('--out', type=Path, default=Path('runs/ros-train'))
    ap.add_argument('--steps', type=int, default=30_000)
    ap.add_argument('--seed', type=int, default=0)
    ap.add_argument('--task', choices=('circle', 'point'), default='circle')
    ap.add_argument('--checkpoint-every', type=int, default=5000)
    ap.add_argument('--resume', action='store_true', help='continue the run in --out')
    ap.add_argument('--record', type=Path, default=None, help='copy ros_train.json here')
    args = ap.parse_args(argv)
    if (args.out / 'checkpoint.pt').exists() and not args.resume:
        print(f'error: {args.out} already holds a run; add --resume', file=sys.stderr)
        return 2
    train_args = (f'--task {args.task} --seed {args.seed} --steps {args.steps} '
                  f'--eval-every 5000 --checkpoint-every {args.checkpoint_every}')
    record = train_over_topics(args.out, train_args, resume=args.resume)
    if args.record:
        shutil.copyfile(args.out / 'ros_train.json', args.record)
    print(f"{record['steps']} steps over topics in {record['wall_time_s']:.0f} s: evaluation "
          f"RMSE {100 * record['before']['rmse_m']:.1f} cm before, "
          f"{100 * record['after']['rmse_m']:.1f} cm after")
    return 0


if __name__ == '__main__':
    sys.exit(main())
