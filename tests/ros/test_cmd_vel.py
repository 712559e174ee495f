"""sim_node driven by ``cmd_vel`` as teleop and nav2 send it: geometry_msgs/Twist (or
TwistStamped), turned into wheel speeds by the inverse kinematics, through the same filter
and watchdog as ``wheel_cmd``; with both inputs in use, the newest wins and is counted."""

from __future__ import annotations

import math

import numpy as np
import pytest
from geometry_msgs.msg import Twist, TwistStamped
from helpers import RELIABLE, Probe, params

from omni_msgs_util import conversions as conv
from omni_msgs_util import topics
from omni_sim.kinematics import wheel_speeds
from omni_sim.sim_node import SimNode


def twist(vx: float, vy: float, wz: float, stamped: bool = False):
    t = Twist()
    t.linear.x, t.linear.y, t.angular.z = vx, vy, wz
    if stamped:
        return TwistStamped(twist=t)
    return t


@pytest.mark.parametrize('stamped', [False, True])
def test_a_body_velocity_command_drives_the_robot_at_that_velocity(runner, stamped):
    sim = runner.add(SimNode(context=runner.context, parameter_overrides=params(
        lockstep=True, cmd_vel_stamped=stamped)))
    probe = runner.add(Probe(runner.context))
    pub = probe.create_publisher(TwistStamped if stamped else Twist, topics.CMD_VEL, RELIABLE)
    assert runner.spin_until(lambda: pub.get_subscription_count() == 1, 5.0)
    target = (0.3, -0.2, 0.8)  # m/s, m/s, rad/s in base_link
    for i in range(150):  # 3 s: the wheel-speed loops settle
        pub.publish(twist(*target, stamped))
        assert runner.spin_until(lambda n=i: sim.tick >= n + 1, 5.0)
    assert runner.spin_until(lambda: len(probe.odom) >= 150, 5.0)
    _, state = conv.odometry_state(probe.odom[-1])
    np.testing.assert_allclose(state[3:], target, atol=0.01)  # body twist, as commanded
    assert sim.cmd_vel_received == 150 and sim.filter.accepted == 150
    # and the commanded wheel speeds are the inverse kinematics of the twist
    w = wheel_speeds(np.array(target), sim.params.r, sim.params.L)
    np.testing.assert_allclose(sim.sim.wheel_speeds, w, rtol=0.02)


def test_a_twist_past_the_wheels_bound_keeps_its_direction(runner):
    """(1.2, 0, 0) m/s asks a wheel for more than its bound: the three wheel speeds are
    scaled by one factor (the robot goes straight, slower), not clipped wheel by wheel
    (which turned it: about -0.4 rad/s)."""
    sim = runner.add(SimNode(context=runner.context, parameter_overrides=params(lockstep=True)))
    probe = runner.add(Probe(runner.context))
    pub = probe.create_publisher(Twist, topics.CMD_VEL, RELIABLE)
    assert runner.spin_until(lambda: pub.get_subscription_count() == 1, 5.0)
    asked = np.array([1.2, 0.0, 0.0])
    w = wheel_speeds(asked, sim.params.r, sim.params.L)
    bound = sim.filter.bound
    assert np.abs(w).max() > bound  # the case: past the bound
    for i in range(150):
        pub.publish(twist(*asked))
        assert runner.spin_until(lambda n=i: sim.tick >= n + 1, 5.0)
    assert runner.spin_until(lambda: len(probe.odom) >= 150, 5.0)
    scale = bound / np.abs(w).max()
    np.testing.assert_allclose(sim.sim.wheel_speeds, w * scale, rtol=0.02)
    _, state = conv.odometry_state(probe.odom[-1])
    np.testing.assert_allclose(state[3:], asked * scale, atol=0.02)  # straight, slower
    assert sim.filter.clipped == 150


def test_a_non_finite_twist_is_rejected_and_counted(runner):
    sim = runner.add(SimNode(context=runner.context, parameter_overrides=params(lockstep=True)))
    probe = runner.add(Probe(runner.context))
    pub = probe.create_publisher(Twist, topics.CMD_VEL, RELIABLE)
    assert runner.spin_until(lambda: pub.get_subscription_count() == 1, 5.0)
    pub.publish(twist(math.nan, 0.0, 0.0))  # (commands are taken at depth 1: one by one)
    assert runner.spin_until(lambda: sim.cmd_vel_received == 1, 5.0)
    pub.publish(twist(0.1, 0.0, 0.0))
    assert runner.spin_until(lambda: sim.cmd_vel_received == 2, 5.0)
    assert sim.filter.rejected['non_finite'] == 1 and sim.tick == 1


def test_the_newest_command_wins_and_switches_are_counted(runner):
    sim = runner.add(SimNode(context=runner.context))  # fixed rate, 50 Hz
    probe = runner.add(Probe(runner.context))
    pub = probe.create_publisher(Twist, topics.CMD_VEL, RELIABLE)
    assert runner.spin_until(lambda: pub.get_subscription_count() == 1
                             and probe.cmd_pub.get_subscription_count() == 1, 5.0)
    probe.send([1.0, 2.0, 3.0])
    assert runner.spin_until(lambda: sim.filter.accepted == 1, 5.0)
    assert list(sim._cmd) == [1.0, 2.0, 3.0]  # noqa: SLF001
    pub.publish(twist(0.2, 0.0, 0.0))
    assert runner.spin_until(lambda: sim.filter.accepted == 2, 5.0)
    w = wheel_speeds(np.array([0.2, 0.0, 0.0]), sim.params.r, sim.params.L)
    np.testing.assert_allclose(sim._cmd, w)  # noqa: SLF001
    probe.send([0.5, 0.5, 0.5])
    assert runner.spin_until(lambda: sim.filter.accepted == 3, 5.0)
    assert list(sim._cmd) == [0.5, 0.5, 0.5]  # noqa: SLF001
    assert sim.input_switches == 2
    # cmd_vel alone stops too when it goes quiet: the same watchdog
    pub.publish(twist(0.2, 0.0, 0.0))
    assert runner.spin_until(lambda: sim.timeouts >= 1, 5.0)
    assert list(sim._cmd) == [0.0, 0.0, 0.0]  # noqa: SLF001


def test_voltage_drive_takes_no_cmd_vel(runner):
    sim = runner.add(SimNode(context=runner.context, parameter_overrides=params(
        lockstep=True, drive_mode='voltage')))
    probe = runner.add(Probe(runner.context))
    pub = probe.create_publisher(Twist, topics.CMD_VEL, RELIABLE)
    assert runner.spin_until(lambda: probe.cmd_pub.get_subscription_count() == 1, 5.0)
    runner.spin_for(0.5)
    assert sim.cmd_vel_input is None and pub.get_subscription_count() == 0
