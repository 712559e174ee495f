"""/diagnostics that mean something: each node's status turns WARN or ERROR for what went
wrong in its last second (watchdog, rejected or saturated commands, a slipping rate, stale
inputs, non-finite outputs, lost messages), with a message that says it, and OK again once
it is over."""

from __future__ import annotations

import numpy as np
from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus
from helpers import RELIABLE, Probe, params
from nav_msgs.msg import Odometry
from rclpy.node import Node

from omni_ddpg_agent.ros.agent_node import AgentNode
from omni_msgs_util import conversions as conv
from omni_msgs_util import topics
from omni_msgs_util.diagnostics import Growth, status
from omni_msgs_util.recorder_node import RecorderNode
from omni_sim.sim_node import SimNode

OK, WARN, ERROR = DiagnosticStatus.OK, DiagnosticStatus.WARN, DiagnosticStatus.ERROR


class Diagnostics(Node):
    def __init__(self, context) -> None:
        super().__init__('diag_probe', context=context)
        self.seen: list[DiagnosticStatus] = []
        self.create_subscription(DiagnosticArray, topics.DIAGNOSTICS,
                                 lambda m: self.seen.extend(m.status), topics.reliable(100))

    def of(self, prefix: str) -> list[DiagnosticStatus]:
        return [s for s in self.seen if s.name.startswith(prefix)]

    def values(self, s: DiagnosticStatus) -> dict[str, str]:
        return {kv.key: kv.value for kv in s.values}


def test_status_takes_the_worst_level_and_growth_counts_the_last_period():
    s = status('x', {'a': 1}, [(WARN, 'late'), (ERROR, 'broken')])
    assert s.level == ERROR and s.message == 'late; broken'
    assert status('x', {}, []).level == OK
    g = Growth()
    assert g.grew({'n': 5, 'mode': 'on'}) == {'n': 5}
    assert g.grew({'n': 7}) == {'n': 2}


def test_sim_node_warns_of_the_watchdog_rejected_and_saturated_commands(runner):
    runner.add(SimNode(context=runner.context))  # fixed rate: the watchdog is on
    probe = runner.add(Probe(runner.context))
    diag = runner.add(Diagnostics(runner.context))
    assert runner.spin_until(lambda: diag.of('sim_node'), 5.0)
    first = diag.of('sim_node')[-1]
    assert first.level == WARN and 'watchdog' in first.message  # no command yet
    # commands: one rejected, the others saturated, for a while
    before = len(diag.of('sim_node'))
    for i in range(60):
        probe.send([float('nan')] * 3 if i == 0 else [100.0, 0.0, 0.0])
        runner.spin_for(0.02)
    n = len(diag.seen)
    assert runner.spin_until(lambda: len(diag.seen) > n, 3.0)
    last = diag.of('sim_node')[-1]
    assert last.level == WARN and 'saturated' in last.message, last.message
    # the rejection in the status of its own second: under load the loop can take more
    # than two of them, so any status since the loop began, not only the last two
    assert any('rejected' in s.message for s in diag.of('sim_node')[before:]), \
        [s.message for s in diag.of('sim_node')[before:]]
    # a steady, valid command: OK again
    for _ in range(150):
        probe.send([1.0, 1.0, 1.0])
        runner.spin_for(0.02)
    assert diag.of('sim_node')[-1].level == OK, diag.of('sim_node')[-1].message


def test_agent_node_warns_of_stale_inputs_and_reports_latency(runner):
    agent = runner.add(AgentNode(context=runner.context, parameter_overrides=params(policy='pid')))
    diag = runner.add(Diagnostics(runner.context))
    assert runner.spin_until(lambda: diag.of('agent_node'), 5.0)
    s = diag.of('agent_node')[-1]
    assert s.level == WARN and 'stale inputs' in s.message
    # with a simulator and a reference it acts: OK, and the latency is reported
    from omni_sim.reference_node import ReferenceNode
    runner.add(SimNode(context=runner.context))
    runner.add(ReferenceNode(context=runner.context))
    assert runner.spin_until(lambda: agent.commands > 100, 10.0)
    n = len(diag.seen)
    assert runner.spin_until(lambda: len(diag.of('agent_node')) > 0 and len(diag.seen) > n + 2,
                             5.0)
    last = diag.of('agent_node')[-1]
    values = diag.values(last)
    assert last.level == OK, last.message
    assert 0 < float(values['latency_p50_us']) <= float(values['latency_p99_us'])


def test_agent_node_reports_an_error_for_non_finite_outputs(runner):
    agent = runner.add(AgentNode(context=runner.context, parameter_overrides=params(policy='pid')))
    probe = runner.add(Probe(runner.context))
    diag = runner.add(Diagnostics(runner.context))
    ref_pub = probe.create_publisher(type(conv.reference(0, 0, [0, 0, 0], [0, 0, 0],
                                                         [0, 0, 0])), topics.REFERENCE,
                                     RELIABLE)
    for k in range(1, 250):  # huge but finite odometry and reference: PID overflows
        stamp = k * 20_000_000
        probe.odom_pub.publish(conv.odometry(stamp, [1e308, -1e308, 0.0, 1e308, 0.0, 0.0]))
        ref_pub.publish(conv.reference(stamp, stamp, [-1e308, 1e308, 0.0], [1e308, 0.0, 0.0],
                                       [0.0] * 3))
        runner.spin_for(0.02)
        if agent.nonfinite_commands > 5:  # (the first ones go out before discovery ends)
            break
    assert agent.nonfinite_commands > 5
    assert runner.spin_until(lambda: any(s.level == ERROR for s in diag.of('agent_node')), 3.0)
    assert 'non-finite' in [s for s in diag.of('agent_node') if s.level == ERROR][0].message


def test_recorder_node_reports_what_it_wrote(runner, tmp_path):
    rec = runner.add(RecorderNode(context=runner.context, parameter_overrides=params(
        output=str(tmp_path / 'b.mcap'))))
    probe = runner.add(Probe(runner.context))
    diag = runner.add(Diagnostics(runner.context))
    pub = probe.create_publisher(Odometry, topics.ODOM, RELIABLE)
    assert runner.spin_until(lambda: pub.get_subscription_count() >= 2, 5.0)  # recorder, probe
    for k in range(50):
        pub.publish(conv.odometry(k, np.zeros(6)))
    assert runner.spin_until(lambda: rec.received['/odom'] == 50, 5.0)
    assert runner.spin_until(lambda: any(
        int(diag.values(s)['messages']) >= 50 and int(diag.values(s)['file_bytes']) > 0
        for s in diag.of('recorder_node')), 5.0)
    s = diag.of('recorder_node')[-1]
    assert s.level == OK and int(diag.values(s)['bytes_received']) >= 50 * 700
    assert diag.values(s)['lost'] == '0'


def test_statuses_name_their_robot_under_a_namespace(runner):
    """Under /robot1 a status is named ``robot1/sim_node: ...`` with hardware_id
    ``omni_sim/robot1``, so that an aggregator tells the robots apart; at the root the
    names stay ``sim_node: ...``."""
    runner.add(SimNode(context=runner.context, namespace='robot1'))
    runner.add(SimNode(context=runner.context))
    runner.add(AgentNode(context=runner.context, namespace='robot1',
                         parameter_overrides=params(policy='pid')))
    diag = runner.add(Diagnostics(runner.context))
    assert runner.spin_until(lambda: diag.of('robot1/sim_node: ') and diag.of('sim_node: ')
                             and diag.of('robot1/agent_node: '), 5.0)
    assert {s.hardware_id for s in diag.of('robot1/sim_node: ')} == {'omni_sim/robot1'}
    assert {s.hardware_id for s in diag.of('sim_node: ')} == {'omni_sim'}
    assert {s.hardware_id for s in diag.of('robot1/agent_node: ')} == {'omni/robot1'}
