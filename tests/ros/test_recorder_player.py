"""recorder_node and player_node as rosbag2's recorder and player behave: QoS adapted to
what publishers offer and recorded from the graph, topic selection by list, regex and
exclusion, split files, and replay with the recorded QoS, ``loop``, ``start_offset`` and
one ``/clock`` (real rclpy, real DDS on loopback, real MCAP files)."""

from __future__ import annotations

import time

import pytest
import rclpy
import yaml
from helpers import params, spin_for, spin_until
from nav_msgs.msg import Odometry
from rclpy.parameter import Parameter
from rclpy.qos import DurabilityPolicy, QoSProfile, ReliabilityPolicy
from rclpy.serialization import deserialize_message, serialize_message
from rosgraph_msgs.msg import Clock
from std_msgs.msg import String

from omni_msgs_util import bag
from omni_msgs_util import conversions as conv
from omni_msgs_util.bag_dir import RecordedBag
from omni_msgs_util.parameters import ParameterError
from omni_msgs_util.player_node import PlayerNode
from omni_msgs_util.recorder_node import RecorderNode

BEST_EFFORT = QoSProfile(depth=10, reliability=ReliabilityPolicy.BEST_EFFORT)
LATCHED = QoSProfile(depth=1, durability=DurabilityPolicy.TRANSIENT_LOCAL)
RELIABLE = QoSProfile(depth=100)


def channel_qos(path, topic: str) -> list[dict]:
    with RecordedBag(path) as b:
        return b.topics[topic].qos


def texts(path, topic: str) -> list[str]:
    with RecordedBag(path) as b:
        return [deserialize_message(m.data, String).data for m in b.messages([topic])]


class Talker:
    """Publishes numbered strings on a topic with a given QoS, on a timer."""

    def __init__(self, context, executor, topic: str, qos: QoSProfile, period: float = 0.02,
                 name: str = 'talker') -> None:
        self.node = rclpy.create_node(name, context=context)
        self.pub = self.node.create_publisher(String, topic, qos)
        self.sent: list[str] = []
        if period:
            self.node.create_timer(period, self.say)
        executor.add_node(self.node)

    def say(self, text: str | None = None) -> None:
        text = text if text is not None else f'{self.pub.topic_name} {len(self.sent)}'
        self.pub.publish(String(data=text))
        self.sent.append(text)


def record(ros_context, executor, **values) -> RecorderNode:
    rec = RecorderNode(context=ros_context, parameter_overrides=params(**values))
    executor.add_node(rec)
    return rec


def test_a_best_effort_publisher_is_recorded_with_the_qos_it_offers(ros_context, executor,
                                                                    tmp_path):
    out = tmp_path / 'be.mcap'
    talker = Talker(ros_context, executor, '/sensor', BEST_EFFORT)
    rec = record(ros_context, executor, output=str(out), topics=['/sensor'])
    assert spin_until(executor, lambda: rec.received['/sensor'] >= 20, 20.0)
    rec.close()
    got = texts(out, '/sensor')
    assert len(got) >= 20 and set(got) <= set(talker.sent)
    (qos,) = channel_qos(out, '/sensor')
    # what the graph reports of the publisher, as rosbag2 records it
    assert qos['reliability'] == 'best_effort' and qos['durability'] == 'volatile'
    assert qos['history'] == 'unknown' and qos['depth'] == 0
    assert rec._requests['/sensor'].reliability == ReliabilityPolicy.BEST_EFFORT


def test_a_latched_message_published_before_the_recorder_started_is_recorded(
        ros_context, executor, tmp_path):
    talker = Talker(ros_context, executor, '/map_info', LATCHED, period=0)
    talker.say('the map')
    spin_for(executor, 0.3)
    out = tmp_path / 'latched.mcap'
    rec = record(ros_context, executor, output=str(out), topics=['/map_info'])
    assert spin_until(executor, lambda: rec.received['/map_info'] >= 1, 20.0)
    rec.close()
    assert texts(out, '/map_info') == ['the map']
    (qos,) = channel_qos(out, '/map_info')
    assert qos['durability'] == 'transient_local' and qos['reliability'] == 'reliable'


def test_a_best_effort_publisher_of_a_subscribed_system_topic_gets_recorded(
        ros_context, executor, tmp_path):
    """The system's topics are subscribed reliable at start; a best-effort publisher that
    appears later cannot match that, so the recorder subscribes again (rosbag2 would only
    warn and record nothing)."""
    out = tmp_path / 'odom.mcap'
    rec = record(ros_context, executor, output=str(out), topics=['/odom'])
    assert rec._requests['/odom'].reliability == ReliabilityPolicy.RELIABLE
    spin_for(executor, 0.5)
    node = rclpy.create_node('odom_be', context=ros_context)
    pub = node.create_publisher(Odometry, '/odom', BEST_EFFORT)
    node.create_timer(0.02, lambda: pub.publish(conv.odometry(time.time_ns(), [0.0] * 6)))
    executor.add_node(node)
    assert spin_until(executor, lambda: rec.received['/odom'] >= 10, 20.0)
    rec.close()
    assert rec._requests['/odom'].reliability == ReliabilityPolicy.BEST_EFFORT
    assert channel_qos(out, '/odom')[0]['reliability'] == 'best_effort'


def test_by_default_the_recorder_also_takes_what_a_replay_needs(ros_context, executor,
                                                                 tmp_path):
    """/tf, /tf_static (latched, published before the recorder started), the namespaced
    robot_description (latched) and cmd_vel, with the types their publishers use
    (TwistStamped here): RViz or Foxglove then has the robot and its frames."""
    from geometry_msgs.msg import TransformStamped, TwistStamped
    from tf2_msgs.msg import TFMessage
    node = rclpy.create_node('replay_extras', namespace='robot1', context=ros_context)
    static = node.create_publisher(TFMessage, '/tf_static', LATCHED)
    description = node.create_publisher(String, 'robot_description', LATCHED)
    tf = node.create_publisher(TFMessage, '/tf', RELIABLE)
    cmd = node.create_publisher(TwistStamped, 'cmd_vel', RELIABLE)
    static.publish(TFMessage(transforms=[TransformStamped(child_frame_id='robot1/wheel')]))
    description.publish(String(data='<robot name="omni"/>'))
    node.create_timer(0.02, lambda: (tf.publish(TFMessage(transforms=[TransformStamped()])),
                                     cmd.publish(TwistStamped())))
    executor.add_node(node)
    spin_for(executor, 0.3)
    out = tmp_path / 'extras.mcap'
    rec = RecorderNode(context=ros_context, namespace='robot1',
                       parameter_overrides=params(output=str(out)))
    executor.add_node(rec)
    want = ['/tf', '/tf_static', '/robot1/robot_description', '/robot1/cmd_vel']
    assert spin_until(executor, lambda: all(rec.received.get(t, 0) >= 1 for t in want), 20.0)
    rec.close()
    with RecordedBag(out) as b:
        types = {t: b.topics[t].type for t in want}
    assert '/robot1/odom' in rec.wanted  # the system's topics stay the default too
    assert types == {'/tf': 'tf2_msgs/msg/TFMessage', '/tf_static': 'tf2_msgs/msg/TFMessage',
                     '/robot1/robot_description': 'std_msgs/msg/String',
                     '/robot1/cmd_vel': 'geometry_msgs/msg/TwistStamped'}
    assert texts(out, '/robot1/robot_description') == ['<robot name="omni"/>']
    assert channel_qos(out, '/tf_static')[0]['durability'] == 'transient_local'


def test_topics_by_regex_and_exclusion(ros_context, executor, tmp_path):
    names = ['/arm/joint', '/arm/gripper', '/arm/tool', '/arm/_hidden', '/base/scan']
    talkers = [Talker(ros_context, executor, n, RELIABLE, name=f't{k}')
               for k, n in enumerate(names)]
    spin_for(executor, 0.3)
    out = tmp_path / 'sel.mcap'
    rec = record(ros_context, executor, output=str(out), regex='/arm/.*',
                 exclude_regex='.*tool', exclude_topics=['/arm/gripper'])
    assert spin_until(executor, lambda: rec.received.get('/arm/joint', 0) >= 10, 20.0)
    spin_for(executor, 0.5)
    rec.close()
    with RecordedBag(out) as b:
        recorded = set(b.topics)
    # the regex's match, less the excluded, no hidden topic, and none of the system's
    assert recorded == {'/arm/joint'}, recorded
    assert len(talkers[0].sent) >= 10


def test_named_topics_are_recorded_together_with_regex_matches(ros_context, executor,
                                                               tmp_path):
    Talker(ros_context, executor, '/arm/joint', RELIABLE, name='ta')
    Talker(ros_context, executor, '/other', RELIABLE, name='tb')
    out = tmp_path / 'both.mcap'
    rec = record(ros_context, executor, output=str(out), topics=['/other'], regex='/arm/.*')
    assert spin_until(executor, lambda: rec.received['/other'] >= 5 and
                      rec.received.get('/arm/joint', 0) >= 5, 20.0)
    rec.close()
    with RecordedBag(out) as b:
        assert set(b.topics) == {'/other', '/arm/joint'}


@pytest.mark.parametrize('values, message', [
    (dict(regex='(unclosed'), 'not a regular expression'),
    (dict(max_bag_size=100000), 'set folder'),
    (dict(folder=True, max_bag_size=10), 'max_bag_size must be 0 or >= 1024'),
    (dict(topics=['/odom'], exclude_topics=['/odom']), 'leaves nothing to record'),
])
def test_bad_selection_and_split_parameters_are_clear_errors(ros_context, tmp_path, values,
                                                              message):
    with pytest.raises(ParameterError, match=message):
        RecorderNode(context=ros_context, parameter_overrides=params(
            output=str(tmp_path / 'x'), **values))


def test_the_recorder_splits_by_size_and_lists_every_file(ros_context, executor, tmp_path):
    out = tmp_path / 'split'
    talker = Talker(ros_context, executor, '/chatter', RELIABLE, period=0.002)
    rec = record(ros_context, executor, output=str(out), topics=['/chatter'], folder=True,
                 chunk_size=1024, max_bag_size=4096)
    assert spin_until(executor, lambda: rec.received['/chatter'] >= 400, 30.0)
    rec.close()
    meta = yaml.safe_load((out / 'metadata.yaml').read_text())['rosbag2_bagfile_information']
    files = meta['relative_file_paths']
    assert len(files) >= 3 and files == [f'split_{k}.mcap' for k in range(len(files))]
    # each earlier file reached the size; over it by the open chunk and the summary only
    assert all(4096 <= (out / f).stat().st_size <= 3 * 4096 for f in files[:-1])
    got = texts(out, '/chatter')
    assert len(got) == rec.received['/chatter'] == meta['message_count']
    # nothing lost or repeated at the splits: consecutive numbers
    numbers = [int(t.split()[-1]) for t in got]
    assert numbers == list(range(numbers[0], numbers[0] + len(numbers)))
    assert set(got) <= set(talker.sent)


def test_recover_names_the_file_of_a_split_bag(tmp_path):
    w = bag.BagWriter(tmp_path / 's', folder=True, chunk_size=1024, max_bag_size=2048)
    w.add_topic('/chatter', 'std_msgs/msg/String')
    for k in range(100):
        w.write('/chatter', serialize_message(String(data=str(k))), 10**9 + k)
    w.close()
    with pytest.raises(bag.BagError, match=f'recover one of them .*{w.files[-1].path.name}'):
        bag.recover(tmp_path / 's', tmp_path / 'out.mcap')
    assert bag.recover(w.files[-1].path, tmp_path / 'out.mcap').messages == w.files[-1].count


def test_the_writer_splits_by_duration(tmp_path):
    w = bag.BagWriter(tmp_path / 'd', folder=True, max_bag_duration=1.0)
    w.add_topic('/chatter', 'std_msgs/msg/String')
    for k in range(50):  # 5 s at 10 Hz
        w.write('/chatter', serialize_message(String(data=str(k))), 10**9 + k * 100_000_000)
    w.close()
    meta = yaml.safe_load((tmp_path / 'd' / 'metadata.yaml').read_text())[
        'rosbag2_bagfile_information']
    # rosbag2's rule: a new file with the first message more than 1 s after the file's first
    assert [f['message_count'] for f in meta['files']] == [11, 11, 11, 11, 6]
    assert all(f['duration']['nanoseconds'] <= 10**9 for f in meta['files'])


def make_bag(path, clock: bool = False):
    """Ten strings at 20 Hz on /chatter, one latched /map_info first, a best-effort
    /sensor; with ``clock`` a /clock the recorded nodes ran on, half a second ahead."""
    w = bag.BagWriter(path)
    w.add_topic('/chatter', 'std_msgs/msg/String')
    w.add_topic('/map_info', 'std_msgs/msg/String',
                [bag.qos_profile(durability='transient_local', depth=1)])
    w.add_topic('/sensor', 'std_msgs/msg/String', [bag.qos_profile(reliability='best_effort')])
    t0 = 1_700_000_000 * 10**9
    w.write('/map_info', serialize_message(String(data='the map')), t0)
    for k in range(10):
        t = t0 + 1 + k * 50_000_000
        w.write('/chatter', serialize_message(String(data=str(k))), t)
        w.write('/sensor', serialize_message(String(data=str(k))), t + 1)
    if clock:
        w.add_topic('/clock', 'rosgraph_msgs/msg/Clock')
        for k in range(10):
            t = t0 + 2 + k * 50_000_000
            w.write('/clock', serialize_message(conv.clock(t + 500_000_000)), t)
    w.close()
    return path, t0


def play(ros_context, executor, path, **values) -> PlayerNode:
    player = PlayerNode(context=ros_context, parameter_overrides=params(bag=str(path),
                                                                        **values))
    executor.add_node(player)
    return player


def listen(ros_context, executor, topic, qos, cls=String) -> list:
    got: list = []
    node = rclpy.create_node('listener' + topic.replace('/', '_'), context=ros_context)
    node.create_subscription(cls, topic, got.append, qos)
    executor.add_node(node)
    return got


def test_the_player_offers_the_recorded_qos(ros_context, executor, tmp_path):
    path, _ = make_bag(tmp_path / 'b.mcap')
    player = play(ros_context, executor, path, rate=4.0)
    assert player.offered['/map_info'].durability == DurabilityPolicy.TRANSIENT_LOCAL
    assert player.offered['/sensor'].reliability == ReliabilityPolicy.BEST_EFFORT
    assert player.offered['/chatter'].reliability == ReliabilityPolicy.RELIABLE
    assert spin_until(executor, lambda: player.done, 20.0)
    # a subscriber that comes after the latched message was played still gets it
    late = listen(ros_context, executor, '/map_info', LATCHED)
    assert spin_until(executor, lambda: late, 10.0)
    assert [m.data for m in late] == ['the map']
    # and a reliable subscriber does not match the best-effort topic, as with the original
    info = [i.qos_profile.reliability for i in player.get_publishers_info_by_topic('/sensor')]
    assert info == [ReliabilityPolicy.BEST_EFFORT]


def test_loop_plays_the_bag_again(ros_context, executor, tmp_path):
    path, _ = make_bag(tmp_path / 'b.mcap')
    got = listen(ros_context, executor, '/chatter', RELIABLE)
    spin_for(executor, 0.3)
    player = play(ros_context, executor, path, rate=4.0, loop=True, topics=['/chatter'])
    assert spin_until(executor, lambda: player.loops >= 2 and len(got) >= 25, 30.0)
    texts_ = [m.data for m in got]
    assert texts_[:25] == [str(k % 10) for k in range(25)]
    assert not player.done


def test_start_offset_skips_the_beginning(ros_context, executor, tmp_path):
    path, t0 = make_bag(tmp_path / 'b.mcap')
    got = listen(ros_context, executor, '/chatter', RELIABLE)
    spin_for(executor, 0.3)
    player = play(ros_context, executor, path, rate=4.0, start_offset=0.2,
                  topics=['/chatter'])
    assert player.messages[0].log_time_ns >= t0 + 200_000_000
    assert spin_until(executor, lambda: player.done, 20.0)
    spin_for(executor, 0.3)
    assert [m.data for m in got] == [str(k) for k in range(4, 10)]  # 0.2 s at 20 Hz: 4 gone
    with pytest.raises(ParameterError, match='past the bag'):
        PlayerNode(context=ros_context, parameter_overrides=params(bag=str(path),
                                                                    start_offset=60.0))


@pytest.mark.parametrize('publish_clock', [True, False])
def test_one_clock_whether_or_not_the_bag_holds_one(ros_context, executor, tmp_path,
                                                    publish_clock):
    path, t0 = make_bag(tmp_path / 'b.mcap', clock=True)
    recorded = {t0 + 2 + k * 50_000_000 + 500_000_000 for k in range(10)}
    got = listen(ros_context, executor, '/clock', QoSProfile(depth=1000), Clock)
    spin_for(executor, 0.3)
    player = play(ros_context, executor, path, publish_clock=publish_clock,
                  clock_rate_hz=50.0)
    assert spin_until(executor, lambda: player.done, 20.0)
    spin_for(executor, 0.3)
    stamps = {m.clock.sec * 10**9 + m.clock.nanosec for m in got}
    assert got
    if publish_clock:  # the replay's clock only: bag time, never the recorded /clock
        assert not stamps & recorded
        assert all(t0 <= s <= t0 + 500_000_000 for s in stamps)
    else:  # the bag's /clock, replayed as it was
        assert stamps == recorded


def test_the_player_plays_a_split_folder_in_order(ros_context, executor, tmp_path):
    w = bag.BagWriter(tmp_path / 's', folder=True, chunk_size=1024, max_bag_size=2048)
    w.add_topic('/chatter', 'std_msgs/msg/String')
    for k in range(200):
        w.write('/chatter', serialize_message(String(data=str(k))), 10**9 + k * 10_000_000)
    w.close()
    assert len(w.files) >= 3
    got = listen(ros_context, executor, '/chatter', RELIABLE)
    spin_for(executor, 0.3)
    player = play(ros_context, executor, tmp_path / 's', rate=2.0)
    assert spin_until(executor, lambda: player.done, 20.0)
    spin_for(executor, 0.3)
    assert [m.data for m in got] == [str(k) for k in range(200)]


def test_unused_parameter_type_is_refused(ros_context, tmp_path):
    path, _ = make_bag(tmp_path / 'b.mcap')
    with pytest.raises(ParameterError, match='start_offset'):
        PlayerNode(context=ros_context, parameter_overrides=[
            Parameter('bag', value=str(path)), Parameter('start_offset', value='soon')])
