"""What the nodes say on ``/diagnostics`` (rclpy): `status` (one DiagnosticStatus from
values and the problems seen), `Growth` (how much each count grew since the last look)
and `publish_counts` (a node's counts once a second, judged into a level)."""

from __future__ import annotations

from collections.abc import Callable
from typing import Any

from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus, KeyValue
from rclpy.clock import Clock, ClockType
from rclpy.node import Node

from .topics import DIAGNOSTICS, DIAGNOSTICS_QOS

DIAGNOSTICS_PERIOD_S = 1.0


OK, WARN, ERROR = DiagnosticStatus.OK, DiagnosticStatus.WARN, DiagnosticStatus.ERROR
#: What a judge returns: the problems seen, each a level and a short sentence.
Problems = list[tuple[bytes, str]]


def status(name: str, values: dict[str, Any], problems: Problems,
           ok_message: str = 'ok') -> DiagnosticStatus:
    """A DiagnosticStatus with the worst level of ``problems`` (OK without any), their
    sentences joined as the message, and ``values`` as key-value pairs."""
    level = max((lvl for lvl, _ in problems), default=OK)
    return DiagnosticStatus(
        level=level, name=name, hardware_id='omni',
        message='; '.join(m for _, m in problems) or ok_message,
        values=[KeyValue(key=k, value=str(v)) for k, v in values.items()])


def qualified(node: Node, name: str, hardware_id: str = 'omni') -> tuple[str, str]:
    """A status's name and hardware_id that tell robots apart: ``NODE: task`` becomes
    ``robot1/NODE: task`` and the hardware_id ``omni/robot1`` for a node under
    ``/robot1`` (as they are at the root namespace otherwise), so that an aggregator or
    rqt_runtime_monitor shows one status per robot."""
    ns = node.get_namespace().strip('/')
    if not ns:
        return name, hardware_id
    own = f'{node.get_name()}:'
    if name.startswith(own):
        name = f'{ns}/{name}'
    return name, f'{hardware_id}/{ns}'


class Growth:
    """How much each count grew since the last look (`grew`): a diagnostic's level says
    what happened in its last period, not since the start."""

    def __init__(self) -> None:
        self._last: dict[str, float] = {}

    def grew(self, values: dict[str, Any]) -> dict[str, float]:
        out = {k: v - self._last.get(k, 0) for k, v in values.items()
               if isinstance(v, (int, float)) and not isinstance(v, bool)}
        self._last.update({k: v for k, v in values.items() if k in out})
        return out


def publish_counts(node: Node, name: str, values: Callable[[], dict[str, Any]],
                   judge: Callable[[dict[str, Any], dict[str, float]], Problems] | None = None
                   ) -> None:
    """Publish ``values()`` on ``/diagnostics`` every `DIAGNOSTICS_PERIOD_S` s of steady
    time (also when simulated time stands still), as one DiagnosticStatus called ``name``
    with hardware_id ``omni``: what a node received, refused and published, for
    ``ros2 topic echo /diagnostics``, rqt_runtime_monitor and the flood tests. Its level
    and message come from ``judge(values, growth)`` (the growth of each count over the
    last period); without a judge it is OK."""
    pub = node.create_publisher(DiagnosticArray, DIAGNOSTICS, DIAGNOSTICS_QOS)
    growth = Growth()

    def send() -> None:
        now = values()
        problems = judge(now, growth.grew(now)) if judge is not None else []
        msg = DiagnosticArray(status=[status(name, now, problems)])
        msg.status[0].name, msg.status[0].hardware_id = qualified(node, name)
        msg.header.stamp = node.get_clock().now().to_msg()
        pub.publish(msg)

    node.create_timer(DIAGNOSTICS_PERIOD_S, send, clock=Clock(clock_type=ClockType.STEADY_TIME))


