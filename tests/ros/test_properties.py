"""Property-based tests (hypothesis) of the code that takes outside input.

* message conversions round-trip, and the pre-serialized writers give the bytes of
  ``serialize_message`` for any finite values, stamps and frame names;
* `CommandFilter` against its rules (``omni_sim.command``, the simulator README's "Bad
  input") for any values: NaN, infinities, huge, subnormal, any length;
* trajectories, path following and settings (`make_trajectory`, `Heading`,
  `PathFollower`, `TaskConfig`, `ReferenceDistribution`, `DomainRandomization`,
  `TrainSettings`) for any JSON-like values: a valid object, or the documented error
  (ValueError, with a message), never another exception;
* bags: any sequence of messages written and read back, in log-time order.

Every test is deterministic (``derandomize``, no example database) and bounded in
examples, so the file runs in well under a minute.
"""

from __future__ import annotations

import json
import math
import tempfile
from collections import Counter
from dataclasses import MISSING, fields
from pathlib import Path

import numpy as np
import pytest
from geometry_msgs.msg import Twist, Vector3
from hypothesis import HealthCheck, assume, event, example, given, settings
from hypothesis import strategies as st
from nav_msgs.msg import Odometry
from rclpy.serialization import deserialize_message, serialize_message
from rosgraph_msgs.msg import Clock
from sensor_msgs.msg import JointState
from std_msgs.msg import Float64MultiArray, String

from omni_ddpg_agent.training.settings import TrainSettings
from omni_msgs_util import bag
from omni_msgs_util import conversions as conv
from omni_msgs_util.bag_dir import RecordedBag
from omni_sim.command import REJECT_REASONS, CommandFilter
from omni_sim.distribution import DomainRandomization, ReferenceDistribution
from omni_sim.paths import PATH_REJECTIONS, PathFollower, PathRejected, Waypoints
from omni_sim.references import kinds, make_trajectory
from omni_sim.tracking import TaskConfig
from omni_sim.trajectories import KINDS, Heading, PlanarTrajectory


@pytest.fixture(scope='module', autouse=True)
def ieee_subnormals():
    """Subnormal floats as IEEE 754 has them: a training run earlier in the same process
    (omni-train's ``flush_denormals``, on by default) sets flush-to-zero for the whole
    process, and hypothesis's float strategies refuse to run without subnormals."""
    import torch
    torch.set_flush_denormal(False)


def bounded(n: int) -> settings:
    """``n`` examples, the same ones every run, nothing stored between runs."""
    return settings(max_examples=n, deadline=None, derandomize=True, database=None,
                    suppress_health_check=[HealthCheck.too_slow,
                                           HealthCheck.filter_too_much])


# --- strategies --------------------------------------------------------------------------------

NS = conv.NS
#: stamps a builtin_interfaces/Time holds (int32 seconds, uint32 nanoseconds).
stamps = st.integers(-(2**31) * NS, 2**31 * NS - 1)
finite = st.floats(allow_nan=False, allow_infinity=False)
#: text as ROS strings carry it (a C string: no NUL).
ros_text = st.text(st.characters(blacklist_characters='\x00', blacklist_categories=('Cs',)),
                   max_size=12)
huge_ints = st.sampled_from([2**63, -(2**63) - 1, 10**400, -(10**400)])
scalars = (st.none() | st.booleans() | st.integers() | huge_ints | st.floats()
           | st.text(max_size=6))
#: mapping keys as YAML gives them (not only strings).
keys = st.text(max_size=6) | st.integers(-3, 3) | st.booleans() | st.none()
#: any value a JSON or YAML file can hold (and Python's big integers, NaN and infinities).
json_like = st.recursive(scalars, lambda inner: st.lists(inner, max_size=3)
                         | st.dictionaries(keys, inner, max_size=3), max_leaves=6)
hostile_numbers = st.floats() | st.integers() | huge_ints | st.sampled_from(
    [0, -0.0, 5e-324, -5e-324, 1e-300, 1e300, -1e300, 1.7976931348623157e308])


def near(default: object) -> st.SearchStrategy:
    """A value of the kind of ``default``, mostly plausible, sometimes hostile."""
    if isinstance(default, bool):
        plausible = st.booleans()
    elif isinstance(default, int):
        plausible = st.integers(1, 12) | st.integers(-2, 40)
    elif isinstance(default, float):
        plausible = st.floats(0.05, 5.0) | st.floats(0.05, 5.0) | st.floats(-3.0, 30.0)
    elif isinstance(default, tuple | list) and len(default) == 2:
        plausible = st.tuples(st.floats(-3.0, 3.0), st.floats(-3.0, 3.0)) | st.lists(
            st.floats(-3.0, 3.0), min_size=2, max_size=2)
    elif isinstance(default, Heading):
        plausible = (st.sampled_from(['constant', 'tangent', 'rate']) | st.floats(-4.0, 4.0)
                     | st.fixed_dictionaries({}, optional={
                         'mode': st.sampled_from(['constant', 'tangent', 'rate']),
                         'value': st.floats(-4.0, 4.0), 'rate': st.floats(-1.0, 1.0),
                         'amplitude': st.floats(0.0, 1.0), 'period': st.floats(0.0, 20.0)}))
    elif isinstance(default, str):
        plausible = st.just(default) | st.text(max_size=6)
    else:
        plausible = json_like
    return st.one_of(plausible, plausible, plausible, plausible, json_like, hostile_numbers)


def field_defaults(cls: type) -> dict[str, object]:
    out = {}
    for f in fields(cls):
        out[f.name] = f.default if f.default is not MISSING else f.default_factory()
    return out


def hostile_params(cls: type, max_size: int = 4, extra: tuple[str, ...] = ('wobble',)):
    """Some of the fields of dataclass ``cls`` (and sometimes an unknown name), each
    `near` its default."""
    defaults = field_defaults(cls)

    @st.composite
    def build(draw):
        names = draw(st.lists(st.sampled_from(sorted(defaults)), unique=True,
                              max_size=max_size))
        if extra and rarely(draw):
            names.append(draw(st.sampled_from(extra)))
        return {n: draw(near(defaults.get(n, 0.0))) for n in names}
    return build()


def rarely(draw) -> bool:
    """True about one time in ten."""
    return draw(st.integers(0, 9)) == 9


def assert_documented(err: BaseException) -> None:
    """The documented error: a ValueError with a message."""
    assert isinstance(err, ValueError), f'{type(err).__name__} leaked: {err!r}'
    assert str(err), 'a ValueError without a message'
    event('refused')  # (pytest --hypothesis-show-statistics: how many were valid)


# --- message conversions -----------------------------------------------------------------------

def same_angle(a: float, b: float) -> bool:
    return math.isclose(math.sin(a), math.sin(b), abs_tol=1e-9) and \
        math.isclose(math.cos(a), math.cos(b), abs_tol=1e-9)


@bounded(200)
@given(stamps)
def test_time_and_duration_round_trip(ns):
    assert conv.time_to_ns(conv.ns_to_time(ns)) == ns
    assert conv.time_to_ns(conv.ns_to_duration(ns)) == ns
    t = conv.ns_to_time(0)
    conv.set_stamp(t, ns)
    assert conv.time_to_ns(t) == ns and 0 <= t.nanosec < NS
    assert conv.time_to_ns(conv.clock(ns).clock) == ns


@bounded(200)
@given(finite)
def test_yaw_quaternion_round_trip(yaw):
    q = conv.yaw_to_quaternion(yaw)
    assert math.isclose(q.z * q.z + q.w * q.w, 1.0, rel_tol=1e-12)
    back = conv.quaternion_to_yaw(q)
    assert -math.pi <= back <= math.pi and same_angle(back, yaw)


@bounded(100)
@given(stamps, st.lists(finite, min_size=6, max_size=6), ros_text, ros_text,
       st.none() | st.lists(finite, min_size=6, max_size=6))
def test_odometry_round_trip(ns, state, frame, child, cov):
    msg = conv.odometry(ns, state, frame, child, cov, cov)
    stamp, back = conv.odometry_state(deserialize_message(serialize_message(msg), Odometry))
    assert stamp == ns
    assert back[[0, 1, 3, 4, 5]].tolist() == [state[i] for i in (0, 1, 3, 4, 5)]
    assert same_angle(back[2], state[2])
    assert msg.header.frame_id == frame and msg.child_frame_id == child


@bounded(100)
@given(stamps, st.integers(0, 5).flatmap(lambda n: st.tuples(
    st.lists(ros_text, min_size=n, max_size=n), *[st.lists(st.floats(), min_size=n,
                                                           max_size=n)] * 3)))
def test_joint_state_round_trip(ns, arrays):
    names, p, v, e = arrays
    msg = deserialize_message(serialize_message(conv.joint_state(ns, names, p, v, e)),
                              JointState)
    stamp, n2, p2, v2, e2 = conv.joint_state_arrays(msg)
    assert stamp == ns and n2 == names
    for a, b in ((p, p2), (v, v2), (e, e2)):
        np.testing.assert_array_equal(np.asarray(a, dtype=float).reshape(-1), b)


@bounded(100)
@given(st.lists(st.floats(), max_size=8))
def test_wheel_command_round_trip(speeds):
    msg = deserialize_message(serialize_message(conv.wheel_command(speeds)), Float64MultiArray)
    back = conv.wheel_command_array(msg)
    assert back.dtype == np.float64
    np.testing.assert_array_equal(back, np.asarray(speeds, dtype=float).reshape(-1))
    assert msg.layout.dim[0].size == len(speeds)


@bounded(100)
@given(stamps, st.integers(0, 2**31 * NS - 1), *[st.lists(finite, min_size=3, max_size=3)] * 3,
       ros_text)
def test_reference_round_trip(ns, since, pose, vel, acc, frame):
    msg = conv.reference(ns, since, pose, vel, acc, frame_id=frame)
    ref = conv.reference_arrays(deserialize_message(serialize_message(msg), type(msg)))
    assert ref.stamp_ns == ns and ref.time_from_start_ns == since
    assert ref.pose[:2].tolist() == pose[:2] and same_angle(ref.pose[2], pose[2])
    assert ref.velocity.tolist() == vel and ref.acceleration.tolist() == acc


@bounded(60)
@given(stamps, st.lists(st.tuples(finite, finite, finite), max_size=6))
def test_path_round_trip(ns, poses):
    msg = deserialize_message(serialize_message(conv.path(ns, np.array(poses).reshape(-1, 3))),
                              type(conv.path(0, np.zeros((0, 3)))))
    back = conv.path_poses(msg)
    assert back.shape == (len(poses), 3)
    for (x, y, phi), (bx, by, bphi) in zip(poses, back):
        assert (bx, by) == (x, y) and same_angle(bphi, phi)
    assert conv.time_to_ns(msg.header.stamp) == ns


def assert_same_serialization(fast: bytes, msg: object) -> None:
    """``fast`` decodes to ``msg`` and has the length of ``serialize_message(msg)`` (the
    bytes may differ only in CDR padding, which Fast CDR leaves unset)."""
    slow = bytes(serialize_message(msg))
    assert len(fast) == len(slow)
    assert deserialize_message(fast, type(msg)) == deserialize_message(slow, type(msg)) == msg


@bounded(80)
@given(ros_text, ros_text, st.none() | st.lists(finite, min_size=6, max_size=6),
       st.lists(st.tuples(stamps, st.lists(finite, min_size=6, max_size=6)), min_size=1,
                max_size=4))
@example('ZZ', 'ZZ', None, [(0, [0.0] * 6)])  # names holding the search's marker bytes
@example('odom', 'base_link', None, [(5, [0.0] * 6)])
def test_serialized_odometry_equals_rclpy_serialization(frame, child, cov, samples):
    writer = conv.OdometryWriter(frame, child, cov, cov)
    for ns, state in samples:
        fast = writer.serialized(ns, state)
        assert_same_serialization(fast, writer(ns, state))


@bounded(80)
@given(st.integers(0, 4).flatmap(lambda n: st.tuples(
    st.lists(ros_text, min_size=n, max_size=n),
    st.lists(st.tuples(stamps, *[st.lists(finite, min_size=n, max_size=n)] * 3), min_size=1,
             max_size=3))))
@example((['ZZ', 'wheel'], [(0, [0.0, 1.0], [2.0, 3.0], [4.0, 5.0])]))
def test_serialized_joint_state_equals_rclpy_serialization(case):
    names, samples = case
    writer = conv.JointStateWriter(names)
    for ns, p, v, e in samples:
        assert_same_serialization(writer.serialized(ns, p, v, e), writer(ns, p, v, e))


@bounded(60)
@given(st.lists(stamps, min_size=1, max_size=5))
def test_serialized_clock_equals_rclpy_serialization(times):
    writer = conv.ClockWriter()
    for ns in times:
        fast = writer.serialized(ns)
        assert_same_serialization(fast, conv.clock(ns))
        assert conv.time_to_ns(deserialize_message(fast, Clock).clock) == ns


@bounded(40)
@given(st.integers(0, 4).flatmap(lambda n: st.tuples(
    st.just(n), st.lists(finite, max_size=6).filter(lambda p: len(p) != n))))
def test_serialized_joint_state_refuses_the_wrong_number_of_values(case):
    n, wrong = case
    writer = conv.JointStateWriter([f'j{i}' for i in range(n)])
    with pytest.raises(ValueError, match='values'):
        writer.serialized(0, wrong, [0.0] * n, [0.0] * n)


# --- CommandFilter -----------------------------------------------------------------------------

command_values = st.floats() | st.sampled_from([5e-324, -5e-324, 2.2e-308, 1e308, -1e308,
                                                -0.0])


@bounded(300)
@given(st.floats(0.0, 1e300) | st.sampled_from([0.0, 5e-324, 40.0]), st.integers(1, 4),
       st.lists(st.lists(command_values, max_size=6) | st.lists(command_values, min_size=3,
                                                               max_size=3), max_size=8),
       st.booleans())
def test_command_filter_follows_its_rules(bound, size, commands, as_array):
    """A command without exactly ``size`` values is rejected as wrong_length (that rule
    first); one with a NaN or an infinity as non_finite; any other is accepted, each value
    clipped to [-bound, bound] (a value within it unchanged, bit for bit), and counted as
    clipped when one was past it. The counts add up."""
    f = CommandFilter(bound, size)
    expected = Counter()
    for values in commands:
        given_values = np.array(values, dtype=np.float64) if as_array else list(values)
        out, reason = f.check(given_values)
        if len(values) != size:
            assert (out, reason) == (None, 'wrong_length')
        elif not all(math.isfinite(v) for v in values):
            assert (out, reason) == (None, 'non_finite')
        else:
            assert reason is None and len(out) == size
            assert all(type(v) is float for v in out)
            for v, o in zip(values, out):
                assert -bound <= o <= bound
                if -bound <= v <= bound:
                    assert np.float64(o).tobytes() == np.float64(v).tobytes()
                else:
                    assert o == math.copysign(bound, v)
            expected['accepted'] += 1
            reason = 'clipped' if any(abs(v) > bound for v in values) else None
        if reason:
            expected[reason] += 1
    counts = f.counts()
    assert counts['accepted'] == expected['accepted']
    assert counts['clipped'] == expected['clipped']
    for r in REJECT_REASONS:
        assert counts[f'rejected_{r}'] == expected[r] == f.rejected[r]
    assert counts['rejected'] == f.rejected_total == sum(expected[r] for r in REJECT_REASONS)
    assert counts['accepted'] + counts['rejected'] == len(commands)


# --- trajectories ------------------------------------------------------------------------------

def check_trajectory(traj: PlanarTrajectory) -> None:
    """A valid trajectory: a finite duration, finite samples of the right shape (before
    the start, along one pass and after it), parameters that build it again."""
    assert isinstance(traj, PlanarTrajectory)
    event('valid')
    d = traj.duration
    assert math.isfinite(d) and d >= 0.0
    t = np.array([-1.0, 0.0, 0.37 * d, d, d + 1.0])
    s = traj.sample(t)
    for a in s:
        assert a.shape == (5, 3) and a.dtype == np.float64
        assert np.isfinite(a).all(), (traj, s)
    one = traj.sample(0.5 * d)
    assert all(a.shape == (3,) for a in one)
    assert traj.path(4).shape == (4, 3)
    if traj.kind != 'random':  # (cheap: every kind but random rebuilds in microseconds)
        assert make_trajectory(traj.kind, **traj.params()) == traj


#: the kinds but 'random', whose construction integrates its path (see below).
CHEAP_KINDS = tuple(k for k in kinds() if k != 'random')


@st.composite
def trajectory_cases(draw):
    kind = draw(json_like if rarely(draw) else st.sampled_from(CHEAP_KINDS))
    cls = KINDS.get(kind) if isinstance(kind, str) else None
    params = draw(hostile_params(cls) if cls else st.dictionaries(st.text(max_size=6),
                                                                   json_like, max_size=2))
    if cls is not None and 'points' in {f.name for f in fields(cls)} and draw(st.booleans()):
        params['points'] = draw(st.lists(st.tuples(st.floats(-3, 3), st.floats(-3, 3))
                                         | json_like, min_size=0, max_size=5) | json_like)
    return kind, params


@bounded(600)
@given(trajectory_cases())
@example(('circle', {'radius': 10**400}))
@example(('polygon', {'sides': 10**400}))
@example(('point', {'duration': 1e150}))
@example(('square', {'speed': 1e-300, 'side': 1e300}))
@example(('waypoints', {'points': [(0.0, 0.0), (1e308, 1e308), (-1e308, 0.0)]}))
@example((['circle'], {}))
def test_any_trajectory_parameters_give_a_trajectory_or_a_value_error(case):
    kind, params = case
    try:
        traj = make_trajectory(kind, **params)
    except Exception as err:  # noqa: BLE001 (the property: which exception)
        assert_documented(err)
        return
    check_trajectory(traj)


@bounded(60)
@given(hostile_params(KINDS['random'], max_size=3, extra=()),
       st.floats(0.5, 4.0), st.floats(0.05, 1.0))
@example({'extent': 1e200}, 2.0, 0.5)
@example({'extent': 1e-200}, 2.0, 0.5)
@example({'min_radius': 1e-320}, 2.0, 0.5)
@example({'seed': 10**400, 'max_speed': 1e300}, 2.0, 0.5)
def test_random_kind_parameters_give_a_trajectory_or_a_value_error(params, duration, ramp):
    """As above for 'random', with a short duration (its construction integrates the path
    and tries up to 200 draws: seconds at hostile ranges of the default 20 s)."""
    params = {**params, 'duration': duration, 'ramp': min(ramp, 0.45 * duration)}
    try:
        traj = make_trajectory('random', **params)
    except Exception as err:  # noqa: BLE001
        assert_documented(err)
        return
    check_trajectory(traj)


@bounded(150)
@given(near(Heading()) | json_like)
def test_any_heading_spec_gives_a_heading_or_a_value_error(spec):
    try:
        h = Heading.of(spec)
    except Exception as err:  # noqa: BLE001
        assert_documented(err)
        return
    assert Heading.of(h.as_dict()) == h
    check_trajectory(make_trajectory('circle', heading=h))


@st.composite
def coordinates(draw):
    """Mostly within 2 m, sometimes anything (NaN, infinities, 1e300, subnormal)."""
    if rarely(draw):
        return draw(st.floats() | st.sampled_from([1e300, -1e300, 5e-324]))
    return draw(st.floats(-2.0, 2.0))


poses3 = st.tuples(coordinates(), coordinates(), coordinates())


@st.composite
def mostly(draw, common, other):
    return draw(other if rarely(draw) else common)


@bounded(300)
@given(st.lists(poses3, max_size=6), mostly(poses3, st.none()),
       mostly(st.just('odom'), st.sampled_from(['map', ''])), st.floats(0.0, 0.2))
@example([(1e300, 0.0, 0.0), (-1e300, 1e300, 0.0)], (0.0, 0.0, 0.0), 'odom', 0.01)
@example([(1.0, 0.0, 0.0)], (math.nan, 0.0, 0.0), 'odom', 0.01)
@example([(0.0, 0.0, 0.0), (1e-7, 0.0, 0.0), (1.0, 0.0, 0.0)], (0.0, 0.0, 0.0), 'odom', 0.0)
def test_path_follower_plans_or_rejects_with_a_reason(poses, robot, frame, merge):
    """Whatever path and odometry arrive, the follower gives a reference that starts at
    the robot, or a `PathRejected` with one of its reasons, counted (the node survives)."""
    follower = PathFollower(merge_distance=merge)
    try:
        traj = follower.plan(np.array(poses, dtype=float).reshape(-1, 3), frame, ('odom',),
                             None if robot is None else np.array(robot))
    except PathRejected as err:
        event(err.reason)
        assert err.reason in PATH_REJECTIONS and follower.rejected[err.reason] == 1
        assert follower.accepted == 0
        return
    except Exception as err:  # noqa: BLE001
        raise AssertionError(f'{type(err).__name__} leaked: {err!r}') from err
    assert isinstance(traj, Waypoints) and follower.accepted == 1
    assert sum(follower.rejected.values()) == 0
    assert traj.points[0] == (robot[0], robot[1])
    check_trajectory(traj)


# --- settings ----------------------------------------------------------------------------------

@st.composite
def task_cases(draw):
    kw = draw(hostile_params(TaskConfig, max_size=4, extra=('reward_weights_', 'extra')))
    kw.pop('reward_weights', None)  # an object, not configuration
    kw.pop('reward_weights_', None)
    kw.pop('extra', None)
    if 'task' in kw or draw(st.booleans()):
        kw['task'] = draw(json_like if rarely(draw) else st.sampled_from(kinds()))
    task = kw.get('task', 'circle')
    resample = kw.get('resample') is True and task == 'random'
    if resample:
        kw['trajectory'] = draw(hostile_params(ReferenceDistribution, max_size=3))
    elif isinstance(task, str) and task in CHEAP_KINDS and draw(st.booleans()):
        kw['trajectory'] = draw(hostile_params(KINDS[task], max_size=3))
    elif 'trajectory' in kw and not isinstance(kw['trajectory'], dict):
        pass  # hostile: not a mapping
    else:
        kw.pop('trajectory', None)
    # a 'random' reference of its own integrates its path: only its defaults (20 ms)
    assume(not (task == 'random' and not resample and kw.get('trajectory')))
    if 'randomize' in kw and draw(st.booleans()):
        kw['randomize'] = draw(hostile_params(DomainRandomization, max_size=3))
    return kw


@bounded(300)
@given(task_cases())
@example({'episode_length': 'long'})
@example({'bound': None})
@example({'init_pose_noise': 10**400})
@example({'task': 'point', 'point_goal': 3.0})
@example({'task': 'circle', 'circle_omega': 1e-300})
@example({'task': 'square', 'trajectory': {'speed': 1e-6}})  # a lap of 1e7 s
@example({'task': 'figure8', 'trajectory': {1: 2}})
@example({'task': 'circle', 'circle_radius': 10**400})
def test_any_task_config_gives_a_task_or_a_value_error(kw):
    try:
        task = TaskConfig(**kw)
    except Exception as err:  # noqa: BLE001
        assert_documented(err)
        return
    event('valid task')
    assert math.isfinite(task.length_s) and task.length_s > 0.0
    if task.resample:
        assert isinstance(task.reference_distribution(), ReferenceDistribution)
    else:
        check_trajectory(task.make_trajectory())


@bounded(200)
@given(hostile_params(ReferenceDistribution, max_size=4))
@example({'duration': 10**400})
@example({'duration': 1e6})
@example({'speed_limits': 3})
@example({'speed_limits': [1, 10**400]})
def test_any_reference_distribution_or_a_value_error(params):
    try:
        dist = ReferenceDistribution.of(params)
    except Exception as err:  # noqa: BLE001
        assert_documented(err)
        return
    event('valid')
    assert ReferenceDistribution.of(dist.as_dict()) == dist
    lo, hi = dist.speed_limits
    assert 0.0 < lo <= hi and math.isfinite(hi) and 4.0 < dist.duration <= 600.0


@bounded(120)
@given(hostile_params(DomainRandomization, max_size=3) | json_like)
def test_any_domain_randomization_spec_or_a_value_error(spec):
    try:
        dr = DomainRandomization.of(spec)
    except Exception as err:  # noqa: BLE001
        assert_documented(err)
        return
    event('valid')
    if dr is not None:
        assert 0.0 <= dr.params < 1.0 and 0.0 <= dr.latency_prob <= 1.0
        assert math.isfinite(dr.odom_noise) and dr.odom_noise >= 0.0
        assert DomainRandomization.of(dict(vars(dr))) == dr


@bounded(12)
@given(st.integers(0, 2**70) | json_like)
def test_reference_distribution_draws_for_any_seed_or_a_value_error(seed):
    try:
        traj = ReferenceDistribution().draw(seed)
    except Exception as err:  # noqa: BLE001
        assert_documented(err)
        return
    check_trajectory(traj)


TRAIN_TYPES = {'bool': bool, 'int': int, 'float': float, 'str': str}


@st.composite
def train_settings_cases(draw):
    kw = draw(hostile_params(TrainSettings, max_size=5, extra=('wobble',)))
    if 'task' in kw:
        kw['task'] = draw(json_like if rarely(draw) else st.sampled_from(kinds()))
    task = kw.get('task', 'circle')
    if 'trajectory' in kw and draw(st.booleans()):
        cls = ReferenceDistribution if task == 'random' else KINDS.get(
            task if isinstance(task, str) and task in CHEAP_KINDS else 'circle')
        kw['trajectory'] = json.dumps(draw(hostile_params(cls, max_size=2)), default=repr)
    # a 'random' reference of its own (no resample) integrates its path: defaults only
    assume(not (task == 'random' and kw.get('resample', True) is not True
                and kw.get('trajectory')))
    return kw


@bounded(250)
@given(train_settings_cases())
@example({'steps': 'many'})
@example({'hidden': 5})
@example({'hidden': [math.inf]})
@example({'tau': None})
@example({'batch_size': 10**400})
@example({'updates_per_step': math.nan})
@example({'trajectory': 5})
def test_any_train_settings_or_a_value_error(kw):
    try:
        s = TrainSettings.from_dict(kw)
    except Exception as err:  # noqa: BLE001
        assert_documented(err)
        return
    event('valid')
    for f in fields(s):  # every field of its declared type
        value = getattr(s, f.name)
        if f.type in TRAIN_TYPES:
            want = TRAIN_TYPES[f.type]
            assert isinstance(value, want) and (want is bool or not isinstance(value, bool)), \
                (f.name, value)
            if want is float:
                assert math.isfinite(value), (f.name, value)
    assert isinstance(s.hidden, tuple) and all(type(h) is int and h > 0 for h in s.hidden)
    d = json.loads(json.dumps(s.to_dict()))  # settings.json (fields that do not apply left out)
    assert TrainSettings.from_dict(d).to_dict() == s.to_dict()


@bounded(80)
@given(st.dictionaries(st.text(max_size=8) | st.integers(), json_like, max_size=3))
def test_train_settings_from_any_dict_or_a_value_error(d):
    try:
        TrainSettings.from_dict(d)
    except Exception as err:  # noqa: BLE001
        assert_documented(err)


# --- bags ----------------------------------------------------------------------------------

TOPICS = {
    '/chatter': ('std_msgs/msg/String', st.builds(String, data=ros_text)),
    '/cmd_vel': ('geometry_msgs/msg/Twist', st.builds(
        Twist, linear=st.builds(Vector3, x=st.floats(), y=st.floats(), z=st.floats()),
        angular=st.builds(Vector3, x=st.floats(), y=st.floats(), z=st.floats()))),
    '/wheel_cmd': ('std_msgs/msg/Float64MultiArray', st.lists(st.floats(), max_size=5).map(
        lambda d: Float64MultiArray(data=d))),
    '/episode_start': ('std_msgs/msg/Header', st.tuples(stamps, ros_text).map(
        lambda a: conv.header(*a))),
}

log_times = st.integers(0, 2**63 - 1) | st.integers(0, 20)  # (small: many equal)
bag_entries = st.sampled_from(sorted(TOPICS)).flatmap(
    lambda topic: st.tuples(st.just(topic), TOPICS[topic][1], log_times))


@bounded(60)
@given(st.lists(bag_entries, max_size=25), st.sampled_from(['none', 'zstd']),
       st.sampled_from([1, 64, 512, 256 * 1024]), st.booleans())
def test_a_bag_reads_back_what_was_written_in_log_time_order(entries, compression, chunk,
                                                              folder):
    """Any messages, log times in any order (equal ones too): read back, the same
    messages in the order of a stable sort by log time (MCAP breaks ties by position in
    the file: the order written)."""
    written = [(topic, TOPICS[topic][0], bytes(serialize_message(msg)), t)
               for topic, msg, t in entries]
    with tempfile.TemporaryDirectory() as tmp:
        path = Path(tmp) / ('bag' if folder else 'bag.mcap')
        w = bag.BagWriter(path, compression=compression, chunk_size=chunk, folder=folder)
        for topic, type_name, _, _ in written:
            w.add_topic(topic, type_name)
        for topic, _, data, t in written:
            w.write(topic, data, t)
        w.close()
        want = sorted(written, key=lambda m: m[3])  # stable
        got = [(m.topic, m.type, m.data, m.log_time_ns) for m in bag.read_messages(path)]
        assert got == want
        assert all(m.publish_time_ns == m.log_time_ns for m in bag.read_messages(path))
        with RecordedBag(path) as rb:
            again = [(m.topic, m.type, m.data, m.log_time_ns) for m in rb.messages()]
            assert again == want
            assert rb.count == len(written)
            assert {n: t.count for n, t in rb.topics.items()} == dict(
                Counter(m[0] for m in written))
            if written:
                assert (rb.start_ns, rb.end_ns) == (min(m[3] for m in written),
                                                    max(m[3] for m in written))
        for topic in TOPICS:  # one topic at a time: the same, filtered
            only = [(m.topic, m.data, m.log_time_ns) for m in bag.read_messages(path, [topic])]
            assert only == [(m[0], m[2], m[3]) for m in want if m[0] == topic]


@bounded(300)
@given(st.floats(0.0, 1e300) | st.sampled_from([0.0, 5e-324, 40.0]),
       st.lists(command_values.filter(math.isfinite), min_size=3, max_size=3))
def test_command_filter_scaling_keeps_the_direction(bound, values):
    """With ``scale`` (a body twist's wheel speeds) a command past the bound is scaled by
    one factor, bound / max |v|: every value within the bound, their ratios kept, the
    largest at the bound; one within the bound passes unchanged, bit for bit."""
    f = CommandFilter(bound, 3)
    out, reason = f.check(values, scale=True)
    assert reason is None and all(-bound <= o <= bound for o in out)
    peak = max(abs(v) for v in values)
    if peak <= bound:
        assert [np.float64(o).tobytes() for o in out] == [np.float64(v).tobytes()
                                                          for v in values]
        assert f.clipped == 0
        return
    assert f.clipped == 1
    for v, o in zip(values, out):
        assert o == pytest.approx(v / peak * bound, rel=1e-12, abs=1e-300)
    assert max(abs(o) for o in out) == pytest.approx(bound, rel=1e-12, abs=1e-300)
