"""player_node: republishes a bag's messages with their original timing, as ``ros2 bag
play`` would.

Messages go out in log-time order, spaced by their recorded log times divided by
``rate``, starting ``start_offset`` s into the bag, over again with ``loop``. With
``publish_clock`` it also publishes ``/clock`` with the bag's time (``clock_rate_hz``),
so that nodes with ``use_sim_time`` follow the replay. Latched topics of the system
(``/reference_path``, ``/episode_start``, see `topics.LATCHED_NAMES`) are republished
latched.
"""

from __future__ import annotations

import time

from rclpy.node import Node
from rosgraph_msgs.msg import Clock

from . import bag, topics
from . import conversions as conv
from .node_tools import ParameterError, check_no_unknown_parameters, declare, ensure, run_node
from .recorder_node import message_class


class PlayerNode(Node):
    """The player; see the module docstring."""

    def __init__(self, **kwargs) -> None:
        super().__init__('player_node', **kwargs)
        path = declare(self, 'bag', '', 'the bag (.mcap file or bag folder)')
        ensure(bool(path), 'bag', 'must name a bag')
        self.rate = declare(self, 'rate', 1.0, 'playback speed factor')
        ensure(self.rate > 0, 'rate', 'must be positive')
        offset = declare(self, 'start_offset', 0.0, 's into the bag to start at')
        ensure(offset >= 0, 'start_offset', 'must be >= 0')
        self.loop = declare(self, 'loop', False, 'start over at the end')
        publish_clock = declare(self, 'publish_clock', False, 'publish /clock with bag time')
        clock_rate = declare(self, 'clock_rate_hz', 100.0, '/clock rate, Hz')
        names = declare(self, 'topics', [''], 'topics to play (default: all)')
        check_no_unknown_parameters(self, ('use_sim_time',))
        wanted = [t for t in names if t] or None
        try:
            self.messages = list(bag.read_messages(path, wanted))
        except bag.BagError as err:
            raise ParameterError(f"parameter 'bag': {err}") from None
        if not self.messages:
            raise ParameterError(f"parameter 'bag': {path} holds no messages to play")
        t0 = self.messages[0].log_time_ns + int(offset * 1e9)
        self.messages = [m for m in self.messages if m.log_time_ns >= t0]
        self._pubs = {}
        for m in self.messages:
            if m.topic not in self._pubs:
                qos = topics.latched(100) if topics.is_latched(m.topic) else topics.reliable(100)
                self._pubs[m.topic] = self.create_publisher(message_class(m.type), m.topic, qos)
        self._clock_pub = self.create_publisher(Clock, topics.CLOCK, topics.CLOCK_QOS) \
            if publish_clock else None
        self.published = 0
        self.loops = 0
        self.done = False
        self._restart()
        self.create_timer(0.001, self._tick)
        if self._clock_pub is not None:
            self.create_timer(1.0 / clock_rate, self._publish_clock)
        self.get_logger().info(f'playing {len(self.messages)} messages of {path} at x{self.rate}')

    def _restart(self) -> None:
        self._i = 0
        self._bag_t0 = self.messages[0].log_time_ns
        self._wall_t0 = time.monotonic_ns()

    def bag_time_ns(self) -> int:
        return self._bag_t0 + int((time.monotonic_ns() - self._wall_t0) * self.rate)

    def _tick(self) -> None:
        if self.done:
            return
        now = self.bag_time_ns()
        while self._i < len(self.messages) and self.messages[self._i].log_time_ns <= now:
            m = self.messages[self._i]
            self._pubs[m.topic].publish(m.data)
            self.published += 1
            self._i += 1
        if self._i >= len(self.messages):
            if self.loop:
                self.loops += 1
                self._restart()
            else:
                self.done = True
                self.get_logger().info(f'played {self.published} messages')

    def _publish_clock(self) -> None:
        if not self.done:
            self._clock_pub.publish(conv.clock(min(self.bag_time_ns(),
                                                   self.messages[-1].log_time_ns)))


def main(args: list[str] | None = None) -> int:
    return run_node(PlayerNode, args)


if __name__ == '__main__':
    raise SystemExit(main())
