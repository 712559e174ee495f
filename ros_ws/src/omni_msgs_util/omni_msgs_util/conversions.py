"""Conversions between numpy arrays and the messages of the system: the one place where
messages are built or read (nodes call these, they never convert by hand).

Time is carried as integer nanoseconds (``int``), so stamps compare exactly.

Messages:

* ``/odom`` nav_msgs/Odometry: pose ``[x, y, phi]`` in ``header.frame_id`` (odom),
  twist ``[vx, vy, omega]`` in ``child_frame_id`` (base_link), REP 105.
* ``/joint_states`` sensor_msgs/JointState: wheel angles (rad), speeds (rad/s), torques
  (N m), in ros2_control's wheel sign (`omni_msgs_util.conventions.WHEEL_SIGN`).
* ``/wheel_cmd`` std_msgs/Float64MultiArray: three wheel speeds (rad/s), or the voltage
  drive's u, in ros2_control's wheel sign (`conventions.WHEEL_SIGN`).
* ``cmd_vel`` geometry_msgs/Twist or TwistStamped: body velocity ``[vx, vy, omega]`` in
  base_link (m/s, rad/s).
* ``/reference`` trajectory_msgs/MultiDOFJointTrajectory with one joint (``base_link``)
  and one point: the reference pose (``transforms[0]``, in ``header.frame_id``),
  velocity and acceleration (``velocities[0]``, ``accelerations[0]``, world frame,
  linear x, y and angular z), and ``time_from_start`` the time since the episode start.
  ``header.stamp`` is the time the reference is for (equal to the odometry stamp it
  answers).
* ``/reference_path`` nav_msgs/Path, ``/clock`` rosgraph_msgs/Clock, ``/episode_start``
  std_msgs/Header.
* The realistic plant's sensors (`omni_sim.realistic.sensors`): ``odom`` with the
  covariances of wheel odometry (`odometry_with_variances`), ``imu`` sensor_msgs/Imu (yaw
  rate and accelerations, no orientation: ``orientation_covariance[0] = -1``, as REP 145
  says), ``pose_fix`` geometry_msgs/PoseWithCovarianceStamped (stamped when the pose was
  true). A planar robot's z, roll and pitch get `PLANAR_VARIANCE`.
* The estimator's (``omni_sim.estimator_node``): those read back (`odometry_twist`,
  `imu_yaw_rate`, `pose_with_covariance_arrays`) and ``odometry/filtered``
  nav_msgs/Odometry with full planar covariances (`filtered_odometry`).
"""

from __future__ import annotations

import math
import re
import struct
from collections.abc import Sequence
from typing import Any, NamedTuple

import numpy as np
from builtin_interfaces.msg import Duration, Time
from geometry_msgs.msg import (
    PoseStamped,
    PoseWithCovarianceStamped,
    Quaternion,
    Transform,
    Twist,
    TwistStamped,
)
from nav_msgs.msg import Odometry, Path
from rclpy.serialization import serialize_message
from rosgraph_msgs.msg import Clock
from sensor_msgs.msg import Imu, JointState
from std_msgs.msg import Float64MultiArray, Header, MultiArrayDimension
from trajectory_msgs.msg import MultiDOFJointTrajectory, MultiDOFJointTrajectoryPoint

from .conventions import WHEEL_SIGN, wheels_from_message, wheels_to_message  # noqa: F401

NS = 1_000_000_000


# --- time -----------------------------------------------------------------------------

def time_to_ns(t: Time | Duration) -> int:
    """builtin_interfaces Time or Duration to integer nanoseconds."""
    return int(t.sec) * NS + int(t.nanosec)


def ns_to_time(ns: int) -> Time:
    ns = int(ns)
    return Time(sec=ns // NS, nanosec=ns % NS)


def ns_to_duration(ns: int) -> Duration:
    ns = int(ns)
    return Duration(sec=ns // NS, nanosec=ns % NS)


def header(stamp_ns: int, frame_id: str) -> Header:
    return Header(stamp=ns_to_time(stamp_ns), frame_id=frame_id)


def clock(stamp_ns: int) -> Clock:
    return Clock(clock=ns_to_time(stamp_ns))


class ClockWriter:
    """CDR bytes of rosgraph_msgs/Clock at a given time, for ``publish(bytes)``."""

    def __init__(self) -> None:
        self._template = SerializedTemplate(Clock(), ('clock.sec', 'clock.nanosec'), 'iI')

    def serialized(self, stamp_ns: int) -> bytes:
        return self._template(*divmod(int(stamp_ns), NS))


# --- orientation ----------------------------------------------------------------------

def yaw_to_quaternion(yaw: float) -> Quaternion:
    """Rotation about z by ``yaw`` (rad)."""
    half = 0.5 * float(yaw)
    return Quaternion(x=0.0, y=0.0, z=math.sin(half), w=math.cos(half))


def quaternion_to_yaw(q: Quaternion) -> float:
    """Yaw (rad, in [-pi, pi]) of a quaternion (any roll and pitch are dropped)."""
    return math.atan2(2.0 * (q.w * q.z + q.x * q.y), 1.0 - 2.0 * (q.y * q.y + q.z * q.z))


# --- odometry -------------------------------------------------------------------------

def set_stamp(t: Time, ns: int) -> None:
    """Write integer nanoseconds into an existing builtin_interfaces Time."""
    t.sec, t.nanosec = divmod(int(ns), NS)


class SerializedTemplate:
    """A message serialized once, whose numeric fields are then patched in place.

    For a node that publishes the same layout at a high rate: ``publish(bytes)`` skips
    rclpy's Python-to-C conversion (about 9 us per Odometry here, against 1 us). Field
    offsets are found by serializing the prototype twice, with a distinct sentinel in each
    field and then with its bitwise complement: a field lies where the first serialization
    holds its sentinel and the second its complement, which no other byte (a string's
    included: it is the same in both) can do, so nothing depends on hand-computed CDR
    alignment or on the prototype's strings. The output equals ``serialize_message`` of
    the same message (tested). The prototype's strings and sequence lengths are fixed at
    construction.

    :param msg: the prototype (its other fields are kept as they are).
    :param fields: paths of the patched fields, e.g. ``'header.stamp.sec'``,
        ``'position[2]'``, ``'transforms[0].header.stamp.sec'``; each an ``int32``/``uint32``
        (``'i'``/``'I'``) or ``float64`` (``'d'``) given by ``kinds``.
    """

    def __init__(self, msg: Any, fields: Sequence[str], kinds: Sequence[str]) -> None:
        self._fmt = '<' + ''.join(kinds)
        structs = [struct.Struct('<' + k) for k in kinds]
        first = [struct.pack('<I', 0x5A5A0000 + k) if kind in 'iI'
                 else struct.pack('<d', (1.0 + k) * 1.23456789e-299)
                 for k, kind in enumerate(kinds)]
        second = [bytes(b ^ 0xFF for b in p) for p in first]  # every byte differs
        raws = []
        for packed in (first, second):
            for path, st, p in zip(fields, structs, packed):
                _set_path(msg, path, st.unpack(p)[0])
            raws.append(bytes(serialize_message(msg)))
        self._offsets = []
        for path, a, b in zip(fields, first, second):
            at = [i for i in _find_all(raws[0], a) if raws[1][i:i + len(b)] == b]
            if len(at) != 1:
                raise RuntimeError(f'cannot locate field {path!r} in {type(msg).__name__}')
            self._offsets.append(at[0])
        for path, st, p in zip(fields, structs, first):  # the prototype as first serialized
            _set_path(msg, path, st.unpack(p)[0])
        self._buf = bytearray(raws[0])
        self._structs = structs

    def __call__(self, *values: float) -> bytes:
        buf = self._buf
        for st, at, v in zip(self._structs, self._offsets, values):
            st.pack_into(buf, at, v)
        return bytes(buf)


def _find_all(raw: bytes, sub: bytes) -> list[int]:
    out, at = [], raw.find(sub)
    while at >= 0:
        out.append(at)
        at = raw.find(sub, at + 1)
    return out


_INDEX = re.compile(r'^(\w+)\[(\d+)\]$')


def _set_path(msg: Any, path: str, value: float) -> None:
    *parents, last = path.split('.')
    for name in parents:
        m = _INDEX.match(name)  # an element of a sequence of messages, e.g. 'transforms[0]'
        msg = getattr(msg, m.group(1))[int(m.group(2))] if m else getattr(msg, name)
    m = _INDEX.match(last)
    if m:
        seq = list(getattr(msg, m.group(1)))
        seq[int(m.group(2))] = value
        setattr(msg, m.group(1), seq)
    else:
        setattr(msg, last, value)


_STAMP_FIELDS = ('header.stamp.sec', 'header.stamp.nanosec')
_ODOM_FIELDS = _STAMP_FIELDS + (
    'pose.pose.position.x', 'pose.pose.position.y', 'pose.pose.orientation.z',
    'pose.pose.orientation.w', 'twist.twist.linear.x', 'twist.twist.linear.y',
    'twist.twist.angular.z')


class OdometryWriter:
    """Fills one reused Odometry (publishing copies it): the fast path for a node that
    publishes at a high rate. Covariances are the 6 diagonal entries."""

    def __init__(self, frame_id: str = 'odom', child_frame_id: str = 'base_link',
                 pose_covariance: Sequence[float] | None = None,
                 twist_covariance: Sequence[float] | None = None) -> None:
        self.msg = Odometry(header=Header(frame_id=frame_id), child_frame_id=child_frame_id)
        if pose_covariance is not None:
            self.msg.pose.covariance = _diag6(pose_covariance)
        if twist_covariance is not None:
            self.msg.twist.covariance = _diag6(twist_covariance)
        self._pos, self._q = self.msg.pose.pose.position, self.msg.pose.pose.orientation
        self._lin, self._ang = self.msg.twist.twist.linear, self.msg.twist.twist.angular
        self._template: SerializedTemplate | None = None

    def serialized(self, stamp_ns: int, state: Sequence[float]) -> bytes:
        """The CDR bytes of the same message, for ``publish(bytes)``."""
        if self._template is None:
            self._template = SerializedTemplate(Odometry(
                header=Header(frame_id=self.msg.header.frame_id),
                child_frame_id=self.msg.child_frame_id, pose=self.msg.pose,
                twist=self.msg.twist), _ODOM_FIELDS, 'iI' + 'd' * 7)
        sec, nsec = divmod(int(stamp_ns), NS)
        x, y, phi, vx, vy, om = (float(v) for v in state[:6])
        half = 0.5 * phi
        return self._template(sec, nsec, x, y, math.sin(half), math.cos(half), vx, vy, om)

    def __call__(self, stamp_ns: int, state: Sequence[float]) -> Odometry:
        x, y, phi, vx, vy, om = (float(v) for v in state[:6])
        set_stamp(self.msg.header.stamp, stamp_ns)
        self._pos.x, self._pos.y = x, y
        half = 0.5 * phi
        self._q.z, self._q.w = math.sin(half), math.cos(half)
        self._lin.x, self._lin.y, self._ang.z = vx, vy, om
        return self.msg


def odometry(stamp_ns: int, state: Sequence[float], frame_id: str = 'odom',
             child_frame_id: str = 'base_link',
             pose_covariance: Sequence[float] | None = None,
             twist_covariance: Sequence[float] | None = None) -> Odometry:
    """Odometry from ``[x, y, phi, vx, vy, omega]`` (world pose, body twist)."""
    return OdometryWriter(frame_id, child_frame_id, pose_covariance,
                          twist_covariance)(stamp_ns, state)


def _diag6(d: Sequence[float]) -> np.ndarray:
    return np.diag(np.asarray(d, dtype=float)).ravel()


#: The variance of a planar robot's z, roll and pitch (and their rates) in the messages of
#: the realistic plant's sensors: known to be 0, to this (robot_localization's two_d_mode
#: sets the same).
PLANAR_VARIANCE = 1e-6


def _planar6(v: Sequence[float]) -> list[float]:
    """The 6 x 6 row-major covariance of (x, y, z, roll, pitch, yaw) from the variances of
    (x, y, yaw)."""
    x, y, yaw = (float(a) for a in v)
    return list(_diag6([x, y, PLANAR_VARIANCE, PLANAR_VARIANCE, PLANAR_VARIANCE, yaw]))


def odometry_with_variances(stamp_ns: int, state: Sequence[float], pose_variance: Sequence[float],
                            twist_variance: Sequence[float], frame_id: str = 'odom',
                            child_frame_id: str = 'base_link') -> Odometry:
    """Odometry from ``[x, y, phi, vx, vy, omega]`` with the variances of ``x, y, phi``
    and of ``vx, vy, omega`` (each 3; the planar rest at `PLANAR_VARIANCE`)."""
    msg = OdometryWriter(frame_id, child_frame_id)(stamp_ns, state)
    msg.pose.covariance = _planar6(pose_variance)
    msg.twist.covariance = _planar6(twist_variance)
    return msg


def imu(stamp_ns: int, yaw_rate: float, yaw_rate_variance: float, accel: Sequence[float],
        accel_variance: float, frame_id: str = 'base_link', gravity: float = 9.80665) -> Imu:
    """An Imu with the yaw rate (rad/s; x and y rates 0) and the accelerations ``ax, ay``
    (m/s^2, robot frame; z: ``gravity``, the specific force at rest), each with its
    variance; no orientation (``orientation_covariance[0] = -1``)."""
    msg = Imu(header=header(stamp_ns, frame_id))
    msg.orientation_covariance = [-1.0] + [0.0] * 8
    msg.angular_velocity.z = float(yaw_rate)
    v = float(yaw_rate_variance)
    msg.angular_velocity_covariance = list(np.diag([v, v, v]).ravel())
    msg.linear_acceleration.x, msg.linear_acceleration.y = float(accel[0]), float(accel[1])
    msg.linear_acceleration.z = float(gravity)
    a = float(accel_variance)
    msg.linear_acceleration_covariance = list(np.diag([a, a, a]).ravel())
    return msg


def pose_with_covariance(stamp_ns: int, pose: Sequence[float], variance: Sequence[float],
                         frame_id: str = 'map') -> PoseWithCovarianceStamped:
    """A PoseWithCovarianceStamped of ``[x, y, phi]`` with the variances of x, y, phi."""
    msg = PoseWithCovarianceStamped(header=header(stamp_ns, frame_id))
    msg.pose.pose.position.x, msg.pose.pose.position.y = float(pose[0]), float(pose[1])
    msg.pose.pose.orientation = yaw_to_quaternion(float(pose[2]))
    msg.pose.covariance = _planar6(variance)
    return msg


# --- the estimator's inputs and output (omni_sim.estimator_node) -----------------------

#: The (x, y, yaw) rows and columns of a 6 x 6 pose or twist covariance.
_PLANAR_AXES = (0, 1, 5)


def planar_covariance(cov3: Any, planar_variance: float = PLANAR_VARIANCE) -> list[float]:
    """The 6 x 6 row-major covariance of (x, y, z, roll, pitch, yaw) (or of the twist's
    six rates) from the 3 x 3 covariance of (x, y, yaw), off-diagonal terms included; z,
    roll and pitch get ``planar_variance`` on the diagonal (robot_localization's
    two_d_mode)."""
    out = np.zeros((6, 6))
    out[np.ix_(_PLANAR_AXES, _PLANAR_AXES)] = np.asarray(cov3, dtype=float).reshape(3, 3)
    out[(2, 3, 4), (2, 3, 4)] = planar_variance
    return out.ravel().tolist()


def _planar_variances(cov: Sequence[float]) -> np.ndarray:
    """The x, y and yaw variances (diagonal) of a 6 x 6 row-major covariance."""
    return np.array([cov[7 * i] for i in _PLANAR_AXES], dtype=np.float64)


def odometry_twist(msg: Odometry) -> tuple[int, np.ndarray, np.ndarray]:
    """(stamp ns, twist ``[vx, vy, omega]`` (m/s, m/s, rad/s, in ``child_frame_id``), their
    variances from the twist covariance's diagonal) of an Odometry."""
    t = msg.twist.twist
    return (time_to_ns(msg.header.stamp), np.array([t.linear.x, t.linear.y, t.angular.z]),
            _planar_variances(msg.twist.covariance))


class ImuYawRate(NamedTuple):
    """What the estimator reads of a sensor_msgs/Imu."""

    stamp_ns: int
    yaw_rate: float       # rad/s, angular_velocity.z
    variance: float       # (rad/s)^2; NaN when angular_velocity_covariance[0] is -1 (none)
    accel: np.ndarray     # linear_acceleration x, y, z, m/s^2


def imu_yaw_rate(msg: Imu) -> ImuYawRate:
    """The yaw rate of an Imu with its variance (``angular_velocity_covariance[8]``; NaN if
    the message says it has no angular velocity, first element -1, as REP 145) and its
    accelerations."""
    cov = msg.angular_velocity_covariance
    a = msg.linear_acceleration
    return ImuYawRate(time_to_ns(msg.header.stamp), float(msg.angular_velocity.z),
                      math.nan if cov[0] == -1.0 else float(cov[8]),
                      np.array([a.x, a.y, a.z], dtype=np.float64))


def pose_with_covariance_arrays(msg: PoseWithCovarianceStamped
                                ) -> tuple[int, np.ndarray, np.ndarray]:
    """(stamp ns, ``[x, y, yaw]`` (m, m, rad, in ``header.frame_id``), their variances)
    of a PoseWithCovarianceStamped."""
    p = msg.pose.pose
    return (time_to_ns(msg.header.stamp),
            np.array([p.position.x, p.position.y, quaternion_to_yaw(p.orientation)]),
            _planar_variances(msg.pose.covariance))


def filtered_odometry(stamp_ns: int, state: Sequence[float], pose_covariance: Any,
                      twist_covariance: Any, frame_id: str = 'odom',
                      child_frame_id: str = 'base_link',
                      planar_variance: float = PLANAR_VARIANCE) -> Odometry:
    """robot_localization's ``odometry/filtered``: the pose ``[x, y, phi]`` in ``frame_id``
    (the world frame) with its 3 x 3 covariance, the twist ``[vx, vy, omega]`` in
    ``child_frame_id`` (the body) with its own (`planar_covariance`)."""
    msg = OdometryWriter(frame_id, child_frame_id)(stamp_ns, state)
    msg.pose.covariance = planar_covariance(pose_covariance, planar_variance)
    msg.twist.covariance = planar_covariance(twist_covariance, planar_variance)
    return msg


def odometry_state(msg: Odometry) -> tuple[int, np.ndarray]:
    """(stamp ns, ``[x, y, phi, vx, vy, omega]``) of an Odometry."""
    p, t = msg.pose.pose, msg.twist.twist
    state = np.array([p.position.x, p.position.y, quaternion_to_yaw(p.orientation),
                      t.linear.x, t.linear.y, t.angular.z])
    return time_to_ns(msg.header.stamp), state


# --- wheels ---------------------------------------------------------------------------

def _signed(values: Sequence[float]) -> list[float]:
    """`wheels_to_message` as the list of floats a message's float64[] field takes."""
    return [float(v) for v in wheels_to_message(values)]


class JointStateWriter:
    """Fills one reused JointState for the given joints."""

    def __init__(self, names: Sequence[str]) -> None:
        self.msg = JointState(header=Header(frame_id=''), name=list(names))
        self._n = len(names)
        self._template: SerializedTemplate | None = None

    def serialized(self, stamp_ns: int, position: Sequence[float], velocity: Sequence[float],
                   effort: Sequence[float]) -> bytes:
        """The CDR bytes of the same message, for ``publish(bytes)``; raises ValueError
        unless each array has one value per joint (the layout is fixed)."""
        n = self._n
        if not len(position) == len(velocity) == len(effort) == n:
            raise ValueError(f'joint state: {n} values each expected (one per joint), got '
                             f'{len(position)}, {len(velocity)} and {len(effort)}')
        if self._template is None:
            proto = JointState(header=Header(frame_id=''), name=list(self.msg.name),
                               position=[0.0] * n, velocity=[0.0] * n, effort=[0.0] * n)
            fields = _STAMP_FIELDS + tuple(f'{f}[{i}]' for f in ('position', 'velocity',
                                                                  'effort') for i in range(n))
            self._template = SerializedTemplate(proto, fields, 'iI' + 'd' * (3 * n))
        sec, nsec = divmod(int(stamp_ns), NS)
        return self._template(sec, nsec, *_signed(position), *_signed(velocity),
                              *_signed(effort))

    def __call__(self, stamp_ns: int, position: Sequence[float], velocity: Sequence[float],
                 effort: Sequence[float]) -> JointState:
        set_stamp(self.msg.header.stamp, stamp_ns)
        self.msg.position = _signed(position)
        self.msg.velocity = _signed(velocity)
        self.msg.effort = _signed(effort)
        return self.msg


def joint_state(stamp_ns: int, names: Sequence[str], position: Sequence[float],
                velocity: Sequence[float], effort: Sequence[float]) -> JointState:
    return JointStateWriter(names)(stamp_ns, position, velocity, effort)


def joint_state_arrays(msg: JointState) -> tuple[int, list[str], np.ndarray, np.ndarray,
                                                 np.ndarray]:
    """Stamp, names, and the model's wheel angles, speeds and torques (`WHEEL_SIGN`)."""
    return (time_to_ns(msg.header.stamp), list(msg.name),
            wheels_from_message(msg.position), wheels_from_message(msg.velocity),
            wheels_from_message(msg.effort))


def wheel_command(speeds: Sequence[float]) -> Float64MultiArray:
    """``/wheel_cmd`` message from the model's three wheel speeds (rad/s) or u
    (`WHEEL_SIGN`)."""
    msg = Float64MultiArray(data=_signed(speeds))
    msg.layout.dim = [MultiArrayDimension(label='wheel', size=len(msg.data), stride=1)]
    return msg


def wheel_command_array(msg: Float64MultiArray) -> np.ndarray:
    """The model's wheel speeds (or u) of a ``/wheel_cmd`` as float64 (`WHEEL_SIGN`;
    length and values unchecked)."""
    return wheels_from_message(msg.data)


def twist_array(msg: Any) -> np.ndarray:
    """``[vx (m/s), vy (m/s), omega (rad/s)]`` of a ``cmd_vel``: a geometry_msgs/Twist, or
    the twist of a TwistStamped, in the robot frame (base_link, REP 103). The other three
    components (z, roll and pitch rates) mean nothing for a planar robot and are not read."""
    t = getattr(msg, 'twist', msg)
    return np.array([t.linear.x, t.linear.y, t.angular.z], dtype=np.float64)


def twist(velocity: Sequence[float], stamp_ns: int | None = None,
          frame_id: str = 'base_link') -> Any:
    """A ``cmd_vel`` of the body velocity ``[vx (m/s), vy (m/s), omega (rad/s)]`` in the
    robot frame: a geometry_msgs/Twist, or with ``stamp_ns`` a TwistStamped of that stamp
    in ``frame_id`` (what nav2 sends with ``enable_stamped_cmd_vel``)."""
    t = Twist()
    t.linear.x, t.linear.y, t.angular.z = (float(v) for v in velocity)
    if stamp_ns is None:
        return t
    out = TwistStamped(twist=t)
    out.header.stamp, out.header.frame_id = ns_to_time(stamp_ns), frame_id
    return out


# --- reference ------------------------------------------------------------------------

class Reference(NamedTuple):
    """A decoded ``/reference``: stamp and trajectory time (ns), world-frame arrays."""

    stamp_ns: int
    time_from_start_ns: int
    pose: np.ndarray          # x, y, phi
    velocity: np.ndarray      # dx/dt, dy/dt, dphi/dt
    acceleration: np.ndarray  # d2x/dt2, d2y/dt2, d2phi/dt2


def reference(stamp_ns: int, time_from_start_ns: int, pose: Sequence[float],
              velocity: Sequence[float], acceleration: Sequence[float],
              frame_id: str = 'odom', joint: str = 'base_link') -> MultiDOFJointTrajectory:
    tf = Transform()
    tf.translation.x, tf.translation.y = float(pose[0]), float(pose[1])
    tf.rotation = yaw_to_quaternion(pose[2])
    point = MultiDOFJointTrajectoryPoint(
        transforms=[tf], velocities=[_twist(velocity)], accelerations=[_twist(acceleration)],
        time_from_start=ns_to_duration(time_from_start_ns))
    return MultiDOFJointTrajectory(header=header(stamp_ns, frame_id), joint_names=[joint],
                                   points=[point])


def _twist(v: Sequence[float]) -> Twist:
    tw = Twist()
    tw.linear.x, tw.linear.y, tw.angular.z = float(v[0]), float(v[1]), float(v[2])
    return tw


def reference_arrays(msg: MultiDOFJointTrajectory) -> Reference:
    """Decode a ``/reference``; raises ValueError if it has no point or no transform."""
    if not msg.points or not msg.points[0].transforms:
        raise ValueError('reference message has no point with a transform')
    pt = msg.points[0]
    tf = pt.transforms[0]

    def vec(tw_list: list[Twist]) -> np.ndarray:
        if not tw_list:
            return np.zeros(3)
        tw = tw_list[0]
        return np.array([tw.linear.x, tw.linear.y, tw.angular.z])

    pose = np.array([tf.translation.x, tf.translation.y, quaternion_to_yaw(tf.rotation)])
    return Reference(time_to_ns(msg.header.stamp), time_to_ns(pt.time_from_start), pose,
                     vec(pt.velocities), vec(pt.accelerations))


def path(stamp_ns: int, poses: np.ndarray, frame_id: str = 'odom') -> Path:
    """nav_msgs/Path through ``poses`` ``(K, 3)`` = x, y, phi."""
    msg = Path(header=header(stamp_ns, frame_id))
    for x, y, phi in np.asarray(poses, dtype=float):
        ps = PoseStamped(header=msg.header)
        ps.pose.position.x, ps.pose.position.y = float(x), float(y)
        ps.pose.orientation = yaw_to_quaternion(phi)
        msg.poses.append(ps)
    return msg


def path_poses(msg: Path) -> np.ndarray:
    return np.array([[p.pose.position.x, p.pose.position.y, quaternion_to_yaw(p.pose.orientation)]
                     for p in msg.poses]).reshape(-1, 3)
