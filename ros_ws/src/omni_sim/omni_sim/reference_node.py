"""reference_node: the reference trajectory (point or circle) on ROS 2 topics.

For every ``odom`` it publishes one ``reference`` (trajectory_msgs/MultiDOFJointTrajectory,
see `omni_msgs_util.conversions`) with **the same stamp**, evaluated at that stamp: a
consumer pairs the two by equal stamps and can never pair an odometry with a reference
of another time. The trajectory time is ``stamp - episode start``; episode starts come
from ``/episode_start`` (the simulator's, latched), or, if none is heard, the first
odometry's stamp. Should an episode start arrive after an odometry of the same or a later
stamp (topics are not ordered with each other), the reference for that stamp is
published again, corrected; ``time_from_start`` lets a consumer check which episode a
reference belongs to. With ``rate_hz`` > 0 it also publishes at that rate on its own
clock (simulated time when ``use_sim_time`` is set), for consumers without odometry.

``reference_path`` (nav_msgs/Path, latched) holds the whole trajectory for viewers.
Service ``~/restart`` (std_srvs/Trigger) restarts the trajectory at the next odometry.
Names and profiles: `omni_msgs_util.topics`.
"""

from __future__ import annotations

from nav_msgs.msg import Odometry, Path
from rclpy.node import Node
from std_msgs.msg import Header
from std_srvs.srv import Trigger
from trajectory_msgs.msg import MultiDOFJointTrajectory

from omni_msgs_util import conversions as conv
from omni_msgs_util import topics
from omni_msgs_util.node_tools import (
    ParameterError,
    check_no_unknown_parameters,
    declare,
    ensure,
    run_node,
)
from omni_msgs_util.topics import LATCHED, RELIABLE

from .trajectories import TASKS, make_trajectory


class ReferenceNode(Node):
    """The reference node; see the module docstring."""

    def __init__(self, **kwargs) -> None:
        super().__init__('reference_node', **kwargs)
        task = declare(self, 'task', 'circle', "'point' or 'circle'")
        ensure(task in TASKS, 'task', f'must be one of {TASKS}')
        radius = declare(self, 'circle_radius', 1.0, 'circle radius R, m')
        omega = declare(self, 'circle_omega', 0.5, 'rate along the circle w, rad/s')
        center = declare(self, 'circle_center', [0.0, 0.0], 'circle centre, m')
        goal = declare(self, 'point_goal', [1.0, 1.0], 'point-to-point goal (x, y), m')
        start = declare(self, 'point_start', [0.0, 0.0], 'point-to-point start (x, y), m')
        duration = declare(self, 'point_duration', 3.0, 'time to reach the goal, s (0: step)')
        heading = declare(self, 'heading', 0.0, 'reference heading, rad')
        self.frame_id = declare(self, 'frame_id', 'odom', 'frame of the reference pose')
        self.rate_hz = declare(self, 'rate_hz', 0.0,
                               'also publish at this rate on the node clock, Hz (0: off)')
        ensure(self.rate_hz >= 0.0, 'rate_hz', 'must be >= 0')
        path_points = declare(self, 'path_points', 100, 'poses in /reference_path')
        ensure(path_points >= 2, 'path_points', 'must be >= 2')
        check_no_unknown_parameters(self, ('use_sim_time',))
        try:
            if task == 'circle':
                self.trajectory = make_trajectory('circle', radius=radius, omega=omega,
                                                  center=tuple(center), heading=heading)
            else:
                self.trajectory = make_trajectory('point', start=tuple(start), goal=tuple(goal),
                                                  duration=duration, heading=heading)
        except (ValueError, TypeError) as err:
            raise ParameterError(f'reference parameters: {err}') from None
        self.task = task
        self._path_points = path_points
        self.episode_start_ns: int | None = None
        self._restart_pending = False
        self._last_stamp_ns: int | None = None
        self.published = 0
        self.corrections = 0

        self.ref_pub = self.create_publisher(MultiDOFJointTrajectory, topics.REFERENCE,
                                             RELIABLE)
        self.path_pub = self.create_publisher(Path, topics.REFERENCE_PATH, LATCHED)
        # Episode starts first: when both are waiting, the executor takes this one first.
        self.create_subscription(Header, topics.EPISODE_START, self._on_episode_start, LATCHED)
        self.create_subscription(Odometry, topics.ODOM, self._on_odom, RELIABLE)
        self.create_service(Trigger, topics.REFERENCE_RESTART, self._on_restart)
        if self.rate_hz > 0.0:
            self.create_timer(1.0 / self.rate_hz, self._on_timer)
        self._publish_path(self.get_clock().now().nanoseconds)

    def reference_msg(self, stamp_ns: int) -> MultiDOFJointTrajectory:
        """The reference for ``stamp_ns`` in the current episode."""
        t_ns = max(0, stamp_ns - (self.episode_start_ns or 0))
        ref = self.trajectory.sample(t_ns * 1e-9)
        return conv.reference(stamp_ns, t_ns, ref.pose, ref.velocity, ref.acceleration,
                              self.frame_id)

    def _publish(self, stamp_ns: int) -> None:
        self.ref_pub.publish(self.reference_msg(stamp_ns))
        self.published += 1

    def _publish_path(self, stamp_ns: int) -> None:
        self.path_pub.publish(conv.path(stamp_ns, self.trajectory.path(self._path_points),
                                        self.frame_id))

    def _on_episode_start(self, msg: Header) -> None:
        start = conv.time_to_ns(msg.stamp)
        self.episode_start_ns = start
        self._restart_pending = False
        self._publish_path(start)
        if self._last_stamp_ns is not None and self._last_stamp_ns >= start:
            self.corrections += 1
            self._publish(self._last_stamp_ns)

    def _on_odom(self, msg: Odometry) -> None:
        stamp = conv.time_to_ns(msg.header.stamp)
        if self.episode_start_ns is None or self._restart_pending:
            self.episode_start_ns = stamp
            self._restart_pending = False
            self._publish_path(stamp)
        self._last_stamp_ns = stamp
        self._publish(stamp)

    def _on_timer(self) -> None:
        now = self.get_clock().now().nanoseconds
        if self.episode_start_ns is None:
            self.episode_start_ns = now
        self._publish(now)

    def _on_restart(self, request: Trigger.Request,
                    response: Trigger.Response) -> Trigger.Response:
        self._restart_pending = True
        response.success, response.message = True, 'trajectory restarts at the next odometry'
        return response


def main(args: list[str] | None = None) -> int:
    return run_node(ReferenceNode, args)


if __name__ == '__main__':
    raise SystemExit(main())
