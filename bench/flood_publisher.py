"""A flood of hostile messages on a node's inputs, from its own process (bench/flood.py and
the flood fault tests), seeded.

    python bench/flood_publisher.py [--target sim] [--mix full] [--seconds 60] [--seed 1]

Prints one JSON line when done: messages and serialized bytes sent per kind and per topic,
service calls made, wall time and rate.

The mix, per message (``--mix full``; ``small`` keeps only the small kinds, ``large`` only
the large ones, each renormalised):

* 63 % small hostile messages: NaN, +-inf, +-1e308, subnormals (5e-324, 1e-310), valid
  values, wrong lengths (0 to 20 values), hostile layouts (``--target sim``: wheel commands);
* 5 % large arrays: 1,000 or 100,000 floats (half each);
* 15 % large strings: ``layout.dim`` of 1 to 50 dimensions whose labels are 1 to 100,000
  characters (uniform; a wheel command of 1.3 MB on average), or the analogue for the
  target's types (frame ids and names of up to 100,000 characters);
* 15 % small hostile poses (``--target sim``: ``/initialpose`` with NaN, inf, 1e308,
  subnormals, a zero quaternion; a fifth of them valid);
* 2 % poses with 10,000-character frame ids;
* and every 500th message a call of the target's service (``~/reset`` of sim_node).

``--target reference`` and ``agent`` send the analogue on those nodes' inputs (`_targets`:
odometry with hostile values and names of up to 100,000 characters, paths of up to 100,000
poses, references of up to 10,000 points); ``--target recorder`` the sim mix with the large
messages a tenth as large, since the recorder writes what it takes to disk.

Messages are serialized once, into pools drawn from the seed (the large kinds 24 distinct
messages each, the small 2,000), then published as bytes in a seeded order: the rate is
that of one Python publisher that does nothing else (about 2,000 messages/s on 2 cores).
QoS: reliable, keep last ``--depth`` (1000: a deep history, whose writer keeps resending
what the node has not acknowledged, so the node's middleware holds many large samples in
flight; with 10, as the nodes' own, most large messages are overwritten before they are
sent).
"""

from __future__ import annotations

import argparse
import json
import math
import random
import sys
import time

import rclpy
from geometry_msgs.msg import PoseStamped, PoseWithCovarianceStamped, Transform, Twist
from nav_msgs.msg import Odometry, Path
from rclpy.qos import QoSProfile, ReliabilityPolicy
from rclpy.serialization import serialize_message
from std_msgs.msg import Float64MultiArray, MultiArrayDimension
from std_srvs.srv import Trigger
from trajectory_msgs.msg import MultiDOFJointTrajectory, MultiDOFJointTrajectoryPoint

HOSTILE = (math.nan, math.inf, -math.inf, 1e308, -1e308, 5e-324, -1e-310)
SMALL_POOL, LARGE_POOL = 2000, 24
RESET_EVERY = 500
# share of each kind in the full mix
SHARES = {'small': 0.63, 'floats': 0.05, 'strings': 0.15, 'pose': 0.15, 'pose_frame': 0.02}
LARGE = frozenset({'floats', 'strings', 'pose_frame'})


def _value(rng: random.Random) -> float:
    return rng.choice(HOSTILE) if rng.random() < 0.5 else rng.uniform(-30.0, 30.0)


def _values(rng: random.Random, n: int) -> list[float]:
    return [_value(rng) for _ in range(n)]


def _text(rng: random.Random, n: int) -> str:
    """``n`` characters (a random chunk of 64, repeated)."""
    chunk = ''.join(rng.choices('abcdefghijklmnopqrstuvwxyz_/', k=64))
    return (chunk * (n // 64 + 1))[:n]


def _small_length(rng: random.Random) -> int:
    return 3 if rng.random() < 0.6 else rng.choice([0, 1, 2, 4, 5, 6, 10, 20])


# --- wheel commands (std_msgs/Float64MultiArray) ---------------------------------------------

def cmd_small(rng: random.Random) -> Float64MultiArray:
    msg = Float64MultiArray(data=_values(rng, _small_length(rng)))
    if rng.random() < 0.1:  # a small hostile layout
        msg.layout.dim = [MultiArrayDimension(label='x', size=rng.choice([0, 2**32 - 1]),
                                              stride=rng.choice([0, 2**32 - 1]))]
        msg.layout.data_offset = rng.choice([0, 2**32 - 1])
    return msg


def cmd_floats(rng: random.Random, sizes: tuple[int, int] = (1000, 100_000)
               ) -> Float64MultiArray:
    return Float64MultiArray(data=_values(rng, rng.choice(sizes)))


def cmd_strings(rng: random.Random, longest: int = 100_000) -> Float64MultiArray:
    dims = [MultiArrayDimension(label=_text(rng, rng.randint(1, longest)),
                                size=rng.randint(0, 2**32 - 1), stride=rng.randint(0, 2**32 - 1))
            for _ in range(rng.randint(1, 50))]
    msg = Float64MultiArray(data=_values(rng, _small_length(rng)))
    msg.layout.dim = dims
    return msg


# --- poses (geometry_msgs/PoseWithCovarianceStamped) -----------------------------------------

def pose(rng: random.Random, frame_chars: int = 0) -> PoseWithCovarianceStamped:
    msg = PoseWithCovarianceStamped()
    msg.header.frame_id = _text(rng, frame_chars) if frame_chars else 'odom'
    p = msg.pose.pose
    if rng.random() < 0.2:  # valid
        p.position.x, p.position.y = rng.uniform(-2, 2), rng.uniform(-2, 2)
        yaw = rng.uniform(-math.pi, math.pi)
        p.orientation.z, p.orientation.w = math.sin(yaw / 2), math.cos(yaw / 2)
    else:
        p.position.x, p.position.y, p.position.z = _values(rng, 3)
        if rng.random() < 0.3:
            p.orientation.w = 0.0  # a zero quaternion
        else:
            p.orientation.x, p.orientation.y, p.orientation.z, p.orientation.w = _values(rng, 4)
        msg.pose.covariance = _values(rng, 36)
    return msg


# --- odometry, paths, references (reference_node, agent_node, recorder_node) ----------------

def odom(rng: random.Random, frame_chars: int = 0) -> Odometry:
    msg = Odometry()
    msg.header.frame_id = _text(rng, frame_chars) if frame_chars else 'odom'
    msg.child_frame_id = _text(rng, frame_chars) if frame_chars else 'base_link'
    msg.header.stamp.sec = rng.choice([0, 1, 2**31 - 1, int(time.time())])
    p, t = msg.pose.pose, msg.twist.twist
    p.position.x, p.position.y, p.orientation.z, p.orientation.w = _values(rng, 4)
    t.linear.x, t.linear.y, t.angular.z = _values(rng, 3)
    msg.pose.covariance = _values(rng, 36)
    return msg


def path(rng: random.Random, poses: int, frame_chars: int = 0) -> Path:
    msg = Path()
    msg.header.frame_id = _text(rng, frame_chars) if frame_chars else 'odom'
    one = PoseStamped()
    one.header.frame_id = 'odom'
    one.pose.position.x, one.pose.position.y = _values(rng, 2)
    msg.poses = [one] * poses
    return msg


def reference(rng: random.Random, points: int, name_chars: int = 0) -> MultiDOFJointTrajectory:
    msg = MultiDOFJointTrajectory()
    msg.header.frame_id = 'odom'
    msg.joint_names = [_text(rng, name_chars) if name_chars else 'base_link']
    tf = Transform()
    tf.translation.x, tf.translation.y, tf.rotation.w = _values(rng, 3)
    point = MultiDOFJointTrajectoryPoint(transforms=[tf], velocities=[Twist()],
                                         accelerations=[Twist()])
    msg.points = [point] * points
    return msg


# --- targets: topic, type and message maker of each kind; the service called -----------------

def _targets() -> dict[str, dict]:
    big = lambda r: r.randint(1, 100_000)  # noqa: E731
    return {
        'sim': {
            'kinds': {
                'small': ('wheel_cmd', Float64MultiArray, cmd_small),
                'floats': ('wheel_cmd', Float64MultiArray, cmd_floats),
                'strings': ('wheel_cmd', Float64MultiArray, cmd_strings),
                'pose': ('initialpose', PoseWithCovarianceStamped, pose),
                'pose_frame': ('initialpose', PoseWithCovarianceStamped,
                               lambda r: pose(r, 10_000)),
            },
            'service': '/sim_node/reset'},
        'reference': {
            'kinds': {
                'small': ('odom', Odometry, odom),
                'floats': ('/reference_node/path', Path,
                           lambda r: path(r, r.choice([1000, 100_000]))),
                'strings': ('odom', Odometry, lambda r: odom(r, big(r))),
                'pose': ('/reference_node/path', Path, lambda r: path(r, r.randint(0, 20))),
                'pose_frame': ('/reference_node/path', Path, lambda r: path(r, 3, 10_000)),
            },
            'service': '/reference_node/restart'},
        'agent': {
            'kinds': {
                'small': ('odom', Odometry, odom),
                'floats': ('reference', MultiDOFJointTrajectory,
                           lambda r: reference(r, r.choice([100, 10_000]))),
                'strings': ('odom', Odometry, lambda r: odom(r, big(r))),
                'pose': ('reference', MultiDOFJointTrajectory, lambda r: reference(r, 1)),
                'pose_frame': ('reference', MultiDOFJointTrajectory,
                               lambda r: reference(r, 1, 10_000)),
            },
            'service': None},
        'recorder': {  # the sim kinds with large messages a tenth as large: every message
            # the recorder takes goes to disk (a 60 s flood writes about 2 GB)
            'kinds': {
                'small': ('wheel_cmd', Float64MultiArray, cmd_small),
                'floats': ('wheel_cmd', Float64MultiArray,
                           lambda r: cmd_floats(r, (1000, 10_000))),
                'strings': ('wheel_cmd', Float64MultiArray, lambda r: cmd_strings(r, 10_000)),
                'pose': ('initialpose', PoseWithCovarianceStamped, pose),
                'pose_frame': ('initialpose', PoseWithCovarianceStamped,
                               lambda r: pose(r, 10_000)),
            },
            'service': None},
    }


TARGETS = tuple(_targets())


def build_pools(target: str, mix: str, seed: int) -> tuple[dict, dict]:
    """The serialized messages of each kind (drawn from ``seed``) and each kind's share."""
    kinds = _targets()[target]['kinds']
    shares = {k: s for k, s in SHARES.items()
              if mix == 'full' or (mix == 'large') == (k in LARGE)}
    total = sum(shares.values())
    rng = random.Random(seed)
    pools = {k: [serialize_message(kinds[k][2](rng))
                 for _ in range(LARGE_POOL if k in LARGE else SMALL_POOL)] for k in shares}
    return pools, {k: s / total for k, s in shares.items()}


def main(argv: list[str] | None = None) -> None:
    ap = argparse.ArgumentParser(description=__doc__.split('\n')[0])
    ap.add_argument('--target', choices=TARGETS, default='sim')
    ap.add_argument('--mix', choices=('full', 'small', 'large'), default='full')
    ap.add_argument('--seconds', type=float, default=60.0)
    ap.add_argument('--seed', type=int, default=1)
    ap.add_argument('--depth', type=int, default=1000, help='publisher history depth')
    ap.add_argument('--wait', type=float, default=20.0,
                    help='s to wait for the subscribers before flooding anyway')
    args = ap.parse_args(argv)
    target = _targets()[args.target]
    pools, shares = build_pools(args.target, args.mix, args.seed)
    rclpy.init()
    node = rclpy.create_node('flood')
    qos = QoSProfile(depth=args.depth, reliability=ReliabilityPolicy.RELIABLE)
    pubs = {}
    for kind in shares:
        topic, msg_type, _ = target['kinds'][kind]
        if topic not in pubs:
            pubs[topic] = node.create_publisher(msg_type, topic, qos)
    client = node.create_client(Trigger, target['service']) if target['service'] else None
    end = time.monotonic() + args.wait
    while any(p.get_subscription_count() == 0 for p in pubs.values()) \
            and time.monotonic() < end:
        time.sleep(0.05)
    matched = {t: p.get_subscription_count() for t, p in pubs.items()}
    order = random.Random(args.seed + 1)
    names, weights = list(shares), [shares[k] for k in shares]
    topic_of = {k: target['kinds'][k][0] for k in names}
    sent = dict.fromkeys(names, 0)
    sent_bytes = dict.fromkeys(names, 0)
    futures = []
    t0 = time.monotonic()
    stop = t0 + args.seconds
    i = 0
    while time.monotonic() < stop:
        for kind in order.choices(names, weights, k=RESET_EVERY):
            data = order.choice(pools[kind])
            pubs[topic_of[kind]].publish(data)
            sent[kind] += 1
            sent_bytes[kind] += len(data)
            i += 1
            if time.monotonic() >= stop:
                break
        else:
            if client is not None:  # no waiting: a reply may never come
                futures.append(client.call_async(Trigger.Request()))
        rclpy.spin_once(node, timeout_sec=0.0)  # take service replies
    wall = time.monotonic() - t0
    per_topic: dict[str, dict[str, int]] = {}
    for kind in names:
        entry = per_topic.setdefault(topic_of[kind], {'messages': 0, 'bytes': 0})
        entry['messages'] += sent[kind]
        entry['bytes'] += sent_bytes[kind]
    end = time.monotonic() + 1.0  # let reliable delivery finish before the writer goes
    while time.monotonic() < end:
        rclpy.spin_once(node, timeout_sec=0.05)
    print(json.dumps({
        'target': args.target, 'mix': args.mix, 'seed': args.seed, 'matched': matched,
        'sent': sent, 'bytes': sent_bytes, 'per_topic': per_topic,
        'total': i, 'total_bytes': sum(sent_bytes.values()),
        'service': target['service'], 'service_calls': len(futures),
        'service_replies': sum(f.done() for f in futures),
        'wall_s': wall, 'messages_per_s': i / wall, 'mb_per_s': sum(sent_bytes.values()) / wall
        / 1e6,
        'mean_bytes': {k: sent_bytes[k] / sent[k] if sent[k] else 0 for k in names},
    }), flush=True)
    node.destroy_node()
    rclpy.try_shutdown()


if __name__ == '__main__':
    main(sys.argv[1:])
