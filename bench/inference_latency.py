"""Inference latency of the exported actor in agent_node: time from odometry received to
command published (p50, p99, max), with sim_node at a fixed 50 Hz and reference_node, all
in one process; the PID policy in the same run is the baseline (what the node costs with
a trivial policy).

    python bench/inference_latency.py [--quick] [--seconds 20]
"""

from __future__ import annotations

import argparse
import os
import random
import sys
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent))
from _common import versions, write  # noqa: E402

os.environ.setdefault('ROS_DOMAIN_ID', str(random.randrange(100, 200)))

from omni_ddpg_agent.runner import Runner  # noqa: E402

ACTOR = (Path(__file__).resolve().parents[1] / 'ros_ws' / 'src' / 'omni_ddpg_agent' / 'policies'
         / 'circle_ddpg.pt')


def measure(policy: str, seconds: float) -> dict:
    with Runner('run_policy', {'policy': policy}) as r:  # simulator at 50 Hz
        agent = r.node('agent_node')
        r.spin_for(1.0)
        agent.latencies_ns.clear()
        r.spin_for(seconds)
        lat = np.array(agent.latencies_ns) / 1e3
    return {'commands': int(len(lat)), 'p50_us': float(np.percentile(lat, 50)),
            'p99_us': float(np.percentile(lat, 99)), 'max_us': float(lat.max())}


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split('\n')[0])
    ap.add_argument('--quick', action='store_true')
    ap.add_argument('--seconds', type=float, default=20.0)
    args = ap.parse_args()
    seconds = 2.0 if args.quick else args.seconds
    actor = measure(str(ACTOR), seconds)
    pid = measure('pid', seconds)
    write('inference_latency', {
        'description': 'agent_node: odometry received -> command published, at 50 Hz',
        'versions': versions('torch', 'ros-jazzy-rclpy'), 'seconds': seconds,
        'policy_file': ACTOR.name, 'actor': actor, 'pid_baseline': pid,
        'actor_minus_pid_p50_us': actor['p50_us'] - pid['p50_us'],
    }, args.quick)


if __name__ == '__main__':
    main()
