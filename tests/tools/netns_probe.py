"""Watch sim_node from inside its network namespace for ``SECONDS`` s and print, as JSON, how
far the robot moved and the simulator's counts from ``/diagnostics`` (its last report and
the largest timeouts count seen). With ``WAIT`` s the watch starts at the first odometry,
waited for that long at most (the nodes' start-up, seconds on busy cores, then does not
eat into it); without, at once.

    python tests/tools/netns_probe.py SECONDS [WAIT]
"""

from __future__ import annotations

import json
import math
import sys
import time

import rclpy
from diagnostic_msgs.msg import DiagnosticArray
from nav_msgs.msg import Odometry
from rclpy.node import Node

from omni_msgs_util import topics


def main() -> None:
    seconds = float(sys.argv[1])
    rclpy.init()
    node = Node('netns_probe')
    poses: list[tuple[float, float, float]] = []
    counts: dict[str, str] = {}
    node.create_subscription(Odometry, topics.ODOM, lambda m: poses.append(
        (time.monotonic(), m.pose.pose.position.x, m.pose.pose.position.y)), 100)

    def on_diag(msg: DiagnosticArray) -> None:
        for status in msg.status:
            if status.name.startswith('sim_node'):
                counts.update({kv.key: kv.value for kv in status.values})
    node.create_subscription(DiagnosticArray, topics.DIAGNOSTICS, on_diag,
                             topics.DIAGNOSTICS_QOS)
    wait = float(sys.argv[2]) if len(sys.argv) > 2 else 0.0
    first = time.monotonic() + wait
    while not poses and time.monotonic() < first:
        rclpy.spin_once(node, timeout_sec=0.05)
    poses[1:] = []  # the watch begins with the first odometry
    end = time.monotonic() + seconds
    while time.monotonic() < end:
        rclpy.spin_once(node, timeout_sec=0.05)
    moved = math.hypot(poses[-1][1] - poses[0][1], poses[-1][2] - poses[0][2]) \
        if poses else 0.0
    print(json.dumps({'odometry': len(poses), 'moved_m': moved, 'sim': counts}))
    node.destroy_node()
    rclpy.shutdown()


if __name__ == '__main__':
    main()
