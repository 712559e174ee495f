"""player_node: republishes a bag's messages with their original timing, as ``ros2 bag
play`` would.

The bag: our MCAP file or folder, or one ``ros2 bag record`` wrote (split files, MCAP or
sqlite3, see `bag_dir`). Messages go out in log-time order, spaced by their recorded log
times divided by ``rate``, starting ``start_offset`` s into the bag, over again with
``loop``. With ``publish_clock`` it also publishes ``/clock`` with the bag's time
(``clock_rate_hz``), so that nodes with ``use_sim_time`` follow the replay; a ``/clock``
the bag holds is then not replayed, so that there is one clock.

Each topic is offered with the QoS it was recorded with, by rosbag2's rule (`bag.adapt_offer`:
the recorded publishers' reliability and durability when they agree, else reliable and
volatile), so a topic recorded from a latched (transient-local) publisher is latched again
and a late subscriber still gets its last message. A topic recorded without QoS (a bag of
an older format) is latched if it is one of the system's latched topics
(`topics.LATCHED_NAMES`).
"""

from __future__ import annotations

import time

from rclpy.node import Node
from rclpy.qos import DurabilityPolicy, QoSProfile, ReliabilityPolicy
from rosgraph_msgs.msg import Clock

from . import bag, topics
from . import conversions as conv
from .bag_dir import RecordedBag
from .node_tools import ParameterError, check_no_unknown_parameters, declare, ensure, run_node
from .recorder_node import message_class


def offer(recorded: list[dict], topic: str) -> QoSProfile:
    """The publisher profile for a topic recorded with the ``recorded`` offers."""
    if not recorded:
        return topics.latched(1) if topics.is_latched(topic) else topics.reliable(100)
    p = bag.adapt_offer(recorded)
    return QoSProfile(depth=p['depth'], reliability=ReliabilityPolicy.RELIABLE
                      if p['reliability'] == 'reliable' else ReliabilityPolicy.BEST_EFFORT,
                      durability=DurabilityPolicy.TRANSIENT_LOCAL
                      if p['durability'] == 'transient_local' else DurabilityPolicy.VOLATILE)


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
            with RecordedBag(path) as recorded:
                recorded_qos = {t.name: t.qos for t in recorded.topics.values()}
                self.messages = list(recorded.messages(wanted))
        except bag.BagError as err:
            raise ParameterError(f"parameter 'bag': {err}") from None
        if publish_clock and any(m.topic == topics.CLOCK for m in self.messages):
            self.get_logger().info(f'{topics.CLOCK} of the bag not replayed: publish_clock '
                                   'publishes the replay time instead')
            self.messages = [m for m in self.messages if m.topic != topics.CLOCK]
        if not self.messages:
            raise ParameterError(f"parameter 'bag': {path} holds no messages to play")
        t0 = self.messages[0].log_time_ns + int(offset * 1e9)
        self.messages = [m for m in self.messages if m.log_time_ns >= t0]
        if not self.messages:
            raise ParameterError(f"parameter 'start_offset': {offset} s is past the bag's "
                                 'last message')
        self._pubs = {}
        self.offered: dict[str, QoSProfile] = {}
        unknown: set[str] = set()
        for m in self.messages:
            if m.topic not in self._pubs and m.topic not in unknown:
                try:
                    cls = message_class(m.type)
                except (ImportError, AttributeError, bag.BagError):
                    unknown.add(m.topic)
                    self.get_logger().warning(f'{m.topic} not played: no Python message '
                                              f'class for {m.type} here')
                    continue
                qos = offer(recorded_qos.get(m.topic) or [], m.topic)
                self.offered[m.topic] = qos
                self._pubs[m.topic] = self.create_publisher(cls, m.topic, qos)
        self.messages = [m for m in self.messages if m.topic in self._pubs]
        if not self.messages:
            raise ParameterError(f"parameter 'bag': none of {path}'s topics can be played "
                                 f'here (types without a message class: {sorted(unknown)})')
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
