"""Model predictive control of the wheel-speed drive (ROS-free): ``--policy mpc``.

`VelocityMPC` commands wheel speeds (the ``velocity`` drive), like `WorldPID`, from the
state it is given and the reference's preview over its horizon. Its model of the robot is
a `VelocityResponse`: the body velocity one control period on, ``v+ = A v + B c`` for the
wheel-speed command ``c`` that acts after the drive's latency (whole control periods),
with the pose integrated from the mean velocity over each period along the previewed
heading. The response is fitted by least squares to a simulated run of a plant
(`fit_response`), so one procedure gives the three models the evaluation compares:

* ``model='nominal'``: the parameter base's nominal robot with its speed loop and no other
  effect (`nominal_plant`): what a control engineer knows from the datasheets;
* ``model='sysid'``: the plant that ``omni-sysid`` identifies from a simulated excitation
  run on the plant it drives (`identified_plant`): what a user gets from one bag;
* ``model='truth'``: the plant itself, and the controller sees the true state instead of
  the estimator's (``sees_truth``): the oracle. Not deployable; it marks how far any
  controller fed by the same sensors could still go.

``state`` splits the oracle in two: ``'truth'`` hands any model the true state, and
``'estimate'`` keeps the estimator's state under the true model (``'auto'``, the
default: the true state with the true model only). The two halves tell how much of the
oracle's margin is the model and how much is the state.

Each step solves, over ``horizon`` commands, ``min sum_k |W (p_k - r_k)|^2 + r_u |c_k -
c_ff,k|^2 + r_du |c_k - c_{k-1}|^2`` subject to ``|c| <= wheel_speed_max``: the positions
``p_k`` after the latency plus the horizon, the reference ``r_k`` from the preview, the
feedforward ``c_ff`` the reference's body velocity in wheel speeds (a box-constrained QP:
the unconstrained optimum by Cholesky, projected-gradient iterations when a bound is hit).
A velocity disturbance estimate (the model's one-step prediction error, low-passed with
``observer_gain``) enters the prediction, so a plant that differs from the model leaves no
steady error (offset-free MPC).

A rollout hands the controller its reference with `set_trajectory` (the preview); without
one, it holds the present reference sample over the horizon.
"""

from __future__ import annotations

import copy
import dataclasses
import math
from dataclasses import dataclass, field

import numpy as np

from omni_sim.kinematics import wheel_matrix, wrap_angle
from omni_sim.params import RobotParams, SimConfig
from omni_sim.realistic.effects import PLANT_BASES, PlantDraw, Realism
from omni_sim.realistic.plant import RealisticSim, realistic_config
from omni_sim.sysid.excitation import excitation
from omni_sim.sysid.fit import fit, plant_from_fit
from omni_sim.sysid.simulate import simulate
from omni_sim.trajectories import RefSample

#: the models `VelocityMPC` can run on
MODELS = ('nominal', 'sysid', 'truth')
#: the states `VelocityMPC` can act on ('auto': the true one with the true model only)
STATES = ('auto', 'estimate', 'truth')
#: s of simulated excitation `fit_response` fits a response to
RESPONSE_SECONDS = 40.0
#: projected-gradient iterations of the QP when a bound is active
QP_ITERATIONS = 60


@dataclass(frozen=True)
class VelocityResponse:
    """The body velocity's response to the wheel-speed commands, per control period.

    :param A: (3, 3), body velocity (vx, vy, omega) to the next one.
    :param B: (3, 3), the command acting over the period (rad/s) to the next velocity.
    :param latency: control periods before a command acts.
    :param dt: the control period, s.
    :param fit_rmse: the one-step prediction's RMSE on the fitting run (m/s, rad/s).
    """

    A: np.ndarray
    B: np.ndarray
    latency: int
    dt: float
    fit_rmse: float = 0.0

    def as_dict(self) -> dict:
        return {'A': self.A.tolist(), 'B': self.B.tolist(), 'latency': self.latency,
                'dt': self.dt, 'fit_rmse': self.fit_rmse}


def nominal_plant(base: str = 'paper') -> PlantDraw:
    """The base's nominal robot with the encoder speed loop of the realistic plant on exact
    encoders, and no other effect: the model a control engineer starts from."""
    if base not in PLANT_BASES:
        raise ValueError(f'plant base must be one of {sorted(PLANT_BASES)}, got {base!r}')
    nominal = PLANT_BASES[base]
    return PlantDraw(nominal, dataclasses.replace(Realism.off(), drive='encoder'), nominal,
                     base)


def _excitation(n: int, dt: float, params: RobotParams, bound: float,
                rng: np.random.Generator) -> np.ndarray:
    """``n`` wheel-speed commands: body velocities held for 0.1-0.8 s each (a fifth of
    them at rest), uniform up to 0.6 m/s and 2 rad/s, in wheel speeds within 0.8
    ``bound``."""
    J = wheel_matrix(params.r, params.L)
    out = np.zeros((n, 3))
    k = 0
    while k < n:
        hold = max(1, round(rng.uniform(0.1, 0.8) / dt))
        body = np.zeros(3) if rng.uniform() < 0.2 else rng.uniform(
            [-0.6, -0.6, -2.0], [0.6, 0.6, 2.0])
        out[k:k + hold] = np.clip(J @ body, -0.8 * bound, 0.8 * bound)
        k += hold
    return out


def fit_response(plant: PlantDraw, config: SimConfig | None = None,
                 seconds: float = RESPONSE_SECONDS, seed: int = 0) -> VelocityResponse:
    """The least-squares `VelocityResponse` of ``plant`` (its latency as given) on a
    simulated run of random body-velocity steps (`_excitation`), the true velocities."""
    config = config or realistic_config(drive_mode='velocity')
    if config.drive_mode != 'velocity':
        raise ValueError('fit_response models the velocity drive')
    rng = np.random.default_rng([seed, 34])
    n = max(50, round(seconds / config.control_dt))
    cmd = _excitation(n, config.control_dt, plant.nominal, config.wheel_speed_max, rng)
    sim = RealisticSim(plant, config, seed=seed)
    v = np.zeros((n + 1, 3))
    for k in range(n):
        v[k + 1] = sim.step(cmd[k])[3:6]
    d = int(plant.realism.latency)
    rows = np.arange(d, n)
    X = np.hstack([v[rows], cmd[rows - d]])
    Y = v[rows + 1]
    theta, *_ = np.linalg.lstsq(X, Y, rcond=None)
    rmse = float(np.sqrt(np.mean((X @ theta - Y) ** 2)))
    return VelocityResponse(theta[:3].T.copy(), theta[3:].T.copy(), d, config.control_dt,
                            rmse)


def identified_plant(plant: PlantDraw, seed: int = 0) -> PlantDraw:
    """What ``omni-sysid`` identifies from the excitation of ``seed`` run on ``plant``
    (`omni_sim.sysid`: simulated as a bag of it would record it, fitted from the bag's
    data alone, `omni_sim.sysid.fit.plant_from_fit`)."""
    record = simulate(plant, excitation(seed=seed))
    return plant_from_fit(fit(record.data, plant.nominal), plant.base)


_RESPONSES: dict[tuple, VelocityResponse] = {}


def plant_response(plant: PlantDraw, model: str, seed: int = 0) -> VelocityResponse:
    """The response ``model`` gives for ``plant`` (`MODELS`), kept per process for a
    drawn plant (its seed) so that a study fits each once."""
    if model not in MODELS:
        raise ValueError(f'model must be one of {MODELS}, got {model!r}')
    key = (model, plant.base, None if model == 'nominal' else plant.seed, seed)
    if plant.seed is None and model != 'nominal':
        key = (model, id(plant), seed)
    if key not in _RESPONSES:
        if model == 'nominal':
            source = nominal_plant(plant.base)
        elif model == 'sysid':
            source = identified_plant(plant, seed)
        else:
            source = plant
        _RESPONSES[key] = fit_response(source, seed=seed)
    return _RESPONSES[key]


@dataclass
class VelocityMPC:
    """MPC of the wheel-speed drive on a fitted response (the module's docstring).

    :param horizon: commands optimised (control periods after the latency).
    :param q_phi: weight of the heading error (rad) against the position's (m, weight 1).
    :param r_u: weight of the commands' distance from the feedforward, per (rad/s)^2.
    :param r_du: weight of the commands' change from one period to the next, per
        (rad/s)^2.
    :param observer_gain: in [0, 1]: the share of each step's velocity prediction error
        added to the disturbance estimate (0: no disturbance model).
    :param model: ``'nominal'``, ``'sysid'`` or ``'truth'`` (`MODELS`).
    :param base: the parameter base of the nominal model (a plant's own, given one).
    :param dt: control period, s. :param wheel_speed_max: the commands' bound, rad/s.
    :param sysid_seed: the excitation's seed of ``model='sysid'``.
    :param state: ``'auto'``, ``'estimate'`` or ``'truth'`` (`STATES`): the state a rollout
        hands it.
    """

    horizon: int = 10
    q_phi: float = 0.1
    r_u: float = 1e-6
    r_du: float = 1e-5
    observer_gain: float = 0.2
    model: str = 'nominal'
    base: str = 'paper'
    dt: float = 0.02
    wheel_speed_max: float = 40.0
    sysid_seed: int = 0
    state: str = 'auto'
    params: RobotParams = field(default_factory=RobotParams)

    drive_mode = 'velocity'

    def __post_init__(self) -> None:
        if isinstance(self.horizon, bool) or not isinstance(self.horizon, int) \
                or not 1 <= self.horizon <= 100:
            raise ValueError(f'horizon must be a whole number in [1, 100], got '
                             f'{self.horizon!r}')
        for name in ('q_phi', 'r_u', 'r_du'):
            value = getattr(self, name)
            if not (isinstance(value, (int, float)) and math.isfinite(value) and value >= 0):
                raise ValueError(f'{name} must be a finite number >= 0, got {value!r}')
        if not 0.0 <= self.observer_gain <= 1.0:
            raise ValueError(f'observer_gain must be in [0, 1], got {self.observer_gain!r}')
        if self.model not in MODELS:
            raise ValueError(f'model must be one of {MODELS}, got {self.model!r}')
        if self.state not in STATES:
            raise ValueError(f'state must be one of {STATES}, got {self.state!r}')
        if self.base not in PLANT_BASES:
            raise ValueError(f'base must be one of {sorted(PLANT_BASES)}, got {self.base!r}')
        if not (self.dt > 0.0 and self.wheel_speed_max > 0.0):
            raise ValueError('dt and wheel_speed_max must be positive')
        self.params = PLANT_BASES[self.base] if self.params == RobotParams() else self.params
        self._J = wheel_matrix(self.params.r, self.params.L)
        self._Jinv = np.linalg.inv(self._J)
        self.response: VelocityResponse | None = None
        self.trajectory = None
        self.reset()

    @property
    def command_bound(self) -> float:
        return self.wheel_speed_max

    @property
    def sees_truth(self) -> bool:
        """Whether a rollout must hand it the true state (the oracle, or ``state='truth'``)."""
        return self.state == 'truth' or (self.state == 'auto' and self.model == 'truth')

    def for_plant(self, plant: PlantDraw) -> VelocityMPC:
        """A copy with the response of its model for ``plant`` (the nominal model of the
        plant's base, the identified one, or the plant's own)."""
        other = copy.deepcopy(self)
        if other.base != plant.base:
            other.base, other.params = plant.base, PLANT_BASES[plant.base]
            other.__post_init__()
        other.use_response(plant_response(plant, self.model, self.sysid_seed))
        return other

    def use_response(self, response: VelocityResponse) -> None:
        """Run on ``response`` from now on (the prediction's matrices are built here)."""
        if abs(response.dt - self.dt) > 1e-12:
            raise ValueError(f'the response is for dt {response.dt}, the controller for '
                             f'{self.dt}')
        self.response = response
        d, n = response.latency, self.horizon
        K = d + n
        A, B = response.A, response.B
        # velocity k (1..K) from the commands acting over periods 0..K-1
        powers = [np.eye(3)]
        for _ in range(K):
            powers.append(A @ powers[-1])
        self._powers = np.array(powers)  # A^0..A^K
        gv = np.zeros((K, 3, K, 3))  # d v_{k+1} / d a_j
        for k in range(K):
            for j in range(k + 1):
                gv[k, :, j, :] = powers[k - j] @ B
        self._gv_all = gv
        self._gv = gv[:, :, d:, :].reshape(K, 3, 3 * n)  # only the commands decided now
        # the mean velocity over each period, (v_k + v_{k+1}) / 2, per decided command
        gv0 = np.concatenate([np.zeros((1, 3, 3 * n)), self._gv], axis=0)
        self._mean_g = 0.5 * (gv0[:-1] + gv0[1:])
        # disturbance per period: v_{k+1} += sum_j A^{k-j} dhat
        self._gd = np.cumsum(self._powers[:K], axis=0)
        diff = np.eye(n) - np.eye(n, k=-1)
        self._D = np.kron(diff, np.eye(3))
        self.reset()

    def set_trajectory(self, trajectory, t0: float = 0.0) -> None:
        """The reference the controller previews from now on, the next step at ``t0`` s."""
        self.trajectory = trajectory
        self._t0 = t0
        self._k = 0

    def reset(self) -> None:
        self._k = 0
        self._t0 = getattr(self, '_t0', 0.0)
        self._dhat = np.zeros(3)
        d = self.response.latency if self.response is not None else 0
        self._queue = np.zeros((d, 3))  # commands sent, not acting yet (oldest first)
        self._acting = np.zeros(3)  # the command acting over the period that ended now
        self._last_v: np.ndarray | None = None
        self._last_c = np.zeros(3)

    def act(self, obs: np.ndarray, state: np.ndarray, ref: RefSample) -> np.ndarray:
        return self(state, ref)

    def _preview(self, ref: RefSample, K: int) -> tuple[np.ndarray, np.ndarray]:
        """The reference poses and world velocities, (K + 1, 3) each, at steps
        0..K (the present's from ``ref``)."""
        if self.trajectory is None:
            poses = np.repeat(np.asarray(ref.pose, dtype=float)[None], K + 1, axis=0)
            vels = np.repeat(np.asarray(ref.velocity, dtype=float)[None], K + 1, axis=0)
            return poses, vels
        t = self._t0 + (self._k + np.arange(K + 1)) * self.dt
        sample = self.trajectory.sample(t)
        poses = np.asarray(sample.pose, dtype=float).reshape(K + 1, 3).copy()
        vels = np.asarray(sample.velocity, dtype=float).reshape(K + 1, 3).copy()
        poses[0], vels[0] = ref.pose, ref.velocity
        return poses, vels

    def __call__(self, state: np.ndarray, ref: RefSample) -> np.ndarray:
        if self.response is None:
            if self.model != 'nominal':
                raise ValueError(f"the MPC's model '{self.model}' is a plant's: give it the "
                                 'plant first (for_plant)')
            self.use_response(plant_response(nominal_plant(self.base), 'nominal'))
        resp = self.response
        d, n = resp.latency, self.horizon
        K = d + n
        state = np.asarray(state, dtype=float)
        p0, v0 = state[:3], state[3:6]
        # the disturbance: what the model missed over the last period
        if self._last_v is not None and self.observer_gain > 0.0:
            predicted = resp.A @ self._last_v + resp.B @ self._acting + self._dhat
            self._dhat = self._dhat + self.observer_gain * (v0 - predicted)
        poses, vels = self._preview(ref, K)
        # heading along the preview, from the robot's own: the rotation of each period
        ref_phi = poses[:, 2].copy()
        ref_phi[0] = p0[2] + wrap_angle(ref_phi[0] - p0[2])
        ref_phi[1:] = ref_phi[0] + np.cumsum(wrap_angle(np.diff(poses[:, 2])))
        heading = p0[2] + (ref_phi - ref_phi[0])  # the robot's heading, moved like the ref
        c, s = np.cos(heading), np.sin(heading)
        # feedforward: the reference's body velocity (at the robot's previewed heading)
        body_ref = np.stack([c * vels[:, 0] + s * vels[:, 1], -s * vels[:, 0] + c * vels[:, 1],
                             vels[:, 2]], axis=-1)
        ff = body_ref[d + 1:] @ self._J.T  # commands acting over periods d..K-1 -> v_{d+1..K}
        # free velocities v_1..v_K: v0, the disturbance, the known commands
        known = np.zeros((K, 3))
        known[:d] = self._queue
        vfree = np.einsum('kab,b->ka', self._powers[1:], v0) \
            + np.einsum('kab,b->ka', self._gd, self._dhat) \
            + np.einsum('kajb,jb->ka', self._gv_all, known)
        # positions p_1..p_K: dt * cumsum of R(heading_j) (v_j + v_{j+1}) / 2
        vall = np.vstack([v0[None], vfree])
        mean_free = 0.5 * (vall[:-1] + vall[1:])
        R = np.zeros((K, 3, 3))
        R[:, 0, 0], R[:, 0, 1], R[:, 1, 0], R[:, 1, 1] = c[:K], -s[:K], s[:K], c[:K]
        R[:, 2, 2] = 1.0
        pfree = p0 + self.dt * np.cumsum(np.einsum('kab,kb->ka', R, mean_free), axis=0)
        G = self.dt * np.cumsum(np.einsum('kab,kbn->kan', R, self._mean_g), axis=0)
        target = poses[1:].copy()
        target[:, 2] = ref_phi[1:]
        # the cost on the positions after the latency (those the decision moves)
        w = np.array([1.0, 1.0, math.sqrt(self.q_phi)])
        E = ((pfree - target) * w)[d:].reshape(-1)
        Gw = (G * w[None, :, None])[d:].reshape(-1, 3 * n)
        prev = self._queue[-1] if d else self._last_c
        first = np.zeros(3 * n)
        first[:3] = prev
        H = Gw.T @ Gw + self.r_u * np.eye(3 * n) + self.r_du * self._D.T @ self._D
        g = Gw.T @ E - self.r_u * ff.reshape(-1) - self.r_du * (self._D.T @ first)
        u = self._solve(H, g)
        cmd = u[:3]
        # bookkeeping: the command that acts next, and the queue
        if d:
            self._acting = self._queue[0].copy()
            self._queue = np.vstack([self._queue[1:], cmd[None]])
        else:
            self._acting = cmd.copy()
        self._last_v = v0.copy()
        self._last_c = cmd.copy()
        self._k += 1
        return cmd

    def _solve(self, H: np.ndarray, g: np.ndarray) -> np.ndarray:
        """``argmin 0.5 u'Hu + g'u`` with ``|u| <= wheel_speed_max``."""
        b = self.wheel_speed_max
        L = np.linalg.cholesky(H)
        u = -np.linalg.solve(L.T, np.linalg.solve(L, g))
        if np.all(np.abs(u) <= b):
            return u
        step = 1.0 / np.max(np.sum(np.abs(H), axis=1))  # 1 / Gershgorin bound
        x = np.clip(u, -b, b)
        y, t = x.copy(), 1.0
        for _ in range(QP_ITERATIONS):  # FISTA
            x_new = np.clip(y - step * (H @ y + g), -b, b)
            t_new = 0.5 * (1.0 + math.sqrt(1.0 + 4.0 * t * t))
            y = x_new + (t - 1.0) / t_new * (x_new - x)
            x, t = x_new, t_new
        return x
