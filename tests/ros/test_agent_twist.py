"""agent_node's body-twist output (``output:=cmd_vel``): what a base controller, twist_mux
or a robot's driver takes. Through sim_node in lockstep the loop on ``cmd_vel`` is the loop
on ``wheel_cmd`` (the twist is the inverse kinematics of the same wheel speeds), a
stamped twist carries the stamp and frame of the odometry it answers, and a policy that
commands u (voltage drive) is refused."""

from __future__ import annotations

import numpy as np
import pytest
import rclpy
from geometry_msgs.msg import TwistStamped
from helpers import RELIABLE, params
from nav_msgs.msg import Odometry

from omni_ddpg_agent.ros.agent_node import AgentNode
from omni_ddpg_agent.ros.runner import Runner
from omni_msgs_util import conversions as conv
from omni_msgs_util.parameters import ParameterError
from omni_sim.reference_node import ReferenceNode
from omni_sim.sim_node import SimNode


def _loop(runner, ticks: int, **agent) -> AgentNode:
    """A lockstep PID loop on the circle run for ``ticks`` commands; the agent, its log
    kept."""
    runner.add(SimNode(context=runner.context, parameter_overrides=params(
        lockstep=True, cmd_vel_stamped=agent.get('cmd_vel_stamped', False))))
    runner.add(ReferenceNode(context=runner.context))
    a = runner.add(AgentNode(context=runner.context, parameter_overrides=params(
        policy='pid', lockstep=True, reset_on_start=True, **agent)))
    a.keep_log = True
    assert runner.spin_until(lambda: a.commands >= ticks, 60.0), a.counts()
    return a


def test_the_loop_on_cmd_vel_is_the_loop_on_wheel_cmd():
    """The same states and commands, tick by tick (the twist is w = J v inverted, turned
    back into wheel speeds by the simulator: equal to float rounding)."""
    with Runner() as runner:
        a = _loop(runner, 150)
        assert a.cmd_vel_pub is None
        wheels = list(a.log[:150])
    with Runner() as runner:
        b = _loop(runner, 150, output='cmd_vel')
        assert b.cmd_pub is None
        twist = list(b.log[:150])
    assert len(wheels) == len(twist) == 150
    np.testing.assert_allclose([r.state for r in twist], [r.state for r in wheels],
                               atol=1e-9)
    np.testing.assert_allclose([r.command for r in twist], [r.command for r in wheels],
                               atol=1e-9)
    assert abs(wheels[-1].state[0] - wheels[0].state[0]) > 0.05  # the robot moved


def test_a_stamped_twist_carries_the_odometrys_stamp_and_frame(runner):
    got: list[TwistStamped] = []
    odom_stamps: list[int] = []
    probe = runner.add(rclpy.create_node('twist_probe', context=runner.context))
    probe.create_subscription(TwistStamped, 'cmd_vel', got.append, RELIABLE)
    probe.create_subscription(
        Odometry, 'odom', lambda m: odom_stamps.append(conv.time_to_ns(m.header.stamp)),
        RELIABLE)
    _loop(runner, 20, output='cmd_vel', cmd_vel_stamped=True)
    assert runner.spin_until(lambda: len(got) >= 10, 10.0)
    stamps = [conv.time_to_ns(m.header.stamp) for m in got]
    assert set(stamps) <= set(odom_stamps) and len(set(stamps)) == len(stamps)
    assert {m.header.frame_id for m in got} == {'base_link'}


def test_a_voltage_policy_cannot_output_a_twist(ros_context):
    with pytest.raises(ParameterError, match="'voltage' drive"):
        AgentNode(context=ros_context, parameter_overrides=params(
            policy='computed-torque', output='cmd_vel'))
    with pytest.raises(ParameterError, match='output'):
        AgentNode(context=ros_context, parameter_overrides=params(output='twist'))
