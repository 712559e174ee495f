"""Publishes hostile /wheel_cmd and /reference messages from its own process (fault tests).

    python tests/tools/hostile_publisher.py COUNT SEED
Prints one JSON line with what it sent, per kind.
"""

from __future__ import annotations

import json
import math
import sys
import time

import numpy as np
import rclpy
from rclpy.qos import QoSProfile, ReliabilityPolicy
from std_msgs.msg import Float64MultiArray
from trajectory_msgs.msg import MultiDOFJointTrajectory

from omni_msgs_util import conversions as conv

KINDS = ('nan', 'inf', 'empty', 'short', 'long', 'huge', 'valid')


def main() -> None:
    count, seed = int(sys.argv[1]), int(sys.argv[2])
    rng = np.random.default_rng(seed)
    rclpy.init()
    node = rclpy.create_node('hostile')
    qos = QoSProfile(depth=1000, reliability=ReliabilityPolicy.RELIABLE)
    cmd = node.create_publisher(Float64MultiArray, 'wheel_cmd', qos)
    ref = node.create_publisher(MultiDOFJointTrajectory, 'reference', qos)
    end = time.monotonic() + 20
    while (cmd.get_subscription_count() == 0 or ref.get_subscription_count() == 0) \
            and time.monotonic() < end:
        time.sleep(0.05)
    time.sleep(0.5)
    sent = dict.fromkeys(KINDS, 0)
    sent['reference'] = 0
    t0 = time.monotonic()
    for i in range(count):
        kind = KINDS[int(rng.integers(len(KINDS)))]
        v = rng.uniform(-30, 30, 3).tolist()
        if kind == 'nan':
            v[int(rng.integers(3))] = math.nan
        elif kind == 'inf':
            v[int(rng.integers(3))] = math.inf * rng.choice([-1, 1])
        elif kind == 'empty':
            v = []
        elif kind == 'short':
            v = v[: int(rng.integers(1, 3))]
        elif kind == 'long':
            v = rng.uniform(-1, 1, int(rng.integers(4, 2000))).tolist()
        elif kind == 'huge':
            v = (rng.choice([-1, 1], 3) * 10.0 ** rng.uniform(3, 308, 3)).tolist()
        cmd.publish(Float64MultiArray(data=v))
        sent[kind] += 1
        if i % 4 == 0:  # hostile references: non-finite, stamps far in the past or future
            stamp = int(rng.choice([0, 2**62, time.time_ns() + 10**12]))
            pose = [math.nan, math.inf, 1e300][int(rng.integers(3))]
            ref.publish(conv.reference(stamp, int(rng.integers(0, 2**40)), [pose, 0.0, 0.0],
                                       [0.0, 0.0, 0.0], [0.0, 0.0, 0.0]))
            sent['reference'] += 1
        if i % 50 == 49:  # bursts of 50 far above the control rate, then a short pause
            time.sleep(0.005)
    wall = time.monotonic() - t0
    time.sleep(1.0)
    print(json.dumps({'sent': sent, 'total': count, 'wall_s': wall}), flush=True)
    rclpy.try_shutdown()


if __name__ == '__main__':
    main()
