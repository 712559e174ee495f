"""Publishes one nav_msgs/Path on a topic from its own process (path-following tests), as a
planner would.

    python tests/tools/path_publisher.py TOPIC FRAME X0 Y0 X1 Y1 ...
Waits for a subscriber, publishes the path through the points (heading 0), waits a
moment and prints one JSON line with what it sent.
"""

from __future__ import annotations

import json
import sys
import time

import numpy as np
import rclpy
from nav_msgs.msg import Path
from rclpy.qos import QoSProfile, ReliabilityPolicy

from omni_msgs_util import conversions as conv


def main() -> None:
    topic, frame = sys.argv[1], sys.argv[2]
    xy = np.array([float(v) for v in sys.argv[3:]]).reshape(-1, 2)
    rclpy.init()
    node = rclpy.create_node('planner')
    pub = node.create_publisher(Path, topic, QoSProfile(depth=10,
                                                        reliability=ReliabilityPolicy.RELIABLE))
    end = time.monotonic() + 30
    while pub.get_subscription_count() == 0 and time.monotonic() < end:
        time.sleep(0.05)
    matched = pub.get_subscription_count()
    time.sleep(0.3)
    poses = np.column_stack([xy, np.zeros(len(xy))])
    pub.publish(conv.path(time.time_ns(), poses, frame))
    time.sleep(1.0)
    print(json.dumps({'topic': topic, 'frame': frame, 'points': xy.tolist(),
                      'matched': matched}), flush=True)
    node.destroy_node()
    rclpy.try_shutdown()


if __name__ == '__main__':
    main()
