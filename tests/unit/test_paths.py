"""The 'waypoints' and 'random' kinds, path following (ROS-free), and the feasibility check."""

from __future__ import annotations

import math

import numpy as np
import pytest

from omni_sim.feasibility import InfeasibleReference, check_feasible, drive_demand
from omni_sim.params import RobotParams, SimConfig
from omni_sim.paths import (
    PATH_REJECTIONS,
    RADIUS_SPEED_MIN,
    PathFollower,
    PathRejected,
    RandomSmooth,
    Waypoints,
)
from omni_sim.references import kinds, make_trajectory, reference_from_parameters
from omni_sim.tracking import TaskConfig
from omni_sim.trajectories import PAPER_TASKS, finite_differences

H = 1e-5  # s, finite-difference step


def planar_norms(traj, t):
    m = traj.planar(t)
    return m, np.hypot(m.v[..., 0], m.v[..., 1]), np.hypot(m.a[..., 0], m.a[..., 1])


def assert_consistent(traj, t, away=None):
    """Velocity and acceleration against central differences of pose and velocity, and
    the jerk against differences of the acceleration, at ``t`` (where ``away`` holds)."""
    s = traj.sample(t)
    dv, da = finite_differences(traj, t, H)
    keep = np.ones(t.shape, bool) if away is None else away
    np.testing.assert_allclose(dv[keep], s.velocity[keep], atol=2e-7)
    np.testing.assert_allclose(da[keep], s.acceleration[keep], atol=2e-6)
    m = traj.planar(t)
    dj = (traj.planar(t + H).a - traj.planar(t - H).a) / (2 * H)
    np.testing.assert_allclose(dj[keep], m.j[keep], atol=2e-5)


def away_from(t, joins, margin=3 * H):
    return np.min(np.abs(t[:, None] - np.asarray(joins)[None, :]), axis=1) > margin


# --- waypoints ------------------------------------------------------------------------------

WAYPOINT_CASES = [
    {},
    {'stop_at_waypoints': True},
    {'points': [(0, 0), (2, 0), (2, 0.3), (0.5, 1.5), (0.5, 1.5 + 1e-3), (-1, -1)],
     'max_speed': 0.8, 'max_accel': 1.0},
    {'points': [(0, 0), (1, 0), (0, 0), (0, 1)], 'heading': 'tangent'},  # a reversal
    {'points': [(0, 0), (1, 0), (2, 0), (3, 0.01)], 'corner_radius': 1.0},  # nearly straight
]


@pytest.mark.parametrize('params', WAYPOINT_CASES)
def test_waypoints_are_consistent_bounded_and_pass_through_or_near_every_point(params):
    traj = make_trajectory('waypoints', **params)
    t = np.random.default_rng(0).uniform(-1.0, traj.duration + 1.0, 4000)  # not sorted
    assert_consistent(traj, t, away_from(t, traj.joins))
    m, speed, accel = planar_norms(traj, np.linspace(-1, traj.duration + 1, 20001))
    assert speed.max() <= traj.max_speed * (1 + 1e-9)
    assert accel.max() <= traj.max_accel * (1 + 1e-9)
    # velocity is continuous everywhere, joins included: at rest at both ends
    tj = np.asarray(traj.joins)
    np.testing.assert_allclose(traj.planar(tj - 1e-9).v, traj.planar(tj + 1e-9).v, atol=1e-6)
    np.testing.assert_allclose(traj.planar(np.array([0.0, traj.duration])).v, 0.0, atol=1e-9)
    pts = np.asarray(traj.points)
    np.testing.assert_allclose(traj.sample(-1.0).pose[:2], pts[0])
    np.testing.assert_allclose(traj.sample(traj.duration + 5).pose[:2], pts[-1], atol=1e-9)
    path = traj.planar(np.linspace(0, traj.duration, 40001)).p
    nearest = np.min(np.hypot(*(path[None, :, :] - pts[:, None, :]).transpose(2, 0, 1)), axis=1)
    if traj.stop_at_waypoints:
        assert nearest.max() < 1e-6  # through every waypoint, at rest there
        _, stops, _ = planar_norms(traj, np.linspace(0, traj.duration, 40001))
        near = np.argmin(np.hypot(*(path[None, :, :] - pts[:, None, :]).transpose(2, 0, 1)),
                         axis=1)
        assert stops[near].max() < 0.01
    else:
        assert nearest.max() < traj.corner_radius  # cut corners stay near the points


def test_waypoints_blend_corners_with_arcs_within_the_acceleration_limit():
    traj = Waypoints(points=((0, 0), (2, 0), (2, 2)), max_speed=1.0, max_accel=0.5,
                     corner_radius=0.3)
    blended = traj.duration
    stopped = Waypoints(points=traj.points, max_speed=1.0, max_accel=0.5,
                        stop_at_waypoints=True).duration
    assert blended < stopped  # no stop at the corner
    # the corner is driven at sqrt(a r) on the arc
    m, speed, _ = planar_norms(traj, np.linspace(0, blended, 20001))
    corner = np.argmin(np.hypot(m.p[:, 0] - 2, m.p[:, 1]))
    assert speed[corner] == pytest.approx(math.sqrt(0.5 * 0.3), rel=1e-6)


@pytest.mark.parametrize('params, name', [
    ({'points': [(0, 0)]}, 'points'),
    ({'points': [(0, 0), (1, 0), (1, 0)]}, r'points\[2\] repeats points\[1\]'),
    ({'points': [(0, 0), (math.nan, 1)]}, r'points\[1\]'),
    ({'points': [(0, 0), (1, math.inf)]}, r'points\[1\]'),
    ({'points': [(0, 0), (1, 2, 3)]}, r'points\[1\]'),
    ({'max_speed': 0.0}, 'max_speed'),
    ({'max_accel': -1.0}, 'max_accel'),
    ({'max_speed': math.nan}, 'max_speed'),
    ({'corner_radius': 0.0}, 'corner_radius'),
    ({'stop_at_waypoints': 'yes'}, 'stop_at_waypoints'),
    ({'speed': 1.0}, 'speed'),
])
def test_waypoint_validation_names_the_parameter(params, name):
    with pytest.raises(ValueError, match=name):
        make_trajectory('waypoints', **params)


# --- random ---------------------------------------------------------------------------------

def test_random_is_consistent_and_reproducible():
    traj = make_trajectory('random', seed=3, heading='tangent')
    t = np.random.default_rng(1).uniform(-1.0, traj.duration + 1.0, 3000)
    s = traj.sample(t)
    dv, da = finite_differences(traj, t, H)
    moving = np.hypot(*s.velocity[:, :2].T) > RADIUS_SPEED_MIN  # tangent heading at rest: 0
    np.testing.assert_allclose(dv[:, :2], s.velocity[:, :2], atol=2e-7)
    np.testing.assert_allclose(da[:, :2], s.acceleration[:, :2], atol=2e-6)
    np.testing.assert_allclose(dv[moving], s.velocity[moving], atol=2e-6)
    np.testing.assert_allclose(da[moving], s.acceleration[moving], atol=2e-5)
    again = make_trajectory('random', seed=3, heading='tangent').sample(t)
    np.testing.assert_array_equal(again.pose, s.pose)
    other = make_trajectory('random', seed=4).sample(t)
    assert np.abs(other.pose[:, :2] - s.pose[:, :2]).max() > 0.1
    np.testing.assert_allclose(traj.sample(0.0).pose[:2], traj.start)
    np.testing.assert_allclose(traj.sample([0.0, traj.duration, traj.duration + 3]).velocity,
                               0.0, atol=1e-12)


def _plain_rk4(v, h, inv_r, x0, pull, dt, n):
    """The textbook form of `paths._integrate`, numpy arrays and tuples."""
    def rate(i, x, y, th):
        ex, ey = x0[0] - x, x0[1] - y
        turn = pull * math.hypot(ex, ey) * (math.cos(th) * ey - math.sin(th) * ex)
        return v[i] * inv_r * math.tanh(h[i] + turn)

    def f(i, s, k):
        return (v[i] * math.cos(s[2]), v[i] * math.sin(s[2]), k)

    X, W = np.empty((n + 1, 3)), np.empty(n + 1)
    X[0] = x0
    for j in range(n):
        s1 = tuple(X[j])
        i = 2 * j
        W[j] = k1 = rate(i, *s1)
        f1 = f(i, s1, k1)
        s2 = tuple(s1[m] + 0.5 * dt * f1[m] for m in range(3))
        f2 = f(i + 1, s2, rate(i + 1, *s2))
        s3 = tuple(s1[m] + 0.5 * dt * f2[m] for m in range(3))
        f3 = f(i + 1, s3, rate(i + 1, *s3))
        s4 = tuple(s1[m] + dt * f3[m] for m in range(3))
        f4 = f(i + 2, s4, rate(i + 2, *s4))
        X[j + 1] = [s1[m] + dt / 6.0 * (f1[m] + 2 * f2[m] + 2 * f3[m] + f4[m]) for m in range(3)]
    W[n] = rate(2 * n, *X[n])
    return X, W


def test_the_scalar_rk4_of_random_is_the_plain_one_to_the_bit_and_stops_only_outside():
    """`paths._integrate` (scalar floats, one cosine per stage, an early stop outside the
    extent) against the plain RK4 it replaced: the same states to the bit, and None only
    for a path that does leave the extent."""
    from omni_sim.paths import _integrate
    rng = np.random.default_rng(0)
    stopped = kept = 0
    for _ in range(12):
        n, dt = 300, 0.02
        v = rng.uniform(0.0, 1.0, 2 * n + 1)
        h = rng.uniform(-1.5, 1.5, 2 * n + 1)
        x0 = (float(rng.uniform(-1, 1)), float(rng.uniform(-1, 1)), float(rng.uniform(0, 6)))
        X, W = _plain_rk4(v, h, 1.0 / 0.6, x0, 0.3, dt, n)
        got = _integrate(v, h, 1.0 / 0.6, x0, 0.3, dt, n)
        np.testing.assert_array_equal(got[0], X)
        np.testing.assert_array_equal(got[1], W)
        reach = np.hypot(X[:, 0] - x0[0], X[:, 1] - x0[1]).max()
        for extent in (0.5 * reach, reach, 2.0 * reach):
            bounded = _integrate(v, h, 1.0 / 0.6, x0, 0.3, dt, n, extent)
            if bounded is None:
                assert reach > extent
                stopped += 1
            else:
                np.testing.assert_array_equal(bounded[0], X)
                kept += 1
    assert stopped and kept


@pytest.mark.parametrize('seeds', [range(10), pytest.param(range(10, 40), marks=pytest.mark.slow)],
                         ids=['seeds-0-9', 'seeds-10-39'])
@pytest.mark.parametrize('bounds', [{}, {'max_speed': 0.5, 'max_accel': 0.5, 'min_radius': 0.5,
                                         'start': (1.0, -1.0), 'bandwidth': 0.4}])
def test_random_meets_its_bounds_over_many_seeds(bounds, seeds):
    robot, drive = RobotParams(), SimConfig()
    top_speed = []
    for seed in seeds:
        traj = RandomSmooth(seed=seed, **bounds)
        t = np.linspace(-0.5, traj.duration + 0.5, 30001)
        m, speed, accel = planar_norms(traj, t)
        assert speed.max() <= traj.max_speed
        assert accel.max() <= traj.max_accel
        assert np.hypot(*(m.p - np.asarray(traj.start)).T).max() <= traj.extent
        cross = np.abs(m.v[:, 0] * m.a[:, 1] - m.v[:, 1] * m.a[:, 0])
        moving = speed >= RADIUS_SPEED_MIN
        radius = speed[moving] ** 3 / np.maximum(cross[moving], 1e-300)
        assert radius.min() >= traj.min_radius
        check_feasible(traj, robot, drive)
        top_speed.append(speed.max())
    # a spread of speeds, not one profile
    assert min(top_speed) < 0.7 * max(top_speed)


@pytest.mark.parametrize('params, name', [
    ({'seed': -1}, 'seed'), ({'seed': 1.5}, 'seed'), ({'seed': True}, 'seed'),
    ({'duration': 3.0}, 'duration'), ({'ramp': 0.0}, 'ramp'), ({'bandwidth': -1.0}, 'bandwidth'),
    ({'max_speed': math.inf}, 'max_speed'), ({'max_accel': 0.0}, 'max_accel'),
    ({'min_radius': 0.0}, 'min_radius'), ({'extent': 0.0}, 'extent'),
    ({'components': 0}, 'components'), ({'start': (0.0,)}, 'start'),
])
def test_random_validation_names_the_parameter(params, name):
    with pytest.raises(ValueError, match=name):
        make_trajectory('random', **params)


# --- feasibility ------------------------------------------------------------------------------

def test_the_paper_tasks_and_every_kinds_defaults_are_feasible():
    for task in PAPER_TASKS:
        report = check_feasible(TaskConfig(task=task).make_trajectory())
        assert report.max_wheel_speed < 40.0 and report.max_input < 20.0
        assert 0.0 < report.wheel_margin < 1.0 and 0.0 < report.input_margin < 1.0
    for kind in kinds():
        check_feasible(make_trajectory(kind))


def test_drive_demand_holds_a_steady_body_velocity():
    """At a constant body velocity the wheel speeds are the kinematics' and u holds it."""
    from omni_sim.kinematics import wheel_speeds
    p = RobotParams()
    w, u = drive_demand(np.array([0.3, -0.2, 0.4]), np.array([0.0, 0.5, 0.0]),
                        np.zeros(3), p)
    body = [0.5 * math.sin(0.4), 0.5 * math.cos(0.4), 0.0]
    np.testing.assert_allclose(w, wheel_speeds(body, p.r, p.L), atol=1e-12)
    # the model's accelerations at that input are zero
    vx, vy, om = body
    a1, a2, a3, b1, b2 = p.coefficients()
    u1, u2, u3 = u
    assert a1 * vx + a2 * vy * om - b1 * (u1 + u2 - 2 * u3) == pytest.approx(0.0, abs=1e-12)
    assert a1 * vy - a2 * vx * om + math.sqrt(3) * b1 * (u1 - u2) == pytest.approx(0.0,
                                                                                   abs=1e-12)


def test_an_over_fast_circle_is_refused_naming_the_wheel_speed_limit():
    circle = make_trajectory('circle', radius=1.0, omega=1.5)  # 1.5 m/s
    with pytest.raises(InfeasibleReference, match=r'wheel \d speed .* rad/s at t = .* s '
                       r'exceeds wheel_speed_max = 40 rad/s') as err:
        check_feasible(circle)
    assert err.value.limit == 'wheel_speed_max' and err.value.value > 40.0
    assert 0.0 <= err.value.t <= circle.duration
    # a faster command bound admits it, and then the drive input is the limit
    with pytest.raises(InfeasibleReference, match=r'drive input u\d = .* exceeds u_max = 20'):
        check_feasible(circle, config=SimConfig(wheel_speed_max=100.0))
    check_feasible(circle, RobotParams(u_max=40.0), SimConfig(wheel_speed_max=100.0))
    # in voltage mode there is no wheel-speed command bound
    with pytest.raises(InfeasibleReference, match='u_max'):
        check_feasible(circle, config=SimConfig(drive_mode='voltage'))


def test_an_over_fast_waypoint_path_is_refused_naming_the_limit():
    fast = make_trajectory('waypoints', points=[(0, 0), (4, 0)], max_speed=1.2, max_accel=0.5)
    with pytest.raises(InfeasibleReference, match='wheel_speed_max') as err:
        check_feasible(fast)
    # it breaks the bound while cruising at 1.2 m/s, not while speeding up
    assert 1.2 / 0.5 <= err.value.t <= fast.duration - 1.2 / 0.5
    hard = make_trajectory('waypoints', points=[(0, 0), (2, 0)], max_speed=0.9, max_accel=5.0)
    with pytest.raises(InfeasibleReference, match='u_max'):
        check_feasible(hard)


def test_task_config_refuses_an_infeasible_task_unless_told_not_to_check():
    with pytest.raises(InfeasibleReference, match='wheel_speed_max'):
        TaskConfig(task='circle', circle_omega=1.5)
    with pytest.raises(ValueError, match='u_max'):
        TaskConfig(task='waypoints', trajectory={'points': [(0, 0), (2, 0)], 'max_speed': 0.9,
                                                 'max_accel': 5.0})
    assert TaskConfig(task='circle', circle_omega=1.5, check_feasible=False).circle_omega == 1.5
    TaskConfig(task='random', trajectory={'seed': 11})


# --- path following and node parameters (ROS-free parts) ---------------------------------

def test_path_follower_starts_at_the_robot_and_counts_rejections_per_reason():
    follower = PathFollower(max_speed=0.4, max_accel=0.4)
    robot = np.array([0.5, 0.5, 0.3])
    poses = np.array([[0.5, 0.5, 0.0], [1.5, 0.5, 0.0], [1.5, 1.5, 0.0]])
    traj = follower.plan(poses, 'odom', ('odom',), robot)
    assert traj.points == ((0.5, 0.5), (1.5, 0.5), (1.5, 1.5))  # the repeated start merged
    s = traj.sample(np.array([0.0, traj.duration]))
    np.testing.assert_allclose(s.pose[0], robot)  # from the robot, holding its heading
    np.testing.assert_allclose(s.pose[1], [1.5, 1.5, 0.3])
    assert traj.max_speed == 0.4 and follower.accepted == 1
    bad = {
        'no_odometry': (poses, 'odom', None),
        'empty': (np.zeros((0, 3)), 'odom', robot),
        'non_finite': (np.array([[1.0, math.nan, 0.0]]), 'odom', robot),
        'frame': (poses, 'map', robot),
        'too_short': (np.array([[0.5, 0.51, 0.0]]), 'odom', robot),
        'infeasible': (poses * [4, 1, 1], 'odom', robot),
    }
    assert set(bad) == set(PATH_REJECTIONS)
    fast = PathFollower(max_speed=1.5, max_accel=1.0, rejected=follower.rejected)
    for reason, (p, frame, pose) in bad.items():
        who = fast if reason == 'infeasible' else follower
        with pytest.raises(PathRejected, match=reason) as err:
            who.plan(p, frame, ('odom',), pose)
        assert err.value.reason == reason and follower.rejected[reason] == 1
    assert follower.accepted == 1


def test_reference_from_parameters_takes_any_kind_and_names_bad_values():
    legacy = {'circle_radius': 1.0, 'circle_omega': 0.5, 'circle_center': [0.0, 0.0],
              'point_start': [0.0, 0.0], 'point_goal': [1.0, 1.0], 'point_duration': 3.0,
              'heading': 0.2}
    c = reference_from_parameters('circle', '{radius: 0.3, omega: 2.0}', legacy)
    assert (c.radius, c.omega, c.heading.value) == (0.3, 2.0, 0.2)
    assert reference_from_parameters('circle', '', legacy).radius == 1.0
    w = reference_from_parameters('waypoints', '{points: [[0, 0], [1, 0]], max_speed: 0.3, '
                                  'heading: tangent}', legacy)
    assert w.points == ((0.0, 0.0), (1.0, 0.0)) and w.heading.mode == 'tangent'
    assert reference_from_parameters('random', {'seed': 5}, legacy).seed == 5
    for task, text, name in [('helix', '', 'task'), ('circle', '[1, 2]', 'trajectory'),
                             ('circle', '{radius: -1}', 'radius'), ('circle', '{r: 1}', "'r'"),
                             ('circle', '{radius: [', 'trajectory')]:
        with pytest.raises(ValueError, match=name):
            reference_from_parameters(task, text, legacy)
