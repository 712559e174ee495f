"""omni-demo: the closed loop (sim_node, reference_node, agent_node) in one process.

Runs the nodes on real rclpy and DDS (loopback only, as the Makefile sets), waits for
``--duration`` s of simulated time, then prints what happened: the tracking metrics
measured from the odometry/reference pairs the agent acted on, and the simulator's
command counters.
"""

from __future__ import annotations

import argparse
import json
import sys
import time

import numpy as np
import rclpy
from rclpy.context import Context
from rclpy.executors import SingleThreadedExecutor
from rclpy.parameter import Parameter

from omni_sim.metrics import format_table, tracking_metrics
from omni_sim.reference_node import ReferenceNode
from omni_sim.sim_node import SimNode

from .agent_node import AgentNode


def _overrides(values: dict) -> list[Parameter]:
    return [Parameter(k, value=v) for k, v in values.items()]


def run_loop(task: str = 'circle', duration: float = 15.0, lockstep: bool = True,
             settle: float = 5.0, timeout: float = 120.0, policy: str = 'pid') -> dict:
    """Run the three nodes until ``duration`` s of simulated time; return a summary."""
    ctx = Context()
    rclpy.init(context=ctx)
    nodes = []
    try:
        sim = SimNode(context=ctx, parameter_overrides=_overrides({'lockstep': lockstep}))
        ref = ReferenceNode(context=ctx, parameter_overrides=_overrides({'task': task}))
        agent = AgentNode(context=ctx, parameter_overrides=_overrides(
            {'lockstep': lockstep, 'reset_on_start': True, 'policy': policy}))
        nodes = [sim, ref, agent]
        agent.keep_log = True
        executor = SingleThreadedExecutor(context=ctx)
        for n in nodes:
            executor.add_node(n)
        target_ticks = int(round(duration / sim.config.control_dt))
        t0 = time.monotonic()
        while time.monotonic() - t0 < timeout:
            executor.spin_once(timeout_sec=0.05)
            log = agent.log
            if log and sim.episode >= 2 and \
                    (log[-1][0] - sim.episode_start_ns) >= target_ticks * sim.period_ns:
                break
        wall = time.monotonic() - t0
        start = sim.episode_start_ns
        log = [row for row in agent.log if row[0] >= start]
        if not log:
            raise RuntimeError('no odometry/reference pair reached the agent')
        t = np.array([row[0] - start for row in log]) * 1e-9
        pose = np.array([row[1][:3] for row in log])
        ref_pose = np.array([row[2] for row in log])
        cmd = np.array([row[3] for row in log])
        metrics = tracking_metrics(t, pose, ref_pose, cmd, settle=settle)
        return {'task': task, 'controller': policy, 'lockstep': lockstep,
                'sim_time_s': float(t[-1]), 'wall_time_s': wall,
                'metrics': metrics, 'sim_counters': sim.filter.counts(),
                'commands': agent.commands, 'references': ref.published}
    finally:
        for n in nodes:
            n.destroy_node()
        rclpy.try_shutdown(context=ctx)


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(prog='omni-demo', description=__doc__.split('\n')[0])
    ap.add_argument('--task', choices=('circle', 'point'), default='circle')
    ap.add_argument('--duration', type=float, default=20.0, help='simulated seconds')
    ap.add_argument('--settle', type=float, default=5.0, help='s left out of the RMSE')
    ap.add_argument('--fixed-rate', action='store_true',
                    help='run the simulator at 50 Hz wall time instead of lockstep')
    ap.add_argument('--json', action='store_true', help='print the summary as JSON')
    args = ap.parse_args(argv)
    if args.duration <= 0:
        ap.error('--duration must be positive')
    summary = run_loop(args.task, args.duration, lockstep=not args.fixed_rate,
                       settle=args.settle)
    if args.json:
        print(json.dumps(summary, indent=2))
        return 0
    mode = 'lockstep' if summary['lockstep'] else 'fixed rate 50 Hz'
    print(f"sim_node + reference_node + agent_node (policy pid), task {args.task}, {mode}: "
          f"{summary['sim_time_s']:.1f} s simulated in {summary['wall_time_s']:.1f} s wall, "
          f"{summary['commands']} commands")
    print(format_table({f'pid / {args.task}': summary['metrics']}))
    c = summary['sim_counters']
    print(f"wheel commands: {c['accepted']} accepted, {c['clipped']} clipped, "
          f"{c['rejected']} rejected")
    return 0


if __name__ == '__main__':
    sys.exit(main())
