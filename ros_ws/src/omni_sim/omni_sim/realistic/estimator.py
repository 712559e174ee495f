"""The planar EKF of N robots at once (ROS-free): `PlanarEkf`.

The prediction and the updates of all robots are compiled kernels (numba, a loop over the
robots); beside them, `reference_predict` and `reference_update` are the textbook numpy
forms (``F P F^T``, the joint gain and the Joseph form) that the tests compare them with.

**State** of each robot (7 values): ``x, y`` (m, world frame), ``phi`` (rad, in
[-pi, pi)), ``vx, vy`` (m/s, robot frame), ``omega`` (rad/s) and ``b`` (rad/s, the gyro's
yaw-rate bias). Covariance ``P`` (N, 7, 7).

**Motion model** (one control period ``dt``; robot_localization's omnidirectional model
without accelerations): the body velocity is held constant, so the robot moves along the
arc of the SE(2) exponential, integrated exactly::

    a = omega dt / 2
    [x, y] += dt sinc(a) R(phi + a) [vx, vy]      (sinc(a) = sin(a) / a)
    phi += omega dt;  vx, vy, omega, b unchanged

(the midpoint heading times sinc is the exact arc: a constant twist drives an exact
circle). ``F`` is the Jacobian of this map, and ``P = F P F^T + Q dt`` with ``Q``
diagonal, the squares of `EkfConfig`'s noise densities: a random walk of the pose, white
accelerations of ``vx, vy`` and ``omega`` and the bias's random walk.

**Measurements** (linear, with independent noises: fused as scalar updates in turn,
equal to the joint update; ``P`` kept exactly symmetric; variances below
`EkfConfig.min_variance` are raised to it, as robot_localization does):

* `PlanarEkf.update_twist`: wheel odometry's body twist ``vx, vy, omega``;
* `PlanarEkf.update_gyro`: the gyro's yaw rate ``omega + b``;
* `PlanarEkf.update_pose`: an absolute pose fix ``x, y, phi`` (heading innovation wrapped
  to [-pi, pi)), possibly **delayed**: stamped with the control step at which it was
  true. The filter keeps the last ``history_steps`` steps (the state and covariance at the
  end of each, and every update and reset applied in it), rewinds the robots concerned to
  the end of the fix's step, applies the fix there and replays the later steps'
  predictions and updates: the result equals that of a filter that got the fix on time
  (exactly, up to rounding). Robots with the same lag are replayed together. A fix older
  than the history, or than the robot's last `PlanarEkf.reset`, is dropped and counted
  (`PlanarEkf.dropped_fixes`).

Each update has a Mahalanobis gate (`EkfConfig.twist_gate` and the others: a chi-square
threshold on ``d^2 = nu^T S^-1 nu``, off by default); a rejected measurement is counted in
`PlanarEkf.rejected` (when first applied: a replay does not count again).

`StampedEkf` drives one robot's filter from stamped messages on the simulator's time grid
(``epoch + k * period``), for the ``estimator_node``.
"""

from __future__ import annotations

import copy
import dataclasses
import math
from collections.abc import Sequence
from dataclasses import dataclass, field
from typing import Any, NamedTuple

import numba
import numpy as np

#: State indices.
X, Y, PHI, VX, VY, OMEGA, BIAS = range(7)
N_STATES = 7
INF = math.inf

_TWIST_H = np.eye(N_STATES)[[VX, VY, OMEGA]]
_GYRO_H = np.zeros((1, N_STATES))
_GYRO_H[0, OMEGA] = _GYRO_H[0, BIAS] = 1.0
_POSE_H = np.eye(N_STATES)[[X, Y, PHI]]
_EYE = np.eye(N_STATES)
_DIAG = np.arange(N_STATES)


def _doc(default: float, doc: str) -> Any:
    return field(default=default, metadata={'doc': doc})


@dataclass(frozen=True)
class EkfConfig:
    """The filter's noises, initial uncertainty and gates (each field's ``doc`` metadata is
    its one-line description, with its unit; the node declares its parameters from them).

    The defaults are the first values, set by hand from the sensors' figures, with no
    model error. A setting tuned on training draws (``python -m studies.tune_estimator``,
    ``studies/results/tune_estimator/``) is off the truth by less with the tuned PID in the
    loop, and makes the default MPC unstable on the paper base: it is not the default
    (docs/realism.md, "The estimator").
    """

    position_noise: float = _doc(
        0.01, 'random walk of x and y, m/sqrt(s) (Q = value^2 per s)')
    heading_noise: float = _doc(0.01, 'random walk of phi, rad/sqrt(s)')
    accel_noise: float = _doc(
        0.5, 'white acceleration of vx and vy, m/s^2/sqrt(Hz) (= m/s/sqrt(s))')
    angular_accel_noise: float = _doc(
        1.0, 'white angular acceleration, rad/s^2/sqrt(Hz) (= rad/s/sqrt(s))')
    bias_walk: float = _doc(1e-4, "random walk of the gyro's bias, rad/s/sqrt(s)")
    twist_linear_noise: float = _doc(
        0.0, "odometry's model error on vx and vy, m/s (1 sigma): added in quadrature to "
             "each twist's own variance, which knows the encoders' quantisation but not the "
             "wheels' slip")
    twist_angular_noise: float = _doc(
        0.0, "odometry's model error on omega, rad/s (1 sigma), as twist_linear_noise "
             "(large: the yaw rate comes from the gyro, as robot_localization's "
             'odom0_config without vyaw)')
    initial_position_std: float = _doc(0.01, 'standard deviation of x and y at a reset, m')
    initial_heading_std: float = _doc(0.01, 'standard deviation of phi at a reset, rad')
    initial_velocity_std: float = _doc(
        0.05, 'standard deviation of vx and vy at a reset (at rest), m/s')
    initial_omega_std: float = _doc(
        0.05, 'standard deviation of omega at a reset (at rest), rad/s')
    initial_bias_std: float = _doc(0.01, "standard deviation of the gyro's bias at a reset, "
                                         'rad/s')
    min_variance: float = _doc(
        1e-9, 'measurement variances below this are raised to it (robot_localization: '
              '1e-9), units of the measurement squared')
    twist_gate: float = _doc(
        INF, 'Mahalanobis gate of a twist, chi-square threshold on d^2 (3 DoF; inf: off)')
    gyro_gate: float = _doc(INF, 'Mahalanobis gate of a gyro rate, chi-square on d^2 '
                                 '(1 DoF; inf: off)')
    pose_gate: float = _doc(INF, 'Mahalanobis gate of a pose fix, chi-square on d^2 '
                                 '(3 DoF; inf: off)')

    def __post_init__(self) -> None:
        for f in dataclasses.fields(self):
            value = getattr(self, f.name)
            if isinstance(value, bool) or not isinstance(value, (int, float)):
                raise ValueError(f'{f.name} must be a number, got {value!r}')
            if math.isnan(value) or value < 0.0:
                raise ValueError(f'{f.name} must be >= 0, got {value!r}')
            if f.name.endswith('_gate'):
                if value <= 0.0:
                    raise ValueError(f'{f.name} must be positive (inf: off), got {value!r}')
            elif not math.isfinite(value):
                raise ValueError(f'{f.name} must be finite, got {value!r}')
        if self.min_variance <= 0.0:
            raise ValueError(f'min_variance must be positive, got {self.min_variance!r}')

    def process_noise(self) -> np.ndarray:
        """The diagonal of ``Q`` (7,): the variance each state gains per second."""
        return np.array([self.position_noise, self.position_noise, self.heading_noise,
                         self.accel_noise, self.accel_noise, self.angular_accel_noise,
                         self.bias_walk]) ** 2

    def twist_model_variance(self) -> np.ndarray:
        """Odometry's model error (3,): the variance added to each twist's ``vx, vy,
        omega``."""
        return np.array([self.twist_linear_noise, self.twist_linear_noise,
                         self.twist_angular_noise]) ** 2

    def initial_variance(self) -> np.ndarray:
        """The diagonal of ``P`` (7,) at a reset."""
        return np.array([self.initial_position_std, self.initial_position_std,
                         self.initial_heading_std, self.initial_velocity_std,
                         self.initial_velocity_std, self.initial_omega_std,
                         self.initial_bias_std]) ** 2


class PoseFixes(NamedTuple):
    """Pose fixes for `PlanarEkf.step` (M fixes): robot index (M,) int, the control step
    each was true at (M,) int, ``x, y, phi`` (M, 3) (m, m, rad) and their variances
    (M, 3) (m^2, m^2, rad^2)."""

    robots: Any
    stamp_steps: Any
    poses: Any
    variances: Any


def wrap_angle(a: Any) -> Any:
    """Angle(s) wrapped to [-pi, pi) (rad)."""
    return (np.asarray(a) + math.pi) % (2.0 * math.pi) - math.pi


# --- the model in numpy: the textbook references of the compiled kernels below -----------

def _sinc_and_derivative(a: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """``sin(a) / a`` and its derivative, with their series near 0."""
    small = np.abs(a) < 1e-4
    safe = np.where(small, 1.0, a)
    s = np.where(small, 1.0 - a * a / 6.0, np.sin(safe) / safe)
    ds = np.where(small, -a / 3.0 + a ** 3 / 30.0,
                  (safe * np.cos(safe) - np.sin(safe)) / (safe * safe))
    return s, ds


def _motion(x: np.ndarray, dt: float) -> tuple[np.ndarray, tuple[np.ndarray, ...]]:
    """The states after one period and the non-trivial entries of the Jacobian ``F``:
    ``d(x, y)/d(phi, vx, vy, omega)`` (8 arrays (M,), row x then row y)."""
    phi, vx, vy, om = x[:, PHI], x[:, VX], x[:, VY], x[:, OMEGA]
    a = 0.5 * om * dt
    s, ds = _sinc_and_derivative(a)
    m = phi + a
    cm, sm = np.cos(m), np.sin(m)
    rx, ry = cm * vx - sm * vy, sm * vx + cm * vy  # R(phi + a) [vx, vy]
    dx, dy = dt * s * rx, dt * s * ry
    out = x.copy()
    out[:, X] += dx
    out[:, Y] += dy
    out[:, PHI] = wrap_angle(phi + om * dt)
    ds_c, ds_s, half = dt * s * cm, dt * s * sm, 0.5 * dt * dt
    terms = (-dy, ds_c, -ds_s, half * (ds * rx - s * ry),
             dx, ds_s, ds_c, half * (ds * ry + s * rx))
    return out, terms


def motion(x: np.ndarray, dt: float) -> np.ndarray:
    """The states (M, 7) one period ``dt`` (s) after the states ``x`` (M, 7) (the motion
    model of the module docstring, noise-free)."""
    return _motion(np.asarray(x, dtype=np.float64), dt)[0]


def motion_jacobian(x: np.ndarray, dt: float) -> np.ndarray:
    """``F`` (M, 7, 7): the Jacobian of one period of the motion model at states ``x``."""
    _, t = _motion(x, dt)
    F = np.broadcast_to(_EYE, (x.shape[0], N_STATES, N_STATES)).copy()
    F[:, X, PHI], F[:, X, VX], F[:, X, VY], F[:, X, OMEGA] = t[:4]
    F[:, Y, PHI], F[:, Y, VX], F[:, Y, VY], F[:, Y, OMEGA] = t[4:]
    F[:, PHI, OMEGA] = dt
    return F


def reference_predict(x: np.ndarray, P: np.ndarray, dt: float,
                      q: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """`predict_arrays` by the textbook: ``F P F^T + Q dt`` with full matrix products."""
    out, _ = _motion(x, dt)
    F = motion_jacobian(x, dt)
    Pn = F @ P @ F.transpose(0, 2, 1)
    Pn[:, _DIAG, _DIAG] += q * dt
    return out, 0.5 * (Pn + Pn.transpose(0, 2, 1))


def reference_update(x: np.ndarray, P: np.ndarray, H: np.ndarray, z: np.ndarray,
                     variance: np.ndarray, gate: float = INF, angle: int | None = None
                     ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """`update_arrays` by the textbook, for a measurement matrix ``H`` (m, 7): the joint
    gain ``K = P H^T S^-1`` and the Joseph form ``(I - K H) P (I - K H)^T + K R K^T``."""
    nu = z - x @ H.T
    if angle is not None:
        nu[:, angle] = wrap_angle(nu[:, angle])
    PHt = P @ H.T
    S = H @ PHt + variance[:, :, None] * np.eye(H.shape[0])
    K = np.linalg.solve(S, PHt.transpose(0, 2, 1)).transpose(0, 2, 1)
    d2 = np.einsum('mi,mi->m', nu, np.linalg.solve(S, nu[:, :, None])[:, :, 0])
    A = _EYE - K @ H
    Pn = A @ P @ A.transpose(0, 2, 1) + (K * variance[:, None, :]) @ K.transpose(0, 2, 1)
    xn = x + np.einsum('mij,mj->mi', K, nu)
    Pn = 0.5 * (Pn + Pn.transpose(0, 2, 1))
    if angle is not None:
        xn[:, PHI] = wrap_angle(xn[:, PHI])
    rejected = d2 >= gate
    xn[rejected], Pn[rejected] = x[rejected], P[rejected]
    return xn, Pn, rejected


#: Per measurement: the states each component measures (the sum of a row's indices,
#: -1: none), its matrix ``H`` (m, 7) for `reference_update`, and the component whose
#: innovation is an angle.
MEASUREMENTS = {
    'twist': (np.array([[VX, -1], [VY, -1], [OMEGA, -1]]), _TWIST_H, None),
    'gyro': (np.array([[OMEGA, BIAS]]), _GYRO_H, None),
    'pose': (np.array([[X, -1], [Y, -1], [PHI, -1]]), _POSE_H, 2),
}


# --- the compiled kernels (numba; the textbook numpy forms above are their references) ---

@numba.njit(cache=True, inline='always')
def _wrap(a: float) -> float:
    return (a + math.pi) % (2.0 * math.pi) - math.pi


@numba.njit(cache=True)
def _predict_kernel(x: np.ndarray, P: np.ndarray, dt: float, q: np.ndarray) -> None:
    """`reference_predict` in place, robot by robot, ``F P F^T`` from ``F``'s few
    non-trivial entries (rows x, y and phi)."""
    G = np.empty((N_STATES, N_STATES))
    for n in range(x.shape[0]):
        phi, vx, vy, om = x[n, PHI], x[n, VX], x[n, VY], x[n, OMEGA]
        a = 0.5 * om * dt
        if abs(a) < 1e-4:
            s, ds = 1.0 - a * a / 6.0, -a / 3.0 + a * a * a / 30.0
        else:
            s = math.sin(a) / a
            ds = (math.cos(a) - s) / a
        cm, sm = math.cos(phi + a), math.sin(phi + a)
        rx, ry = cm * vx - sm * vy, sm * vx + cm * vy
        dx, dy = dt * s * rx, dt * s * ry
        x[n, X] += dx
        x[n, Y] += dy
        x[n, PHI] = _wrap(phi + om * dt)
        a0, a1, a2, a3 = -dy, dt * s * cm, -dt * s * sm, 0.5 * dt * dt * (ds * rx - s * ry)
        b0, b1, b2, b3 = dx, dt * s * sm, dt * s * cm, 0.5 * dt * dt * (ds * ry + s * rx)
        Pn = P[n]
        for j in range(N_STATES):  # G = F P
            G[X, j] = (Pn[X, j] + a0 * Pn[PHI, j] + a1 * Pn[VX, j] + a2 * Pn[VY, j]
                       + a3 * Pn[OMEGA, j])
            G[Y, j] = (Pn[Y, j] + b0 * Pn[PHI, j] + b1 * Pn[VX, j] + b2 * Pn[VY, j]
                       + b3 * Pn[OMEGA, j])
            G[PHI, j] = Pn[PHI, j] + dt * Pn[OMEGA, j]
            for i in range(VX, N_STATES):
                G[i, j] = Pn[i, j]
        for i in range(N_STATES):  # P = G F^T
            Pn[i, X] = (G[i, X] + a0 * G[i, PHI] + a1 * G[i, VX] + a2 * G[i, VY]
                        + a3 * G[i, OMEGA])
            Pn[i, Y] = (G[i, Y] + b0 * G[i, PHI] + b1 * G[i, VX] + b2 * G[i, VY]
                        + b3 * G[i, OMEGA])
            Pn[i, PHI] = G[i, PHI] + dt * G[i, OMEGA]
            for j in range(VX, N_STATES):
                Pn[i, j] = G[i, j]
        for i in range(N_STATES):
            Pn[i, i] += q[i] * dt
            for j in range(i):
                m = 0.5 * (Pn[i, j] + Pn[j, i])
                Pn[i, j] = m
                Pn[j, i] = m


@numba.njit(cache=True)
def _update_kernel(x: np.ndarray, P: np.ndarray, rows: np.ndarray, z: np.ndarray,
                   variance: np.ndarray, gate: float, angle: int, rejected: np.ndarray) -> None:
    """`reference_update` in place, robot by robot, as scalar updates in turn (equal to
    the joint update for independent noises; ``d^2`` is the sum of the scalar ones):
    component j measures ``x[rows[j, 0]]`` plus ``x[rows[j, 1]]`` if that is >= 0; the
    innovation of component ``angle`` (-1: none; a single state) is wrapped against the
    prior, as in the joint update."""
    m = rows.shape[0]
    Ph = np.empty(N_STATES)
    x0 = np.empty(N_STATES)
    P0 = np.empty((N_STATES, N_STATES))
    for n in range(x.shape[0]):
        xn, Pn = x[n], P[n]
        x0[:] = xn
        P0[:, :] = Pn
        d2 = 0.0
        za = 0.0
        if angle >= 0:  # the angle measured as near the prior as it is (wrapped once)
            za = xn[rows[angle, 0]] + _wrap(z[n, angle] - xn[rows[angle, 0]])
        for j in range(m):
            i0, i1 = rows[j, 0], rows[j, 1]
            pred = xn[i0]
            for i in range(N_STATES):
                Ph[i] = Pn[i, i0]
            if i1 >= 0:
                pred += xn[i1]
                for i in range(N_STATES):
                    Ph[i] += Pn[i, i1]
            S = Ph[i0] + (Ph[i1] if i1 >= 0 else 0.0) + variance[n, j]
            nu = (za if j == angle else z[n, j]) - pred
            d2 += nu * nu / S
            for i in range(N_STATES):
                k = Ph[i] / S
                xn[i] += k * nu
                for c in range(N_STATES):
                    Pn[i, c] -= k * Ph[c]
        if d2 >= gate:
            rejected[n] = True
            xn[:] = x0
            Pn[:, :] = P0
            continue
        rejected[n] = False
        if angle >= 0:
            xn[PHI] = _wrap(xn[PHI])
        for i in range(N_STATES):
            for c in range(i):
                v = 0.5 * (Pn[i, c] + Pn[c, i])
                Pn[i, c] = v
                Pn[c, i] = v


def predict_arrays(x: np.ndarray, P: np.ndarray, dt: float,
                   q: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """One period of the motion model (module docstring) for states ``x`` (M, 7) and
    covariances ``P`` (M, 7, 7) with ``Q``'s diagonal ``q`` (7,), compiled; new arrays
    (`reference_predict` is the textbook form)."""
    x, P = np.array(x, dtype=np.float64), np.array(P, dtype=np.float64)
    _predict_kernel(x, P, float(dt), np.asarray(q, dtype=np.float64))
    return x, P


def update_arrays(x: np.ndarray, P: np.ndarray, kind: str, z: np.ndarray,
                  variance: np.ndarray, gate: float = INF
                  ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """The update of states ``x`` (M, 7), covariances ``P`` (M, 7, 7) with measurements
    ``z`` (M, m) of ``kind`` (`MEASUREMENTS`) and their variances (M, m), compiled; new
    arrays and the mask (M,) of robots whose ``d^2`` reached ``gate`` (they keep their
    state). `reference_update` is the textbook form."""
    x, P = np.array(x, dtype=np.float64), np.array(P, dtype=np.float64)
    rejected = np.zeros(x.shape[0], dtype=np.bool_)
    rows, _, angle = MEASUREMENTS[kind]
    _update_kernel(x, P, rows, np.asarray(z, dtype=np.float64),
                   np.asarray(variance, dtype=np.float64), float(gate),
                   -1 if angle is None else angle, rejected)
    return x, P, rejected


# --- input checks ------------------------------------------------------------------------

def _floats(name: str, value: Any, shape: tuple[int, ...], *, variance: bool = False,
            where: np.ndarray | None = None) -> np.ndarray:
    """``value`` as float64 of ``shape`` (broadcast), finite (and >= 0 for a variance) in
    the rows ``where`` selects (all: None); ValueError naming ``name`` otherwise."""
    if isinstance(value, np.ndarray) and value.dtype == np.float64 and value.shape == shape:
        arr = value
    else:
        try:
            arr = np.asarray(value, dtype=np.float64)
            arr = np.broadcast_to(arr, shape) if arr.shape != shape else arr
        except (TypeError, ValueError):
            raise ValueError(f'{name}: expected an array of shape {shape}, got '
                             f'{np.shape(value)}') from None
    used = arr if where is None else arr[where]
    if not np.isfinite(used).all():
        raise ValueError(f'{name}: values must be finite')
    if variance and (used < 0.0).any():
        raise ValueError(f'{name}: variances must be >= 0')
    return arr


def _ints(name: str, value: Any, n: int | None = None) -> np.ndarray:
    arr = np.asarray(value)
    if arr.ndim == 0:
        arr = arr[None]
    if arr.ndim != 1 or (arr.size and not np.issubdtype(arr.dtype, np.integer)):
        raise ValueError(f'{name}: expected a 1-D array of integers, got {arr.dtype} '
                         f'{arr.shape}')
    if n is not None and arr.shape[0] != n:
        raise ValueError(f'{name}: expected {n} values, got {arr.shape[0]}')
    return arr.astype(np.int64)


class _Op(NamedTuple):
    """One logged update or reset of a step: its kind, the robots (sorted, unique) and
    its data for those robots."""

    kind: str  # 'twist', 'gyro', 'pose' or 'reset'
    robots: np.ndarray
    z: np.ndarray
    variance: np.ndarray | None


class PlanarEkf:
    """The EKF of ``n_robots`` planar robots (module docstring).

    :param n_robots: number of robots N (>= 1).
    :param dt: control period, s: `predict` advances this much.
    :param config: noises, initial uncertainty, gates.
    :param history_steps: how many past control steps a delayed pose fix can reach back
        (0: none; a fix must then be for the current step).

    The filter starts at step 0 with every robot at rest at the origin (`reset`).
    ``step_index`` counts the `predict` calls. Counters: ``dropped_fixes`` and
    ``rejected`` (per measurement kind).
    """

    def __init__(self, n_robots: int, dt: float, config: EkfConfig | None = None,
                 history_steps: int = 25) -> None:
        if isinstance(n_robots, bool) or not isinstance(n_robots, (int, np.integer)) \
                or n_robots < 1:
            raise ValueError(f'n_robots: must be an integer >= 1, got {n_robots!r}')
        if not (isinstance(dt, (int, float)) and math.isfinite(dt) and dt > 0.0):
            raise ValueError(f'dt: must be a positive number of seconds, got {dt!r}')
        if isinstance(history_steps, bool) or not isinstance(history_steps, (int, np.integer)) \
                or history_steps < 0:
            raise ValueError(f'history_steps: must be an integer >= 0, got {history_steps!r}')
        self.n_robots, self.dt, self.history_steps = int(n_robots), float(dt), int(history_steps)
        self.config = config if config is not None else EkfConfig()
        self._q = self.config.process_noise()
        self._twist_var = self.config.twist_model_variance()
        n, h = self.n_robots, self.history_steps
        self.step_index = 0
        self._x = np.zeros((n, N_STATES))
        self._P = np.zeros((n, N_STATES, N_STATES))
        self._hist_x = np.zeros((h, n, N_STATES))     # the end of step k at k % h
        self._hist_P = np.zeros((h, n, N_STATES, N_STATES))
        self._ops: dict[int, list[_Op]] = {0: []}
        self._reset_step = np.zeros(n, dtype=np.int64)
        self.dropped_fixes = 0
        self.rejected = {'twist': 0, 'gyro': 0, 'pose': 0}
        self._all = np.arange(n)
        self._set_rest(self._all, np.zeros((n, 3)), None)
        self._ops[0].clear()

    # --- the estimate --------------------------------------------------------------------

    @property
    def state(self) -> np.ndarray:
        """(N, 6) ``x, y, phi, vx, vy, omega`` (m, m, rad, m/s, m/s, rad/s); a copy."""
        return self._x[:, :6].copy()

    @property
    def bias(self) -> np.ndarray:
        """(N,) the gyro's bias estimate, rad/s."""
        return self._x[:, BIAS].copy()

    @property
    def covariance(self) -> np.ndarray:
        """(N, 7, 7) the covariance of ``x, y, phi, vx, vy, omega, b``; a copy."""
        return self._P.copy()

    @property
    def pose_covariance(self) -> np.ndarray:
        """(N, 3, 3) the covariance of ``x, y, phi`` (world frame)."""
        return self._P[:, :3, :3].copy()

    @property
    def twist_covariance(self) -> np.ndarray:
        """(N, 3, 3) the covariance of ``vx, vy, omega`` (robot frame)."""
        return self._P[:, 3:6, 3:6].copy()

    # --- prediction and updates ------------------------------------------------------------

    def predict(self) -> None:
        """Advance every robot one control period ``dt``; the step just ended goes into the
        history."""
        k, h = self.step_index, self.history_steps
        if h:
            self._hist_x[k % h] = self._x
            self._hist_P[k % h] = self._P
        self._ops.pop(k - h, None)
        self.step_index = k + 1
        self._ops[k + 1] = []
        _predict_kernel(self._x, self._P, self.dt, self._q)

    def update_twist(self, twist: Any, variance: Any, mask: Any = None,
                     model_error: bool = True) -> None:
        """Fuse wheel odometry's body twist.

        :param twist: (N, 3) ``vx, vy, omega`` (m/s, m/s, rad/s), robot frame.
        :param variance: (N, 3) their variances (broadcast: (3,) or a scalar).
        :param mask: (N,) bool, the robots that have a measurement (None: all); the values
            of the others are not read.
        :param model_error: add odometry's model error (`EkfConfig.twist_linear_noise`
            and ``twist_angular_noise``) to ``variance``; False for a twist known as given
            (a start at a stated velocity).
        :raises ValueError: bad shapes, non-finite values or negative variances.
        """
        robots = self._mask('mask', mask)
        z = _floats('twist', twist, (self.n_robots, 3), where=robots)
        var = _floats('variance', variance, (self.n_robots, 3), variance=True, where=robots)
        var = var[robots] + self._twist_var if model_error else var[robots].copy()
        self._live(_Op('twist', robots, z[robots].copy(), var))

    def update_gyro(self, rate: Any, variance: Any, mask: Any = None,
                    step: int | None = None) -> None:
        """Fuse the gyro's yaw rate, which measures ``omega + b``.

        :param rate: (N,) rad/s.
        :param variance: (N,) (rad/s)^2 (broadcast: a scalar).
        :param mask: as `update_twist`.
        :param step: the control step to fuse it at (None: the current one); a past step
            within the history is reached by rewinding and replaying, as a delayed fix is
            (after that step's other updates). The robots reset since are left out.
        :raises ValueError: as `update_twist`, and for a step after the current one or
            older than the history.
        """
        robots = self._mask('mask', mask)
        z = _floats('rate', rate, (self.n_robots,), where=robots)
        var = _floats('variance', variance, (self.n_robots,), variance=True, where=robots)
        if step is None or step == self.step_index:
            self._live(_Op('gyro', robots, z[robots, None].copy(), var[robots, None].copy()))
            return
        if not self.step_index - self.history_steps <= step < self.step_index:
            raise ValueError(f'step: {step} is not in the history (steps '
                             f'{self.step_index - self.history_steps} to {self.step_index})')
        robots = robots[self._reset_step[robots] <= step]
        if robots.size:
            self._rewind(int(step), _Op('gyro', robots, z[robots, None].copy(),
                                        var[robots, None].copy()))

    def update_pose(self, robots: Any, stamp_step: Any, pose: Any, variance: Any) -> None:
        """Fuse absolute pose fixes, each true at control step ``stamp_step`` (at most the
        current `step_index`; an older one is applied through the history, module
        docstring). A fix older than the history or than its robot's last reset is dropped
        and counted in ``dropped_fixes``. Several fixes for one robot and step are applied
        in their order.

        :param robots: (M,) robot indices.
        :param stamp_step: (M,) control steps (broadcast: a scalar).
        :param pose: (M, 3) ``x, y, phi`` (m, m, rad), world frame.
        :param variance: (M, 3) their variances (m^2, m^2, rad^2).
        :raises ValueError: bad shapes, indices or values, or a step after the current.
        """
        robots = _ints('robots', robots)
        m = robots.shape[0]
        if m and (robots.min() < 0 or robots.max() >= self.n_robots):
            raise ValueError(f'robots: indices must be in [0, {self.n_robots}), got '
                             f'{robots.min()}..{robots.max()}')
        steps = _ints('stamp_step', np.broadcast_to(np.asarray(stamp_step), (m,))
                      if np.ndim(stamp_step) == 0 else stamp_step, m)
        if m and steps.max() > self.step_index:
            raise ValueError(f'stamp_step: {steps.max()} is after the current step '
                             f'{self.step_index}')
        z = _floats('pose', pose, (m, 3))
        var = _floats('variance', variance, (m, 3), variance=True)
        oldest = self.step_index - self.history_steps
        keep = (steps >= oldest) & (steps >= self._reset_step[robots])
        self.dropped_fixes += int(m - keep.sum())
        robots, steps, z, var = robots[keep], steps[keep], z[keep], var[keep]
        for s in np.unique(steps):
            at = np.flatnonzero(steps == s)
            while at.size:  # rounds of distinct robots, in the order given
                _, first = np.unique(robots[at], return_index=True)
                take = at[np.sort(first)]
                at = np.setdiff1d(at, take, assume_unique=True)
                order = take[np.argsort(robots[take], kind='stable')]
                op = _Op('pose', robots[order], z[order].copy(), var[order].copy())
                if s == self.step_index:
                    self._live(op)
                else:
                    self._rewind(int(s), op)

    def reset(self, pose: Any, indices: Any = None, pose_variance: Any = None) -> None:
        """Put robots at rest at ``pose``, with the config's initial covariance.

        :param pose: (n, 3) or (3,) ``x, y, phi`` (m, m, rad).
        :param indices: (n,) robot indices (None: all robots).
        :param pose_variance: (n, 3) or (3,) variances of the pose instead of the config's
            (m^2, m^2, rad^2; raised to ``min_variance``); None: the config's.
        :raises ValueError: bad shapes, indices or values.
        """
        robots = self._all if indices is None else np.unique(_ints('indices', indices))
        if robots.size and (robots.min() < 0 or robots.max() >= self.n_robots):
            raise ValueError(f'indices: must be in [0, {self.n_robots})')
        if indices is not None and len(robots) != np.size(indices):
            raise ValueError('indices: must be distinct')
        n = robots.shape[0]
        order = np.argsort(_ints('indices', indices), kind='stable') if indices is not None \
            else slice(None)
        p = _floats('pose', pose, (n, 3))[order].copy()
        var = None if pose_variance is None else \
            _floats('pose_variance', pose_variance, (n, 3), variance=True)[order].copy()
        self._set_rest(robots, p, var)

    def step(self, predict: bool = True, twist: Any = None, twist_var: Any = None,
             gyro: Any = None, gyro_var: Any = None, fixes: PoseFixes | None = None,
             twist_mask: Any = None, gyro_mask: Any = None) -> np.ndarray:
        """One control period: `predict` (if ``predict``), then `update_twist`,
        `update_gyro` and `update_pose` with what is given (a measurement without its
        variance raises ValueError). Returns `state`."""
        for name, value, var in (('twist', twist, twist_var), ('gyro', gyro, gyro_var)):
            if value is not None and var is None:
                raise ValueError(f'{name}_var: the variance of {name} is needed')
        if predict:
            self.predict()
        if twist is not None:
            self.update_twist(twist, twist_var, twist_mask)
        if gyro is not None:
            self.update_gyro(gyro, gyro_var, gyro_mask)
        if fixes is not None:
            self.update_pose(*fixes)
        return self.state

    # --- resuming ------------------------------------------------------------------------

    def state_dict(self) -> dict[str, Any]:
        """Everything needed to resume the filter exactly (arrays copied)."""
        return copy.deepcopy({
            'n_robots': self.n_robots, 'dt': self.dt, 'history_steps': self.history_steps,
            'config': dataclasses.asdict(self.config), 'step_index': self.step_index,
            'x': self._x, 'P': self._P, 'hist_x': self._hist_x, 'hist_P': self._hist_P,
            'ops': {k: [tuple(op) for op in ops] for k, ops in self._ops.items()},
            'reset_step': self._reset_step, 'dropped_fixes': self.dropped_fixes,
            'rejected': self.rejected})

    def load_state_dict(self, state: dict[str, Any]) -> None:
        """Resume from `state_dict`'s output.

        :raises ValueError: when it is for another number of robots, period or history.
        """
        for key in ('n_robots', 'dt', 'history_steps'):
            if state.get(key) != getattr(self, key):
                raise ValueError(f'state_dict: {key} is {state.get(key)!r}, this filter has '
                                 f'{getattr(self, key)!r}')
        state = copy.deepcopy(state)
        self.config = EkfConfig(**state['config'])
        self._q = self.config.process_noise()
        self._twist_var = self.config.twist_model_variance()
        self.step_index = int(state['step_index'])
        self._x, self._P = state['x'], state['P']
        self._hist_x, self._hist_P = state['hist_x'], state['hist_P']
        self._ops = {int(k): [_Op(*op) for op in ops] for k, ops in state['ops'].items()}
        self._reset_step = state['reset_step']
        self.dropped_fixes, self.rejected = int(state['dropped_fixes']), state['rejected']

    # --- internals -----------------------------------------------------------------------

    def _mask(self, name: str, mask: Any) -> np.ndarray:
        if mask is None:
            return self._all
        m = np.asarray(mask)
        if m.shape != (self.n_robots,) or m.dtype != np.bool_:
            raise ValueError(f'{name}: expected ({self.n_robots},) booleans, got {m.dtype} '
                             f'{m.shape}')
        return np.flatnonzero(m)

    def _set_rest(self, robots: np.ndarray, pose: np.ndarray,
                  pose_variance: np.ndarray | None) -> None:
        op = _Op('reset', robots, pose, pose_variance)
        self._live(op)
        self._reset_step[robots] = self.step_index

    def _live(self, op: _Op) -> None:
        """Apply ``op`` to the current state and log it in the current step."""
        if op.robots.size == 0:
            return
        if op.robots.size == self.n_robots:  # all robots (sorted, distinct): in place
            self._apply(op, self._x, self._P, count=True)
        else:
            x, P = self._x[op.robots], self._P[op.robots]
            self._apply(op, x, P, count=True)
            self._x[op.robots], self._P[op.robots] = x, P
        self._ops[self.step_index].append(op)

    def _apply(self, op: _Op, x: np.ndarray, P: np.ndarray, count: bool = False) -> None:
        """Apply ``op`` in place to the states ``x`` and covariances ``P`` of its robots."""
        cfg = self.config
        if op.kind == 'reset':
            x[:] = 0.0
            x[:, :3] = op.z
            x[:, PHI] = wrap_angle(x[:, PHI])
            P[:] = 0.0
            P[:, _DIAG, _DIAG] = cfg.initial_variance()
            if op.variance is not None:
                P[:, _DIAG[:3], _DIAG[:3]] = np.maximum(op.variance, cfg.min_variance)
            return
        rows, _, angle = MEASUREMENTS[op.kind]
        rejected = np.zeros(x.shape[0], dtype=np.bool_)
        _update_kernel(x, P, rows, op.z, np.maximum(op.variance, cfg.min_variance),
                       getattr(cfg, f'{op.kind}_gate'), -1 if angle is None else angle,
                       rejected)
        if count:
            self.rejected[op.kind] += int(rejected.sum())

    def _rewind(self, s: int, op: _Op) -> None:
        """Apply the update ``op`` (pose fixes, a gyro rate) at the end of past step ``s``
        and replay the steps after it for its robots."""
        rows, h = op.robots, self.history_steps
        x, P = self._hist_x[s % h, rows], self._hist_P[s % h, rows]
        self._apply(op, x, P, count=True)
        self._ops[s].append(op)
        for k in range(s, self.step_index + 1):
            if k > s:
                _predict_kernel(x, P, self.dt, self._q)
                for logged in self._ops[k]:
                    _, at_rows, at_op = np.intersect1d(rows, logged.robots, assume_unique=True,
                                                       return_indices=True)
                    if at_rows.size == rows.size:  # all of them: in place
                        at_rows = slice(None)
                        part = logged if at_op.size == logged.robots.size else None
                    elif at_rows.size == 0:
                        continue
                    else:
                        part = None
                    if part is None:
                        part = _Op(logged.kind, logged.robots[at_op], logged.z[at_op],
                                   None if logged.variance is None else logged.variance[at_op])
                    if isinstance(at_rows, slice):
                        self._apply(part, x, P)
                    else:
                        xs, Ps = x[at_rows], P[at_rows]
                        self._apply(part, xs, Ps)
                        x[at_rows], P[at_rows] = xs, Ps
            if k < self.step_index:
                self._hist_x[k % h, rows], self._hist_P[k % h, rows] = x, P
        self._x[rows], self._P[rows] = x, P


# --- frames ------------------------------------------------------------------------------

def compose(a: Any, b: Any) -> np.ndarray:
    """The planar transform ``a * b`` of two poses ``x, y, phi`` (m, m, rad)."""
    ax, ay, ap = (float(v) for v in a[:3])
    bx, by, bp = (float(v) for v in b[:3])
    c, s = math.cos(ap), math.sin(ap)
    return np.array([ax + c * bx - s * by, ay + s * bx + c * by, float(wrap_angle(ap + bp))])


def inverse(a: Any) -> np.ndarray:
    """The inverse of the planar transform ``x, y, phi`` (m, m, rad)."""
    x, y, p = (float(v) for v in a[:3])
    c, s = math.cos(p), math.sin(p)
    return np.array([-c * x - s * y, s * x - c * y, float(wrap_angle(-p))])


def map_to_odom(map_base: Any, odom_base: Any) -> np.ndarray:
    """robot_localization's map -> odom transform: ``T(map->base) * T(odom->base)^-1``
    from the estimate in the map frame and the odometry's pose in the odom frame."""
    return compose(map_base, inverse(odom_base))


# --- one robot, stamped ------------------------------------------------------------------

class StampedEkf:
    """One robot's `PlanarEkf` fed by stamped measurements (integer ns) on the simulator's
    time grid ``epoch + k * period_ns``: the first odometry sets the epoch (step 0, where
    the robot starts at rest at ``initial_pose`` with ``initial_twist`` fused), a stamp
    maps to the nearest step.

    * `odometry` fuses its twist at the step before its own, then advances the filter to
      its step: wheel odometry's twist is the mean over the period that ends at its stamp
      (displacement over time), so fused at the period's start and predicted over it, it
      moves the estimate by what the robot moved (fused at its own step it would lag a
      period: a centimetre on a 0.5 m/s circle). A gap of several periods predicts through
      them; an odometry for a step already reached is dropped (``counts['odom_late']``).
    * `gyro` fuses a rate at the step before its own, like the odometry's twist (the
      simulated IMU gives the mean rate over the period; a rate sampled at the stamp
      lies within half a period of it): one for a step not reached yet waits for it (at
      most ``history_steps`` ahead, else dropped); one for a past step is put there
      through the history (older than the history: dropped, ``gyro_late``). Before the
      first odometry: dropped (``before_start``).
    * `pose_fix` is fused at its step (a past one through the history; a future one waits).
    * `set_pose` puts the robot at rest at a pose now (before the first odometry: it
      becomes the start pose).
    * Time jumps (``counts['restarts']``): an odometry more than ``history_steps`` before
      the last one (the simulator or a bag started again) starts the filter again from
      ``initial_pose`` with that stamp as the epoch; one more than ``max_gap_steps`` after
      the filter's step starts it again at rest at the current estimate.
    """

    def __init__(self, period_ns: int, config: EkfConfig | None = None,
                 history_steps: int = 25, initial_pose: Sequence[float] = (0.0, 0.0, 0.0),
                 initial_twist: Sequence[float] | None = None,
                 max_gap_steps: int = 250) -> None:
        if int(period_ns) <= 0:
            raise ValueError(f'period_ns: must be positive, got {period_ns!r}')
        if int(max_gap_steps) < 1:
            raise ValueError(f'max_gap_steps: must be >= 1, got {max_gap_steps!r}')
        self.period_ns, self.max_gap_steps = int(period_ns), int(max_gap_steps)
        self.ekf = PlanarEkf(1, self.period_ns * 1e-9, config, history_steps)
        self.initial_pose = _floats('initial_pose', initial_pose, (3,)).copy()
        self.initial_twist = None if initial_twist is None else \
            _floats('initial_twist', initial_twist, (3,)).copy()
        self._initial_variance: np.ndarray | None = None
        self.epoch_ns: int | None = None
        self._last_odom_step = -1
        self._pending: dict[int, list[tuple[str, np.ndarray, np.ndarray]]] = {}
        self.counts = {'odom': 0, 'odom_late': 0, 'gyro': 0, 'gyro_late': 0, 'fixes': 0,
                       'pending_dropped': 0, 'before_start': 0, 'set_pose': 0, 'restarts': 0}

    @property
    def initialized(self) -> bool:
        return self.epoch_ns is not None

    @property
    def stamp_ns(self) -> int:
        """The stamp of the filter's current step (ns)."""
        return (self.epoch_ns or 0) + self.ekf.step_index * self.period_ns

    def step_of(self, stamp_ns: int) -> int:
        """The control step nearest to ``stamp_ns`` (ns)."""
        return int(round((int(stamp_ns) - (self.epoch_ns or 0)) / self.period_ns))

    def odometry(self, stamp_ns: int, twist: Any, variance: Any) -> bool:
        """Advance to the stamp's step and fuse the twist ``vx, vy, omega`` (m/s, m/s,
        rad/s) with its variances; False (and nothing done) for a step already reached."""
        twist = _floats('twist', twist, (3,))
        variance = _floats('variance', variance, (3,), variance=True)
        if not self.initialized:
            self._start(stamp_ns, self.initial_pose, self._initial_variance,
                        self.initial_twist)
        k = self.step_of(stamp_ns)
        if k < self._last_odom_step - self.ekf.history_steps:
            self._start(stamp_ns, self.initial_pose, None, self.initial_twist, restart=True)
            k = self.ekf.step_index
        elif k - self.ekf.step_index > self.max_gap_steps:
            self._start(stamp_ns, self.ekf.state[0, :3], None, None, restart=True)
            k = self.ekf.step_index
        if k <= self._last_odom_step:
            self.counts['odom_late'] += 1
            return False
        while self.ekf.step_index < k - 1:
            self.ekf.predict()
            self._flush(self.ekf.step_index)
        if self.ekf.step_index == k - 1:  # the period's start (module docstring)
            self.ekf.update_twist(twist[None], variance[None])
        while self.ekf.step_index < k:
            self.ekf.predict()
            self._flush(self.ekf.step_index)
        self._last_odom_step = k
        self.counts['odom'] += 1
        return True

    def gyro(self, stamp_ns: int, rate: float, variance: float) -> bool:
        """Fuse a yaw rate (rad/s, variance (rad/s)^2) at its stamp's step (or later, when
        the filter gets there); False if dropped."""
        return self._at_step('gyro', stamp_ns, np.array([rate], dtype=float),
                             np.array([variance], dtype=float))

    def pose_fix(self, stamp_ns: int, pose: Any, variance: Any) -> bool:
        """Fuse a pose fix ``x, y, phi`` (m, m, rad) true at ``stamp_ns``; False if dropped
        (before the first odometry, or too far ahead), or counted in the filter's
        ``dropped_fixes`` (older than the history)."""
        return self._at_step('pose', stamp_ns, _floats('pose', pose, (3,)).copy(),
                             _floats('variance', variance, (3,), variance=True).copy())

    def set_pose(self, pose: Any, variance: Any = None) -> None:
        """robot_localization's set_pose: at rest at ``pose`` (m, m, rad) now, with the pose
        variances given (None: the config's); pending measurements are dropped."""
        pose = _floats('pose', pose, (3,)).copy()
        self.counts['set_pose'] += 1
        if not self.initialized:
            self.initial_pose, self.initial_twist = pose, None
            self._initial_variance = None if variance is None else \
                _floats('variance', variance, (3,), variance=True).copy()
            return
        self.counts['pending_dropped'] += sum(len(v) for v in self._pending.values())
        self._pending.clear()
        self.ekf.reset(pose, pose_variance=variance)

    def _start(self, stamp_ns: int, pose: np.ndarray, variance: np.ndarray | None,
               twist: np.ndarray | None, restart: bool = False) -> None:
        """The filter at rest at ``pose`` now, ``stamp_ns`` its current step's stamp."""
        self.epoch_ns = int(stamp_ns) - self.ekf.step_index * self.period_ns
        self.ekf.reset(pose, pose_variance=variance)
        if twist is not None:
            self.ekf.update_twist(twist[None], self.ekf.config.min_variance,
                                  model_error=False)
        self.counts['pending_dropped'] += sum(len(v) for v in self._pending.values())
        self._pending.clear()
        self._last_odom_step = self.ekf.step_index - 1
        self.counts['restarts'] += restart

    def _at_step(self, kind: str, stamp_ns: int, z: np.ndarray, var: np.ndarray) -> bool:
        if not self.initialized:
            self.counts['before_start'] += 1
            return False
        _floats(kind, z, z.shape)
        _floats('variance', var, var.shape, variance=True)
        k, now = self.step_of(stamp_ns), self.ekf.step_index
        if kind == 'gyro':  # the mean rate of the period ending at its stamp: its start
            k -= 1
        if k > now:
            if k - now > max(self.ekf.history_steps, 1):
                self.counts['pending_dropped'] += 1
                return False
            self._pending.setdefault(k, []).append((kind, z, var))
            return True
        if kind == 'gyro' and (k < now - self.ekf.history_steps or k < 0):
            self.counts['gyro_late'] += 1
            return False
        self._fuse(kind, k, z, var)
        return True

    def _fuse(self, kind: str, k: int, z: np.ndarray, var: np.ndarray) -> None:
        if kind == 'gyro':
            self.ekf.update_gyro(z, var, step=k)
            self.counts['gyro'] += 1
        else:
            dropped = self.ekf.dropped_fixes
            self.ekf.update_pose([0], [k], z[None], var[None])
            self.counts['fixes'] += self.ekf.dropped_fixes == dropped

    def _flush(self, k: int) -> None:
        for kind, z, var in self._pending.pop(k, []):
            self._fuse(kind, k, z, var)
