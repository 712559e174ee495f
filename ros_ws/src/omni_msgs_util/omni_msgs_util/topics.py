"""The system's topics and services: names, message types and QoS profiles, in one place.

Every node of the stack (sim_node, reference_node, agent_node, recorder_node,
player_node) takes its names and profiles from here. Names without a leading slash are
relative: they resolve in the node's namespace (``/robot1/odom`` for a node in
``/robot1``), so several robots can run side by side. ``/clock``, ``/diagnostics`` and
``/tf`` are global, as ROS expects them (robots sharing ``/tf`` tell their frames apart by
a frame prefix). Profiles:

* `RELIABLE`: reliable, volatile, keep the last 10: the data streams (odometry, joint
  states, references). A subscription to a sensor stream (odometry) also takes a
  best-effort publisher (SensorDataQoS, micro-ROS): `omni_msgs_util.bounded_input`
  subscribes again best effort when one appears.
* `COMMAND`: reliable, volatile, keep the last 1: the commands (``wheel_cmd``,
  ``cmd_vel``), sent and taken: a command that waited behind a newer one is stale (depth
  10 could queue 200 ms of them at 50 Hz).
* `LATCHED`: reliable, transient local, depth 1: state that a late subscriber must still
  get (`EPISODE_START`, `REFERENCE_PATH`).
* `CLOCK_QOS`, `DIAGNOSTICS_QOS`: depth 1 and 10, reliable, volatile.
* `TF_QOS`: depth 100, reliable, volatile (tf2_ros's broadcaster).
"""

from __future__ import annotations

from rclpy.qos import DurabilityPolicy, QoSProfile, ReliabilityPolicy

ODOM = 'odom'
JOINT_STATES = 'joint_states'
EPISODE_START = 'episode_start'
WHEEL_CMD = 'wheel_cmd'
#: sim_node's body-velocity command (geometry_msgs/Twist or TwistStamped), as teleop and
#: nav2 send it.
CMD_VEL = 'cmd_vel'
INITIALPOSE = 'initialpose'
REFERENCE = 'reference'
REFERENCE_PATH = 'reference_path'
CLOCK = '/clock'
DIAGNOSTICS = '/diagnostics'
#: tf2's transform topic (tf2_msgs/msg/TFMessage, `TF_QOS`), global like tf2_ros's
#: TransformBroadcaster's; written by `omni_msgs_util.tf_out`. Not in `TYPES`: tf2_msgs is
#: optional (its message package may be missing on a machine with the ROS 2 wheels).
TF = '/tf'
#: tf2's latched static transforms (robot_state_publisher's fixed joints), global as ``/tf``.
TF_STATIC = '/tf_static'
#: The realistic plant's sensors (sim_node ``plant:=realistic|mujoco``): the IMU
#: (sensor_msgs/Imu), the external pose fix (geometry_msgs/PoseWithCovarianceStamped,
#: stamped when it was true), and the ground truth (nav_msgs/Odometry in the map frame),
#: kept on its own topic so that no estimate is ever mixed with it.
IMU = 'imu'
POSE_FIX = 'pose_fix'
GROUND_TRUTH = 'ground_truth/odom'
#: The estimator's output (nav_msgs/Odometry), robot_localization's ekf_node's name.
ODOMETRY_FILTERED = 'odometry/filtered'
#: robot_localization's reset of the estimate (geometry_msgs/PoseWithCovarianceStamped).
SET_POSE = 'set_pose'
#: robot_state_publisher's URDF topic (std_msgs/msg/String, reliable, transient local, depth
#: 1), relative like its publisher's; RViz's RobotModel reads it.
ROBOT_DESCRIPTION = 'robot_description'

#: sim_node's reset service (std_srvs/Trigger), private to the node; its reply is
#: written and read by `omni_msgs_util.reset_protocol`.
SIM_RESET = '~/reset'
#: where agent_node finds it by default: sim_node in the agent's own namespace
#: (``/robot1/sim_node/reset`` for an agent in ``/robot1``).
SIM_RESET_DEFAULT = 'sim_node/reset'
#: reference_node's restart service (std_srvs/Trigger).
REFERENCE_RESTART = '~/restart'
#: reference_node's input of paths to follow (nav_msgs/Path, `PATH_QOS`), private to the node
#: (``/reference_node/path``); not in `TYPES`, which lists the recorded system topics.
PATH = '~/path'

#: Message type of each topic (the names as above).
TYPES = {
    ODOM: 'nav_msgs/msg/Odometry',
    JOINT_STATES: 'sensor_msgs/msg/JointState',
    WHEEL_CMD: 'std_msgs/msg/Float64MultiArray',
    REFERENCE: 'trajectory_msgs/msg/MultiDOFJointTrajectory',
    REFERENCE_PATH: 'nav_msgs/msg/Path',
    EPISODE_START: 'std_msgs/msg/Header',
    CLOCK: 'rosgraph_msgs/msg/Clock',
    DIAGNOSTICS: 'diagnostic_msgs/msg/DiagnosticArray',
    IMU: 'sensor_msgs/msg/Imu',
    POSE_FIX: 'geometry_msgs/msg/PoseWithCovarianceStamped',
    GROUND_TRUTH: 'nav_msgs/msg/Odometry',
    ODOMETRY_FILTERED: 'nav_msgs/msg/Odometry',
    SET_POSE: 'geometry_msgs/msg/PoseWithCovarianceStamped',
}
#: What a replay in RViz or Foxglove needs besides `TYPES`, published by other nodes
#: (robot_state_publisher, teleop, nav2) with types this package does not fix (cmd_vel
#: may be Twist or TwistStamped): recorder_node records them by default once discovery
#: reports them, with the type reported.
REPLAY_EXTRAS = (TF, TF_STATIC, ROBOT_DESCRIPTION, CMD_VEL)
#: Topics published with `LATCHED`.
LATCHED_NAMES = frozenset({REFERENCE_PATH, EPISODE_START})


def reliable(depth: int = 10) -> QoSProfile:
    """Reliable, volatile, keep the last ``depth`` messages."""
    return QoSProfile(depth=depth, reliability=ReliabilityPolicy.RELIABLE)


def latched(depth: int = 1) -> QoSProfile:
    """Reliable and transient local: a late subscriber gets the last ``depth`` messages."""
    return QoSProfile(depth=depth, reliability=ReliabilityPolicy.RELIABLE,
                      durability=DurabilityPolicy.TRANSIENT_LOCAL)


def absolute(name: str, namespace: str = '/') -> str:
    """``name`` resolved in ``namespace`` (a relative name gets the namespace prepended)."""
    if name.startswith('/'):
        return name
    return namespace.rstrip('/') + '/' + name


def is_latched(name: str) -> bool:
    """Whether topic ``name`` (relative, or absolute in any namespace) is latched."""
    return name.rsplit('/', 1)[-1] in LATCHED_NAMES


RELIABLE = reliable()
COMMAND = reliable(1)
LATCHED = latched()
CLOCK_QOS = reliable(1)
DIAGNOSTICS_QOS = reliable(10)
#: reference_node's ~/path: reliable, keep the last 1. A newer path replaces the one before
#: anyway, and a queue of large paths is memory held for nothing.
PATH_QOS = reliable(1)
#: /tf: tf2_ros's DynamicBroadcasterQoS (reliable, volatile, keep the last 100).
TF_QOS = reliable(100)
