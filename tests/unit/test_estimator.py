"""The batched planar EKF (`omni_sim.realistic.estimator`): its compiled kernels against the
textbook forms, exact integration of a constant twist, the gyro's bias, delayed fixes
replayed exactly through the history, and a consistent covariance (NEES)."""

from __future__ import annotations

import math

import numpy as np
import pytest

from omni_sim.realistic.estimator import (
    MEASUREMENTS,
    EkfConfig,
    PlanarEkf,
    PoseFixes,
    StampedEkf,
    compose,
    map_to_odom,
    motion,
    motion_jacobian,
    predict_arrays,
    reference_predict,
    reference_update,
    update_arrays,
    wrap_angle,
)

DT = 0.02


def _random_spd(rng: np.random.Generator, n: int) -> np.ndarray:
    A = rng.normal(size=(n, 7, 7))
    return A @ A.transpose(0, 2, 1) + 0.1 * np.eye(7)


def _circle(pose0: np.ndarray, twist: np.ndarray, t: float) -> np.ndarray:
    """The closed form of a robot driving a constant body twist for ``t`` s: an arc of a
    circle (a line where omega = 0)."""
    x0, y0, p0 = pose0
    vx, vy, w = twist
    p = p0 + w * t
    if abs(w) < 1e-12:
        c, s = math.cos(p0), math.sin(p0)
        return np.array([x0 + t * (c * vx - s * vy), y0 + t * (s * vx + c * vy), p])
    ix = np.array([[math.sin(p) - math.sin(p0), math.cos(p) - math.cos(p0)],
                   [math.cos(p0) - math.cos(p), math.sin(p) - math.sin(p0)]]) / w
    return np.array([*(np.array([x0, y0]) + ix @ np.array([vx, vy])), p])


def _nees(ekf: PlanarEkf, truth: np.ndarray) -> np.ndarray:
    e = truth - np.column_stack([ekf.state, ekf.bias])
    e[:, 2] = wrap_angle(e[:, 2])
    return np.einsum('ni,ni->n', e, np.linalg.solve(ekf.covariance, e[:, :, None])[:, :, 0])


# --- the maths ------------------------------------------------------------------------

def test_the_compiled_prediction_equals_the_textbook_one():
    rng = np.random.default_rng(0)
    x, P = rng.normal(size=(40, 7)), _random_spd(rng, 40)
    x[:10, 5] = rng.normal(scale=1e-7, size=10)  # near omega = 0: the series
    q = EkfConfig().process_noise()
    for dt in (DT, 0.5):
        a, b = predict_arrays(x, P, dt, q), reference_predict(x, P, dt, q)
        np.testing.assert_allclose(a[0], b[0], rtol=0, atol=1e-13)
        np.testing.assert_allclose(a[1], b[1], rtol=1e-13, atol=1e-13)
        assert np.array_equal(a[1], a[1].transpose(0, 2, 1))


@pytest.mark.parametrize('kind', sorted(MEASUREMENTS))
def test_the_compiled_update_equals_the_joint_textbook_one(kind):
    """Scalar updates in turn against the joint Joseph form, gate decisions included;
    headings near +-pi wrap alike."""
    rng = np.random.default_rng(1)
    rows, H, angle = MEASUREMENTS[kind]
    x, P = rng.normal(size=(60, 7)), 0.05 * _random_spd(rng, 60)
    x[:20, 2] = rng.choice([-1, 1], 20) * (math.pi - 1e-3)
    z = x @ H.T + rng.normal(size=(60, H.shape[0]))
    var = rng.uniform(0.01, 1.0, size=z.shape)
    a = update_arrays(x, P, kind, z, var, gate=4.0)
    b = reference_update(x, P, H, z, var, gate=4.0, angle=angle)
    assert 0 < a[2].sum() < 60 and np.array_equal(a[2], b[2])
    np.testing.assert_allclose(a[0], b[0], rtol=0, atol=1e-12)
    np.testing.assert_allclose(a[1], b[1], rtol=0, atol=1e-12)


def test_the_motion_jacobian_matches_finite_differences():
    rng = np.random.default_rng(2)
    x = rng.normal(size=(6, 7))
    x[0, 5], x[1, 5] = 0.0, 3e-5  # omega at and near 0
    F, h = motion_jacobian(x, 0.1), 1e-6
    for j in range(7):
        d = np.zeros(7)
        d[j] = h
        num = (motion(x + d, 0.1) - motion(x - d, 0.1)) / (2 * h)
        num[:, 2] = wrap_angle(num[:, 2] * 2 * h) / (2 * h)
        np.testing.assert_allclose(F[:, :, j], num, atol=1e-7)


# --- behaviour ------------------------------------------------------------------------

def test_noise_free_twist_and_gyro_integrate_constant_twists_exactly():
    """Circles of either sense, a line, a turn on the spot and omega near 0: the pose after
    10 s equals the closed form (the arc is integrated exactly, not by Euler steps)."""
    twists = np.array([[0.3, 0.1, 0.5], [0.2, -0.3, -1.2], [0.5, 0.0, 0.0], [0.0, 0.0, 2.0],
                       [0.4, 0.2, 1e-7]])
    poses = np.array([[0.0, 0.0, 0.0], [1.0, -2.0, 0.5], [-1.0, 0.5, -3.0], [0.2, 0.2, 3.1],
                      [0.0, 1.0, 1.0]])
    # measurements stated exact: no model error on top of odometry's stated variance
    ekf = PlanarEkf(5, DT, EkfConfig(twist_linear_noise=0.0, twist_angular_noise=0.0))
    ekf.reset(poses)
    ekf.step(predict=False, twist=twists, twist_var=0.0, gyro=twists[:, 2], gyro_var=0.0)
    for _ in range(500):
        ekf.step(twist=twists, twist_var=0.0, gyro=twists[:, 2], gyro_var=0.0)
    want = np.array([_circle(p, v, 10.0) for p, v in zip(poses, twists)])
    got = ekf.state
    np.testing.assert_allclose(got[:, :2], want[:, :2], atol=1e-6)
    np.testing.assert_allclose(wrap_angle(got[:, 2] - want[:, 2]), 0.0, atol=1e-7)
    np.testing.assert_allclose(got[:, 3:], twists, atol=1e-8)
    np.testing.assert_allclose(ekf.bias, 0.0, atol=1e-8)
    # Euler steps at the same rate would miss the first circle by millimetres
    assert np.hypot(*(want[0, :2] - _euler(poses[0], twists[0], 500))) > 0.003


def _euler(pose, twist, steps):
    x, y, p = pose
    for _ in range(steps):
        c, s = math.cos(p), math.sin(p)
        x, y = x + DT * (c * twist[0] - s * twist[1]), y + DT * (s * twist[0] + c * twist[1])
        p += DT * twist[2]
    return np.array([x, y])


def _bias_run(with_fixes: bool) -> tuple[np.ndarray, PlanarEkf]:
    """30 s of constant twists; the wheels' yaw rate is useless (variance 1e4), so only the
    pose fixes (10 Hz, 3 periods late) tell the gyro's bias from the yaw rate. The heading's
    own random walk is small (the truth has none): it would hide a bias as well."""
    rng = np.random.default_rng(3)
    n = 8
    bias = np.linspace(-0.05, 0.05, n)
    twist = np.column_stack([np.full(n, 0.3), np.full(n, -0.1), np.linspace(-1.0, 1.0, n)])
    ekf = PlanarEkf(n, DT, EkfConfig(heading_noise=1e-3), history_steps=10)
    truth = np.zeros((n, 7))
    truth[:, 3:6], truth[:, 6] = twist, bias
    fix_std, gyro_std, tw_var = 0.01, 0.002, np.array([1e-4, 1e-4, 1e4])
    ekf.step(predict=False, twist=twist, twist_var=tw_var)
    pending = []
    for k in range(1, 1501):
        truth = motion(truth, DT)
        if with_fixes and k % 5 == 0:
            pending.append((k, truth[:, :3] + rng.normal(scale=fix_std, size=(n, 3))))
        fixes = None
        if pending and k - pending[0][0] == 3:
            s, z = pending.pop(0)
            fixes = PoseFixes(np.arange(n), s, z, np.full((n, 3), fix_std ** 2))
        gyro = twist[:, 2] + bias + rng.normal(scale=gyro_std, size=n)
        ekf.step(twist=twist + rng.normal(scale=0.01, size=(n, 3)) * [1, 1, 0],
                 twist_var=tw_var, gyro=gyro, gyro_var=gyro_std ** 2, fixes=fixes)
    return bias, ekf


def test_the_gyro_bias_is_estimated_from_pose_fixes():
    bias, ekf = _bias_run(with_fixes=True)
    std = np.sqrt(ekf.covariance[:, 6, 6])
    assert np.abs(ekf.bias - bias).max() < 2e-3
    assert (np.abs(ekf.bias - bias) < 4 * std).all() and std.max() < 1e-3
    # without fixes nothing tells the bias from the yaw rate: it stays as uncertain as it
    # started
    _, blind = _bias_run(with_fixes=False)
    assert np.sqrt(blind.covariance[:, 6, 6]).min() > 0.9 * EkfConfig().initial_bias_std


def _measurements(rng, n, steps):
    twist = np.cumsum(rng.normal(scale=0.02, size=(steps + 1, n, 3)), axis=0)
    tw_var = rng.uniform(1e-5, 1e-3, size=(steps + 1, n, 3))
    gyro = twist[:, :, 2] + 0.01 + rng.normal(scale=0.003, size=(steps + 1, n))
    return twist, tw_var, gyro


def test_a_delayed_fix_gives_the_estimate_of_the_same_fix_on_time():
    """Fixes delivered late, out of order, several robots with one lag in one call and a
    fix older than one already replayed: after each delivery the estimate equals that of a
    filter that got every fix at its own step."""
    rng = np.random.default_rng(4)
    n, steps = 5, 60
    twist, tw_var, gyro = _measurements(rng, n, steps)
    # (robot, stamp step, step it arrives at)
    fixes = [(0, 10, 14), (1, 10, 14), (2, 12, 20), (2, 15, 16), (3, 30, 30), (4, 40, 41),
             (0, 41, 55), (1, 41, 55), (3, 44, 55)]
    poses = {f: rng.normal(size=3) for f in fixes}
    fix_var = np.array([1e-3, 1e-3, 1e-3])
    late, on_time = PlanarEkf(n, DT, history_steps=20), PlanarEkf(n, DT, history_steps=20)

    def deliver(ekf, k, when):
        due = [f for f in fixes if when(f) == k]
        if due:
            return PoseFixes([f[0] for f in due], [f[1] for f in due],
                             np.array([poses[f] for f in due]), np.tile(fix_var, (len(due), 1)))
        return None

    for k in range(steps + 1):
        for ekf, when in ((late, lambda f: f[2]), (on_time, lambda f: f[1])):
            ekf.step(predict=k > 0, twist=twist[k], twist_var=tw_var[k], gyro=gyro[k],
                     gyro_var=1e-5, fixes=deliver(ekf, k, when))
        outstanding = any(s <= k < a for _, s, a in fixes)
        if not outstanding:
            np.testing.assert_allclose(late.state, on_time.state, rtol=0, atol=1e-9)
            np.testing.assert_allclose(late.covariance, on_time.covariance, rtol=0, atol=1e-9)
            np.testing.assert_allclose(late.bias, on_time.bias, rtol=0, atol=1e-9)
    assert late.dropped_fixes == on_time.dropped_fixes == 0
    # the fixes did something: a filter without them differs
    blind = PlanarEkf(n, DT, history_steps=20)
    for k in range(steps + 1):
        blind.step(predict=k > 0, twist=twist[k], twist_var=tw_var[k], gyro=gyro[k],
                   gyro_var=1e-5)
    assert np.abs(blind.state[:, :3] - late.state[:, :3]).max() > 0.1


def test_a_fix_older_than_the_history_or_the_last_reset_is_dropped_and_counted():
    ekf = PlanarEkf(2, DT, history_steps=10)
    for _ in range(30):
        ekf.step(twist=[0.2, 0.0, 0.1], twist_var=1e-4)
    before = ekf.covariance
    ekf.update_pose([0], [19], [[1.0, 1.0, 0.0]], [[1e-4, 1e-4, 1e-4]])  # 11 steps back
    assert ekf.dropped_fixes == 1 and np.array_equal(ekf.covariance, before)
    ekf.update_pose([0], [20], [[1.0, 1.0, 0.0]], [[1e-4, 1e-4, 1e-4]])  # 10: still held
    assert ekf.dropped_fixes == 1 and ekf.covariance[0, 0, 0] < before[0, 0, 0]
    ekf.reset([0.0, 0.0, 0.0], indices=[0])
    ekf.step(twist=[0.2, 0.0, 0.1], twist_var=1e-4)
    state = ekf.state
    ekf.update_pose([0, 1], [25, 25], [[1.0, 1.0, 0.0]] * 2, [[1e-4, 1e-4, 1e-4]] * 2)
    assert ekf.dropped_fixes == 2  # robot 0's is before its reset, robot 1's is taken
    assert np.array_equal(ekf.state[0], state[0]) and not np.array_equal(ekf.state[1], state[1])


def test_the_gate_rejects_an_outlier_and_counts_it():
    ekf = PlanarEkf(1, DT, EkfConfig(pose_gate=11.34, twist_gate=11.34))
    ekf.step(twist=[0.0, 0.0, 0.0], twist_var=1e-4)
    state = ekf.state
    ekf.update_pose([0], [1], [[1.0, 0.0, 0.0]], [[1e-4, 1e-4, 1e-4]])  # 1 m off
    ekf.update_twist([[5.0, 0.0, 0.0]], 1e-4)
    assert ekf.rejected == {'twist': 1, 'gyro': 0, 'pose': 1}
    assert np.array_equal(ekf.state, state)
    ekf.update_pose([0], [1], [[0.005, 0.0, 0.0]], [[1e-4, 1e-4, 1e-4]])
    assert ekf.rejected['pose'] == 1 and ekf.state[0, 0] > 0.001


def test_odometrys_model_error_adds_to_each_twists_own_variance():
    """A twist fused with the configured model error is the same update as one fused with
    that error already added to its variance; ``model_error=False`` leaves it out."""
    lin, ang = 0.02, 0.3
    var = np.array([[1e-4, 2e-4, 3e-4]])
    z = np.array([[0.3, -0.1, 0.8]])
    none = EkfConfig(twist_linear_noise=0.0, twist_angular_noise=0.0)
    with_error = PlanarEkf(1, DT, EkfConfig(twist_linear_noise=lin, twist_angular_noise=ang))
    by_hand = PlanarEkf(1, DT, none)
    exact = PlanarEkf(1, DT, EkfConfig(twist_linear_noise=lin, twist_angular_noise=ang))
    with_error.update_twist(z, var)
    by_hand.update_twist(z, var + np.array([lin ** 2, lin ** 2, ang ** 2]))
    exact.update_twist(z, var, model_error=False)
    plain = PlanarEkf(1, DT, none)
    plain.update_twist(z, var)
    assert np.allclose(with_error.state, by_hand.state, rtol=1e-12, atol=1e-15)
    assert np.allclose(with_error.covariance, by_hand.covariance, rtol=1e-12, atol=1e-18)
    assert np.array_equal(exact.state, plain.state)
    # the yaw rate's large model error leaves omega to the prior, vx to the measurement
    assert abs(with_error.state[0, 5]) < 0.1 * abs(plain.state[0, 5])
    assert with_error.state[0, 3] > 0.5 * plain.state[0, 3] > 0.0


def test_the_covariance_stays_symmetric_positive_definite_over_a_long_random_run():
    rng = np.random.default_rng(5)
    n, steps = 8, 3000
    twist, tw_var, gyro = _measurements(rng, n, steps)
    tw_var[::7] = 0.0  # noise-free at times: raised to min_variance
    ekf = PlanarEkf(n, DT, EkfConfig(pose_gate=16.0), history_steps=10)
    for k in range(steps + 1):
        fixes = None
        if k > 10 and k % 3 == 0:
            robots = rng.choice(n, size=3, replace=False)
            fixes = PoseFixes(robots, k - rng.integers(0, 9, size=3),
                              rng.normal(scale=5.0, size=(3, 3)),
                              rng.uniform(0.0, 0.1, size=(3, 3)))
        ekf.step(predict=k > 0, twist=twist[k], twist_var=tw_var[k], gyro=gyro[k],
                 gyro_var=rng.uniform(0.0, 1e-3), fixes=fixes)
        if k % 50 == 0:
            P = ekf.covariance
            assert np.isfinite(P).all() and np.array_equal(P, P.transpose(0, 2, 1))
            assert np.linalg.eigvalsh(P).min() > 0.0, k
    assert np.isfinite(ekf.state).all() and (np.abs(ekf.state[:, 2]) <= math.pi).all()


def test_the_error_is_consistent_with_the_covariance_nees():
    """300 robots (seeds) whose truth follows the filter's own model with its process
    noise, measured with the stated variances (twists, gyro with bias, fixes 3 periods
    late): the mean NEES is the state dimension, 7 (std of a mean of 300: 0.22)."""
    rng = np.random.default_rng(6)
    cfg, n = EkfConfig(), 300
    ekf = PlanarEkf(n, DT, cfg, history_steps=10)
    q, p0 = cfg.process_noise(), cfg.initial_variance()
    truth = rng.normal(scale=np.sqrt(p0), size=(n, 7))
    ekf.reset(truth[:, :3] + rng.normal(scale=np.sqrt(p0[:3]), size=(n, 3)))
    tw_var, g_var, fix_var = np.array([1e-4, 1e-4, 4e-4]), 1e-5, np.full(3, 1e-4)
    pending, nees = [], []
    for k in range(1, 201):
        truth = motion(truth, DT) + rng.normal(scale=np.sqrt(q * DT), size=(n, 7))
        truth[:, 2] = wrap_angle(truth[:, 2])
        if k % 5 == 0:
            pending.append((k, truth[:, :3] + rng.normal(scale=np.sqrt(fix_var), size=(n, 3))))
        fixes = None
        if pending and k - pending[0][0] == 3:
            s, z = pending.pop(0)
            fixes = PoseFixes(np.arange(n), s, z, np.tile(fix_var, (n, 1)))
        # odometry's error: the stated variance and the filter's own model error on top
        tw_sd = np.sqrt(tw_var + np.array([cfg.twist_linear_noise ** 2] * 2
                                          + [cfg.twist_angular_noise ** 2]))
        ekf.step(twist=truth[:, 3:6] + rng.normal(scale=tw_sd, size=(n, 3)),
                 twist_var=tw_var,
                 gyro=truth[:, 5] + truth[:, 6] + rng.normal(scale=math.sqrt(g_var), size=n),
                 gyro_var=g_var, fixes=fixes)
        if k % 20 == 0:
            nees.append(_nees(ekf, truth).mean())
    assert 6.3 < np.mean(nees) < 7.7, nees
    assert all(5.8 < v < 8.2 for v in nees), nees


def test_the_state_dict_resumes_exactly():
    rng = np.random.default_rng(7)
    n = 3
    twist, tw_var, gyro = _measurements(rng, n, 50)
    a = PlanarEkf(n, DT, history_steps=10)
    for k in range(31):
        a.step(predict=k > 0, twist=twist[k], twist_var=tw_var[k], gyro=gyro[k], gyro_var=1e-5)
    b = PlanarEkf(n, DT, history_steps=10)
    b.load_state_dict(a.state_dict())
    for k in range(31, 51):  # a fix from before the save, replayed through its history
        fixes = PoseFixes([1], [27], [[0.5, 0.5, 0.5]], [[1e-3] * 3]) if k == 33 else None
        for ekf in (a, b):
            ekf.step(twist=twist[k], twist_var=tw_var[k], gyro=gyro[k], gyro_var=1e-5,
                     fixes=fixes)
    assert np.array_equal(a.covariance, b.covariance) and np.array_equal(a.state, b.state)
    with pytest.raises(ValueError, match='n_robots'):
        PlanarEkf(2, DT, history_steps=10).load_state_dict(a.state_dict())


def test_reset_puts_the_robots_at_rest_with_the_initial_covariance():
    cfg = EkfConfig()
    ekf = PlanarEkf(3, DT, cfg)
    for _ in range(10):
        ekf.step(twist=[0.3, 0.1, 0.2], twist_var=1e-4)
    ekf.reset([[1.0, 2.0, 7.0], [-1.0, 0.0, 0.0]], indices=[2, 0],
              pose_variance=[[0.5, 0.5, 0.5], [0.0, 0.0, 0.0]])
    np.testing.assert_allclose(ekf.state[2], [1.0, 2.0, 7.0 - 2 * math.pi, 0, 0, 0])
    np.testing.assert_allclose(ekf.state[0], [-1.0, 0.0, 0.0, 0, 0, 0])
    assert ekf.state[1, 3] > 0.29  # robot 1 left as it was
    np.testing.assert_allclose(np.diag(ekf.covariance[2]), [0.5] * 3 + list(
        cfg.initial_variance()[3:]))
    np.testing.assert_allclose(np.diag(ekf.pose_covariance[0]), cfg.min_variance)
    assert ekf.twist_covariance.shape == (3, 3, 3) and ekf.bias.shape == (3,)


@pytest.mark.parametrize('call, name', [
    (lambda e: e.update_twist(np.zeros((2, 3)), 1e-4), 'twist'),
    (lambda e: e.update_twist([[math.nan, 0, 0]] * 4, 1e-4), 'twist'),
    (lambda e: e.update_twist(np.zeros((4, 3)), -1.0), 'variance'),
    (lambda e: e.update_twist(np.zeros((4, 3)), 1e-4, mask=[1, 0, 1, 0]), 'mask'),
    (lambda e: e.update_gyro(np.zeros(4), [1e-4, 1e-4]), 'variance'),
    (lambda e: e.update_gyro([0.0, math.inf, 0.0, 0.0], 1e-4), 'rate'),
    (lambda e: e.update_pose([4], [0], [[0, 0, 0]], [[1, 1, 1]]), 'robots'),
    (lambda e: e.update_pose([0], [1], [[0, 0, 0]], [[1, 1, 1]]), 'stamp_step'),
    (lambda e: e.update_pose([0], [0.5], [[0, 0, 0]], [[1, 1, 1]]), 'stamp_step'),
    (lambda e: e.update_pose([0], [0], [[0, math.nan, 0]], [[1, 1, 1]]), 'pose'),
    (lambda e: e.update_pose([0], [0], [[0, 0, 0]], [[1, -1, 1]]), 'variance'),
    (lambda e: e.reset([0, 0]), 'pose'),
    (lambda e: e.reset([0, 0, 0], indices=[1, 1]), 'indices'),
    (lambda e: e.step(twist=np.zeros((4, 3))), 'twist_var'),
    (lambda e: PlanarEkf(0, DT), 'n_robots'),
    (lambda e: PlanarEkf(1, -DT), 'dt'),
    (lambda e: PlanarEkf(1, DT, history_steps=-1), 'history_steps'),
    (lambda e: EkfConfig(accel_noise=-0.1), 'accel_noise'),
    (lambda e: EkfConfig(pose_gate=0.0), 'pose_gate'),
])
def test_bad_input_raises_value_error_naming_the_argument(call, name):
    ekf = PlanarEkf(4, DT)
    with pytest.raises(ValueError, match=name):
        call(ekf)


def test_a_masked_out_robot_is_neither_read_nor_changed():
    ekf = PlanarEkf(2, DT)
    ekf.update_twist([[0.5, 0.0, 0.0], [math.nan] * 3], 1e-4, mask=np.array([True, False]))
    ekf.update_gyro([0.2, math.nan], 1e-4, mask=np.array([True, False]))
    assert ekf.state[0, 3] > 0.45 and ekf.state[0, 5] > 0.05
    np.testing.assert_array_equal(ekf.state[1], 0.0)


# --- one robot on stamps, and frames ----------------------------------------------------

def test_stamped_ekf_puts_each_measurement_at_its_step():
    """Stamps on the grid (with jitter) from an arbitrary epoch: an odometry's twist and a
    gyro rate, the means over the period ending at their stamp, are fused at its start
    (a rate that comes before its odometry waits, one that comes after is put back through
    the history), a delayed fix is replayed, a missing odometry is predicted through; the
    result equals the filter fed by steps."""
    period = 20_000_000
    epoch = 1_700_000_000_123_000_000
    stamped = StampedEkf(period, history_steps=10, initial_pose=(1.0, 2.0, 0.5))
    direct = PlanarEkf(1, period * 1e-9, history_steps=10)
    direct.reset([1.0, 2.0, 0.5])
    tw, tv = np.array([0.3, -0.1, 0.4]), np.array([1e-4, 1e-4, 1e-4])

    def at(k, jitter=0):
        return epoch + k * period + jitter

    assert not stamped.gyro(at(0), 0.4, 1e-5)  # before the first odometry
    for k in range(21):
        if k == 12:  # no odometry at 12: the next one predicts through it
            assert stamped.gyro(at(12), 0.41, 1e-5)
            continue
        if k % 2 == 0 and k > 0:  # the gyro rate first: it waits for its step
            assert stamped.gyro(at(k, 300_000), 0.4, 1e-5)
        assert stamped.odometry(at(k, -150_000 if k else 0), tw, tv)  # the first: the epoch
        if k % 2 == 1:  # after its odometry: back at the period's start
            assert stamped.gyro(at(k), 0.4, 1e-5)
        if k == 18:
            assert stamped.pose_fix(at(15), [1.5, 2.0, 0.6], [1e-3] * 3)
    assert not stamped.gyro(at(0), 0.4, 1e-5)  # its period starts before the filter does
    for k in range(1, 21):  # the period ending at k: fused at step k - 1
        if k != 12:
            direct.update_twist(tw[None], tv[None])
        direct.update_gyro([0.41 if k == 12 else 0.4], 1e-5)
        direct.predict()
        if k == 18:
            direct.update_pose([0], [15], [[1.5, 2.0, 0.6]], [[1e-3] * 3])
    assert not stamped.gyro(at(5), 0.4, 1e-5)  # older than the history
    assert not stamped.odometry(at(20), tw, tv)  # a step already reached
    assert stamped.counts['gyro_late'] == 2 and stamped.counts['odom_late'] == 1
    assert stamped.counts['before_start'] == 1 and stamped.stamp_ns == at(20)
    # independent linear updates commute: the orders differ, the estimates agree
    np.testing.assert_allclose(stamped.ekf.state, direct.state, rtol=0, atol=1e-10)
    np.testing.assert_allclose(stamped.ekf.covariance, direct.covariance, rtol=0, atol=1e-10)
    stamped.set_pose([0.0, 0.0, 0.0], [1e-4] * 3)
    np.testing.assert_allclose(stamped.ekf.state, 0.0)


def test_stamped_ekf_starts_again_after_a_time_jump():
    period = 20_000_000
    st = StampedEkf(period, history_steps=5, initial_pose=(1.0, 0.0, 0.0), max_gap_steps=50)
    for k in range(30):
        assert st.odometry(k * period, [0.5, 0.0, 0.0], [1e-6] * 3)
    assert st.ekf.state[0, 0] > 1.25
    # back past the history (the simulator started again): from the initial pose
    assert st.odometry(3 * period, [0.0, 0.0, 0.0], [1e-6] * 3)
    assert st.counts['restarts'] == 1 and st.stamp_ns == 3 * period
    np.testing.assert_allclose(st.ekf.state[0], [1.0, 0.0, 0.0, 0.0, 0.0, 0.0], atol=1e-9)
    assert not st.odometry(2 * period, [0.0, 0.0, 0.0], [1e-6] * 3)  # within it: late
    assert st.counts['odom_late'] == 1
    # far ahead: at rest where it is, without predicting through the gap
    assert st.odometry(3 * period, [0.5, 0.0, 0.0], [1e-6] * 3) is False
    assert st.odometry(4 * period, [0.5, 0.0, 0.0], [1e-6] * 3)
    x = st.ekf.state[0, 0]
    assert st.odometry(55 * period, [0.0, 0.0, 0.0], [1e-6] * 3)
    assert st.counts['restarts'] == 2 and st.stamp_ns == 55 * period
    assert abs(st.ekf.state[0, 0] - x) < 0.02


def test_map_to_odom_composes_back_to_the_estimate():
    map_base, odom_base = np.array([3.0, -1.0, 2.5]), np.array([0.4, 0.7, -2.9])
    m2o = map_to_odom(map_base, odom_base)
    back = compose(m2o, odom_base)
    np.testing.assert_allclose(back[:2], map_base[:2], atol=1e-12)
    assert abs(wrap_angle(back[2] - map_base[2])) < 1e-12
    np.testing.assert_allclose(map_to_odom(odom_base, odom_base), 0.0, atol=1e-12)
