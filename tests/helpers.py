"""Test helpers for in-process node tests (real rclpy, real DDS on loopback)."""

from __future__ import annotations

import time
from collections.abc import Callable

from nav_msgs.msg import Odometry
from rclpy.node import Node
from rclpy.parameter import Parameter
from rclpy.qos import DurabilityPolicy, QoSProfile, ReliabilityPolicy
from sensor_msgs.msg import JointState
from std_msgs.msg import Float64MultiArray, Header
from trajectory_msgs.msg import MultiDOFJointTrajectory

RELIABLE = QoSProfile(depth=100, reliability=ReliabilityPolicy.RELIABLE)
LATCHED = QoSProfile(depth=1, reliability=ReliabilityPolicy.RELIABLE,
                     durability=DurabilityPolicy.TRANSIENT_LOCAL)


def params(**values) -> list[Parameter]:
    return [Parameter(k, value=v) for k, v in values.items()]


def spin_until(executor, condition: Callable[[], bool], timeout: float = 10.0) -> bool:
    end = time.monotonic() + timeout
    while time.monotonic() < end:
        if condition():
            return True
        executor.spin_once(timeout_sec=0.01)
    return condition()


def spin_for(executor, seconds: float) -> None:
    end = time.monotonic() + seconds
    while time.monotonic() < end:
        executor.spin_once(timeout_sec=0.01)


class Probe(Node):
    """Publishes wheel commands and records what the system publishes."""

    def __init__(self, context) -> None:
        super().__init__('probe', context=context)
        self.cmd_pub = self.create_publisher(Float64MultiArray, 'wheel_cmd', RELIABLE)
        self.odom_pub = self.create_publisher(Odometry, 'odom', RELIABLE)
        self.episode_pub = self.create_publisher(Header, 'episode_start', LATCHED)
        self.odom: list[Odometry] = []
        self.odom_bytes: list[bytes] = []
        self.joints: list[JointState] = []
        self.refs: list[MultiDOFJointTrajectory] = []
        self.episodes: list[Header] = []
        self.create_subscription(Odometry, 'odom', self.odom.append, RELIABLE)
        # the wire bytes, as published (no re-serialisation)
        self.create_subscription(Odometry, 'odom', self.odom_bytes.append, RELIABLE, raw=True)
        self.create_subscription(JointState, 'joint_states', self.joints.append, RELIABLE)
        self.create_subscription(MultiDOFJointTrajectory, 'reference', self.refs.append, RELIABLE)
        self.create_subscription(Header, 'episode_start', self.episodes.append, LATCHED)

    def send(self, data) -> None:
        self.cmd_pub.publish(Float64MultiArray(data=[float(v) for v in data]))
