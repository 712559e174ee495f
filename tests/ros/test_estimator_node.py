"""estimator_node (`omni_sim.estimator_node`), robot_localization's ekf_node's drop-in, on
real rclpy and DDS: its outputs' frames, stamps and covariance layout, the estimate (a
constant twist, a late pose fix, set_pose), TF in both world frames, the timer, and its
parameters (the shipped file under a namespace, bad values refused)."""

from __future__ import annotations

import math
import os
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
from geometry_msgs.msg import PoseWithCovarianceStamped
from helpers import params, spin_for
from nav_msgs.msg import Odometry
from rclpy.node import Node
from sensor_msgs.msg import Imu
from tf2_msgs.msg import TFMessage

from omni_msgs_util import conversions as conv
from omni_msgs_util import topics
from omni_msgs_util.parameters import ParameterError
from omni_sim.estimator_node import EstimatorNode
from omni_sim.realistic.estimator import EkfConfig, StampedEkf, compose, wrap_angle

CONFIG = Path(__file__).resolve().parents[2] / 'ros_ws/src/omni_sim/config/estimator.yaml'
PERIOD = 20_000_000
EPOCH = 1_000_000_000_000
QOS = topics.reliable(100)
TWIST = np.array([0.3, 0.1, 0.5])


def _imu(stamp_ns: int, rate: float, variance: float) -> Imu:
    msg = Imu(header=conv.header(stamp_ns, 'base_link'))
    msg.orientation_covariance[0] = -1.0
    msg.angular_velocity.z = rate
    msg.angular_velocity_covariance[8] = variance
    return msg


def _pose(stamp_ns: int, pose, variance, frame: str) -> PoseWithCovarianceStamped:
    msg = PoseWithCovarianceStamped(header=conv.header(stamp_ns, frame))
    msg.pose.pose.position.x, msg.pose.pose.position.y = float(pose[0]), float(pose[1])
    msg.pose.pose.orientation = conv.yaw_to_quaternion(pose[2])
    cov = np.zeros((6, 6))
    cov[(0, 1, 5), (0, 1, 5)] = variance
    msg.pose.covariance = cov.ravel().tolist()
    return msg


class Probe(Node):
    """Publishes the estimator's inputs; records odometry/filtered and /tf."""

    def __init__(self, context) -> None:
        super().__init__('estimator_probe', context=context)
        self.odom_pub = self.create_publisher(Odometry, topics.ODOM, QOS)
        self.imu_pub = self.create_publisher(Imu, topics.IMU, QOS)
        self.fix_pub = self.create_publisher(PoseWithCovarianceStamped, topics.POSE_FIX, QOS)
        self.set_pub = self.create_publisher(PoseWithCovarianceStamped, topics.SET_POSE, QOS)
        self.out: list[Odometry] = []
        self.tf: list[TFMessage] = []
        self.create_subscription(Odometry, topics.ODOMETRY_FILTERED, self.out.append, QOS)
        self.create_subscription(TFMessage, topics.TF, self.tf.append, QOS)

    def odom(self, k: int, twist=TWIST, pose=(0.0, 0.0, 0.0), var=1e-6) -> None:
        self.odom_pub.publish(conv.odometry(EPOCH + k * PERIOD, [*pose, *twist],
                                            twist_covariance=[var] * 6))


def _start(runner, **overrides) -> tuple[EstimatorNode, Probe]:
    node = runner.add(EstimatorNode(context=runner.context,
                                    parameter_overrides=params(**overrides)))
    probe = runner.add(Probe(runner.context))
    assert runner.spin_until(lambda: all(p.get_subscription_count() > 0 for p in (
        probe.odom_pub, probe.imu_pub, probe.fix_pub, probe.set_pub))
        and node.odom_pub.get_subscription_count() > 0)
    return node, probe


def _step(runner, probe: Probe, k: int, **odom) -> Odometry:
    """The IMU rate of step k (taken first: it waits for its step; the first one, before
    any odometry, is dropped), then its odometry; the estimate it triggers."""
    imu = runner.node('ekf_filter_node').inputs['imu']
    received = imu.received
    probe.imu_pub.publish(_imu(EPOCH + k * PERIOD, float(odom.get('twist', TWIST)[2]), 1e-6))
    assert runner.spin_until(lambda: imu.received == received + 1, 5.0)
    n = len(probe.out)
    probe.odom(k, **odom)
    assert runner.spin_until(lambda: len(probe.out) == n + 1, 5.0), k
    return probe.out[-1]


def _pose_of(msg: Odometry) -> np.ndarray:
    return conv.odometry_state(msg)[1][:3]


# --- conversions ----------------------------------------------------------------------

def test_the_estimators_conversions_read_and_lay_out_planar_covariances():
    stamp, rate, var, accel = conv.imu_yaw_rate(_imu(123, 0.25, 4e-6))
    assert (stamp, rate, var) == (123, 0.25, 4e-6) and accel.shape == (3,)
    none = Imu()
    none.angular_velocity_covariance[0] = -1.0
    assert math.isnan(conv.imu_yaw_rate(none).variance)
    stamp, pose, var = conv.pose_with_covariance_arrays(_pose(77, [1.0, -2.0, 3.0],
                                                              [0.1, 0.2, 0.3], 'map'))
    assert stamp == 77
    np.testing.assert_allclose(pose, [1.0, -2.0, 3.0])
    np.testing.assert_allclose(var, [0.1, 0.2, 0.3])
    odom = conv.odometry(5, [0, 0, 0, 0.1, 0.2, 0.3], twist_covariance=[1, 2, 3, 4, 5, 6])
    stamp, twist, var = conv.odometry_twist(odom)
    assert stamp == 5 and twist.tolist() == [0.1, 0.2, 0.3] and var.tolist() == [1, 2, 6]
    cov3 = np.array([[1.0, 0.1, 0.2], [0.1, 2.0, 0.3], [0.2, 0.3, 3.0]])
    msg = conv.filtered_odometry(9, [1, 2, 0.5, 0.1, 0.2, 0.3], cov3, 2 * cov3, 'map', 'base')
    pose_cov = np.reshape(msg.pose.covariance, (6, 6))
    np.testing.assert_array_equal(pose_cov[np.ix_((0, 1, 5), (0, 1, 5))], cov3)
    np.testing.assert_array_equal(np.diag(pose_cov)[2:5], 1e-6)
    assert pose_cov[0, 2] == 0.0 and np.array_equal(pose_cov, pose_cov.T)
    twist_cov = np.reshape(msg.twist.covariance, (6, 6))
    np.testing.assert_array_equal(twist_cov[np.ix_((0, 1, 5), (0, 1, 5))], 2 * cov3)
    assert (msg.header.frame_id, msg.child_frame_id) == ('map', 'base')


# --- the estimate ---------------------------------------------------------------------

def test_a_constant_twist_is_integrated_and_each_estimate_has_its_odometrys_stamp(runner):
    node, probe = _start(runner)
    outs = [_step(runner, probe, k) for k in range(51)]
    assert [conv.time_to_ns(m.header.stamp) for m in outs] == [EPOCH + k * PERIOD
                                                               for k in range(51)]
    last = outs[-1]
    assert (last.header.frame_id, last.child_frame_id) == ('odom', 'base_link')
    # 1 s on a circle of radius 0.63 m: the arc's closed form
    w, t = TWIST[2], 1.0
    ix = np.array([[math.sin(w * t), math.cos(w * t) - 1.0],
                   [1.0 - math.cos(w * t), math.sin(w * t)]]) / w
    want = [*(ix @ TWIST[:2]), w * t]
    np.testing.assert_allclose(_pose_of(last), want, atol=1e-4)
    np.testing.assert_allclose(conv.odometry_state(last)[1][3:], TWIST, atol=1e-5)
    pose_cov, twist_cov = (np.reshape(c, (6, 6)) for c in (last.pose.covariance,
                                                           last.twist.covariance))
    for cov in (pose_cov, twist_cov):
        np.testing.assert_array_equal(np.diag(cov)[2:5], 1e-6)
        assert (np.diag(cov)[[0, 1, 5]] > 0).all() and np.array_equal(cov, cov.T)
    assert pose_cov[0, 0] > 1e-4  # the position's uncertainty grows without fixes
    # TF: odom -> base_link, the estimate, with its stamp
    assert runner.spin_until(lambda: len(probe.tf) >= 51)
    tf = probe.tf[-1].transforms[0]
    assert (tf.header.frame_id, tf.child_frame_id) == ('odom', 'base_link')
    assert tf.header.stamp == last.header.stamp
    assert tf.transform.translation.x == last.pose.pose.position.x
    assert tf.transform.rotation == last.pose.pose.orientation
    assert node.counts()['published'] == 51


def test_a_late_pose_fix_moves_the_estimate_as_the_filter_fused_at_its_stamp(runner):
    """The node equals the core (`StampedEkf`) fed the same messages; the fix, 6 periods
    late and 0.3 m ahead, pulls the estimate towards it."""
    node, probe = _start(runner)
    core = StampedEkf(PERIOD, EkfConfig(), history_steps=25)
    fix = np.array([0.5, 0.3, 0.2])
    for k in range(31):
        if k == 30:
            probe.fix_pub.publish(_pose(EPOCH + 24 * PERIOD, fix, [1e-4] * 3, 'odom'))
            assert runner.spin_until(lambda: node.filter.counts['fixes'] == 1)
            core.pose_fix(EPOCH + 24 * PERIOD, fix, [1e-4] * 3)
        before = _pose_of(probe.out[-1]) if probe.out else None
        out = _step(runner, probe, k)
        core.gyro(EPOCH + k * PERIOD, TWIST[2], 1e-6)
        core.odometry(EPOCH + k * PERIOD, TWIST, [1e-6] * 3)
        np.testing.assert_allclose(_pose_of(out), core.ekf.state[0, :3], rtol=0, atol=1e-9)
    moved = _pose_of(out) - before
    assert np.dot(moved[:2] - 0.02 * TWIST[:2], fix[:2] - before[:2]) > 0
    assert node.filter.ekf.dropped_fixes == 0
    # one older than history_length (0.5 s) is dropped and counted
    probe.fix_pub.publish(_pose(EPOCH + 3 * PERIOD, fix, [1e-4] * 3, 'odom'))
    assert runner.spin_until(lambda: node.counts()['dropped_fixes'] == 1)


def test_set_pose_puts_the_estimate_at_rest_there(runner):
    node, probe = _start(runner)
    for k in range(10):
        _step(runner, probe, k)
    probe.set_pub.publish(_pose(0, [2.0, -1.0, 3.0], [1e-6] * 3, 'odom'))
    assert runner.spin_until(lambda: node.filter.counts['set_pose'] == 1)
    out = _step(runner, probe, 10, twist=(0.0, 0.0, 0.0))
    np.testing.assert_allclose(_pose_of(out), [2.0, -1.0, 3.0], atol=1e-9)
    # the message's variance (1e-6 m^2) and one period's growth since
    assert 1e-6 < out.pose.covariance[0] < 1e-5 < probe.out[-2].pose.covariance[0]


def test_in_the_map_frame_the_tf_is_map_to_odom_from_the_latest_odometry(runner):
    """world_frame map: the estimate in map (fixes in map); TF map -> odom such that
    map -> odom -> base_link (the odometry's own pose) is the estimate."""
    node, probe = _start(runner, world_frame='map')
    for k in range(20):
        odom_pose = (0.01 * k, -0.02 * k, 0.001 * k)  # the wheel odometry's drifting pose
        out = _step(runner, probe, k, pose=odom_pose)
        if k == 10:
            probe.fix_pub.publish(_pose(EPOCH + 8 * PERIOD, [1.0, 1.0, 0.5], [1e-4] * 3,
                                        'map'))
            probe.fix_pub.publish(_pose(EPOCH + 8 * PERIOD, [1.0, 1.0, 0.5], [1e-4] * 3,
                                        'odom'))  # not the world frame: refused
            assert runner.spin_until(lambda: node.filter.counts['fixes'] == 1
                                     and node.refused['pose_fix'] == 1)
    assert (out.header.frame_id, out.child_frame_id) == ('map', 'base_link')
    assert runner.spin_until(lambda: len(probe.tf) >= 20)
    tf = probe.tf[-1].transforms[0]
    assert (tf.header.frame_id, tf.child_frame_id) == ('map', 'odom')
    assert tf.header.stamp == out.header.stamp
    m2o = [tf.transform.translation.x, tf.transform.translation.y,
           conv.quaternion_to_yaw(tf.transform.rotation)]
    chained = compose(m2o, odom_pose)
    est = _pose_of(out)
    np.testing.assert_allclose(chained[:2], est[:2], atol=1e-9)
    assert abs(wrap_angle(chained[2] - est[2])) < 1e-9
    assert np.linalg.norm(est[:2] - odom_pose[:2]) > 0.1  # the fix moved it off odometry


def test_with_a_frequency_a_timer_publishes_the_latest_estimate_once_per_stamp(runner):
    node, probe = _start(runner, frequency=20.0)
    for k in range(3):
        probe.odom(k)
        assert runner.spin_until(lambda k=k: node.counts()['odom'] == k + 1)
    spin_for(runner.executor, 0.5)
    stamps = [conv.time_to_ns(m.header.stamp) for m in probe.out]
    assert stamps and stamps[-1] == EPOCH + 2 * PERIOD
    assert stamps == sorted(set(stamps))  # never the same stamp twice


# --- parameters -----------------------------------------------------------------------

def test_the_shipped_parameter_file_loads_under_a_namespace(runner):
    node = runner.add(EstimatorNode(context=runner.context, cli_args=[
        '--ros-args', '-r', '__ns:=/robot1', '--params-file', str(CONFIG)]))
    assert node.get_name() == 'ekf_filter_node' and node.get_namespace() == '/robot1'
    assert node.world_frame == 'map' and node.map_mode
    assert node.get_parameter('history_length').value == 0.5
    assert node.filter.ekf.history_steps == 25
    assert node.odom_pub.topic_name == '/robot1/odometry/filtered'
    assert node.tf_pub.frame_id == 'map' and node.tf_pub.child_frame_id == 'odom'
    # the file states the core's tuned noises (the filter runs with them)
    assert node.filter.ekf.config == EkfConfig()


def test_the_executable_runs_with_the_parameter_file_and_refuses_a_bad_value():
    cmd = [sys.executable, '-m', 'omni_sim.estimator_node', '--ros-args']
    env = dict(os.environ)
    proc = subprocess.run(cmd + ['-p', 'frequency:=-1.0'], capture_output=True, text=True,
                          timeout=60, env=env)
    assert proc.returncode == 2
    assert proc.stderr == "estimator_node: error: parameter 'frequency': must be >= 0, " \
                          'got -1.0\n'
    proc = subprocess.Popen(cmd + ['-r', '__ns:=/robot1', '--params-file', str(CONFIG)],
                            stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True,
                            env=env)
    try:
        with pytest.raises(subprocess.TimeoutExpired):
            proc.wait(timeout=4.0)  # still running: nothing refused
    finally:
        proc.terminate()
        out, _ = proc.communicate(timeout=20)
    assert 'error' not in out.lower(), out


@pytest.mark.parametrize('overrides, name', [
    ({'world_frame': 'base_link'}, 'world_frame'),
    ({'odom_frame': 'base_link'}, 'map_frame'),
    ({'rate_hz': 0.0}, 'rate_hz'),
    ({'frequency': -5.0}, 'frequency'),
    ({'frequency': 'fast'}, 'frequency'),
    ({'initial_state': [0.0, 0.0, 0.0]}, 'initial_state'),
    ({'accel_noise': -1.0}, 'accel_noise'),
    ({'min_variance': 0.0}, 'min_variance'),
    ({'odom0': 'odom'}, 'odom0'),  # robot_localization's sensor set-up is not read
])
def test_bad_parameters_stop_the_node_naming_the_parameter(ros_context, overrides, name):
    with pytest.raises(ParameterError, match=name):
        EstimatorNode(context=ros_context, parameter_overrides=params(**overrides))
