"""The tracking task on a batch of simulated robots, without Gymnasium (ROS-free).

`TrackingVecEnv` is what the trainer steps; `omni_sim.envs` wraps it as the Gymnasium
environment ``OmniTrack-v0`` and its vector form. See `omni_sim.envs.OmniTrackEnv` for the
spaces, rewards and episode rules.
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass, field, fields
from typing import Any

import numpy as np

from .distribution import TRAIN_SEED_END, DomainRandomization, ReferenceDistribution
from .dynamics import OmniSim
from .feasibility import check_feasible
from .kinematics import wrap_angle
from .params import PERTURBED, RobotParams, SimConfig, perturbed_params
from .realistic.plant import realistic_config
from .realistic.robot import RealisticRobots
from .references import kinds, make_trajectory
from .rewards import REWARDS, TrackingReward, out_of_bounds, paper_r1, paper_r2, tracking_reward
from .trajectories import PlanarTrajectory, RefSample, _finite, _pair

#: columns of `TrackingVecEnv.privileged`
PRIVILEGED_SIZE = 6

OBSERVATIONS = ('error', 'paper')
#: where an episode starts: at the origin (the paper) or on the reference's first pose.
STARTS = ('origin', 'reference')
#: TaskConfig's shorthands for the paper tasks' trajectory parameters, per task.
PAPER_FIELDS = {'point': {'goal': 'point_goal', 'duration': 'point_duration'},
                'circle': {'radius': 'circle_radius', 'omega': 'circle_omega'}}
#: Scales that bring each observation to order one: m, rad, m/s, rad/s, m/s^2.
POS_SCALE, HEADING_SCALE, VEL_SCALE, RATE_SCALE, ACC_SCALE = 0.25, 0.5, 0.5, 1.0, 0.5
ERROR_OBS_NAMES = (
    'ex_body', 'ey_body', 'ephi', 'vx_ref_body', 'vy_ref_body', 'omega_ref',
    'ax_ref_body', 'ay_ref_body', 'vx', 'vy', 'omega', 'prev_a1', 'prev_a2', 'prev_a3')
PAPER_OBS_NAMES = (
    'x', 'y', 'theta', 'dx', 'dy', 'dtheta', 'x_e', 'y_e', 'dx_e', 'dy_e',
    'prev_a1', 'prev_a2', 'prev_a3')


@dataclass(frozen=True)
class TaskConfig:
    """What the robot must do and how it is scored.

    :param task: the reference's kind, one of `omni_sim.references.kinds` (``'point'``,
        ``'circle'``, ``'step'``, ``'figure8'``, ``'lissajous'``, ``'square'``,
        ``'polygon'``, ``'lane_change'``, ...); ``'point'`` (to ``point_goal`` along a
        line) and ``'circle'`` are the paper's.
    :param trajectory: the kind's parameters, as `make_trajectory` takes them (e.g.
        ``{'a': 1.2, 'period': 25.0}`` for ``'figure8'``, ``{'heading': 'tangent'}``);
        the kind's defaults for those not given. JSON-serialisable as long as the values
        are.
    :param reward: ``'tracking'`` (default), ``'r1'`` or ``'r2'`` (the paper's).
    :param observation: ``'error'`` (default, robot-frame errors) or ``'paper'``.
    :param episode_length: s; ``None`` takes 8 s for point, 15 s for circle, and for the
        other kinds one pass (a lap for periodic kinds) plus 5 s, at least 8 s
        (``max(8, duration + 5)``).
    :param circle_radius: m. :param circle_omega: rad/s.
    :param point_goal: (x, y), m. :param point_duration: s (0: a step).
        These four are the paper tasks' shorthands for ``trajectory``'s ``radius``,
        ``omega``, ``goal`` and ``duration``; either may be given (not both, differing),
        and they are refused with any other task.
    :param bound: |x| or |y| at or past this ends the episode with -20, m.
    :param init_pose_noise: standard deviation of the start pose (x, y in m, phi in rad)
        around the start; 0 starts every episode at rest exactly there.
    :param start: ``'origin'`` (default, the paper: at rest at the origin, heading 0) or
        ``'reference'`` (at rest on the reference's pose at t = 0).
    :param reward_weights: weights of the ``tracking`` reward.
    :param check_feasible: refuse a reference the default robot cannot drive
        (`omni_sim.feasibility.InfeasibleReference`, a ValueError naming the limit).
    :param resample: with ``task='random'`` only: every episode of every robot gets a new
        reference drawn from the training distribution
        (`omni_sim.distribution.ReferenceDistribution`, whose fields ``trajectory`` then
        holds: ``{'speed_limits': [0.25, 0.6]}``, ...), its seed drawn from the env's
        seeded generator below `omni_sim.distribution.TRAIN_SEED_END`. Each episode starts
        on its reference's first pose plus the distribution's start offsets (so ``start``
        reads ``'reference'`` and ``init_pose_noise`` must be 0); ``episode_length``
        defaults to the distribution's ``duration`` plus 5 s. No single reference:
        `make_trajectory` refuses; `reference_distribution` gives the ranges.
    :param randomize: domain randomisation per robot and episode (plant parameters,
        odometry noise on the observation, command latency):
        `omni_sim.distribution.DomainRandomization`, or True for its defaults, or a mapping
        of its fields; None or False (default): none.
    """

    task: str = 'circle'
    trajectory: Mapping[str, Any] = field(default_factory=dict)
    reward: str = 'tracking'
    observation: str = 'error'
    episode_length: float | None = None
    circle_radius: float = 1.0
    circle_omega: float = 0.5
    point_goal: tuple[float, float] = (1.0, 1.0)
    point_duration: float = 3.0
    bound: float = 5.0
    init_pose_noise: float = 0.0
    start: str = 'origin'
    reward_weights: TrackingReward = field(default_factory=TrackingReward)
    check_feasible: bool = True
    resample: bool = False
    randomize: Any = None

    def __post_init__(self) -> None:
        if self.task not in kinds():
            raise ValueError(f'task must be one of {kinds()}, got {self.task!r}')
        if not isinstance(self.trajectory, Mapping):
            raise ValueError('trajectory must be a mapping of the parameters of '
                             f'{self.task!r}, got {self.trajectory!r}')
        object.__setattr__(self, 'trajectory', dict(self.trajectory))
        names = [k for k in self.trajectory if not isinstance(k, str)]
        if names:
            raise ValueError(f'trajectory: parameter names must be strings, got {names!r}')
        object.__setattr__(self, 'randomize', DomainRandomization.of(self.randomize))
        if self.reward not in REWARDS:
            raise ValueError(f'reward must be one of {REWARDS}, got {self.reward!r}')
        if self.observation not in OBSERVATIONS:
            raise ValueError(
                f'observation must be one of {OBSERVATIONS}, got {self.observation!r}')
        if self.episode_length is not None:
            _finite('episode_length', self.episode_length, positive=True)
        _finite('bound', self.bound, positive=True)
        _finite('init_pose_noise', self.init_pose_noise, nonneg=True)
        _pair('point_goal', self.point_goal)
        for name in ('circle_radius', 'circle_omega', 'point_duration'):
            _finite(name, getattr(self, name))
        for name in ('check_feasible', 'resample'):
            if not isinstance(getattr(self, name), bool):
                raise ValueError(f'{name} must be true or false, got {getattr(self, name)!r}')
        if self.start not in STARTS:
            raise ValueError(f'start must be one of {STARTS}, got {self.start!r}')
        if self.resample:
            if self.task != 'random':
                raise ValueError(f"resample applies to task 'random' only, got {self.task!r}")
            if self.init_pose_noise != 0.0:
                raise ValueError('init_pose_noise must be 0 with resample: the reference '
                                 "distribution's start offsets apply")
            object.__setattr__(self, 'start', 'reference')
            self.reference_distribution()  # validates the ranges
            return
        # Validates the kind and its parameters, and refuses a reference the robot
        # cannot drive (`omni_sim.feasibility`) unless told not to check.
        traj = self.make_trajectory()
        if self.check_feasible:
            check_feasible(traj)

    @property
    def length_s(self) -> float:
        """The episode length, s (see ``episode_length``)."""
        if self.episode_length is not None:
            return float(self.episode_length)
        if self.task == 'point':
            return 8.0
        if self.task == 'circle':
            return 15.0
        if self.resample:
            return max(8.0, self.reference_distribution().duration + 5.0)
        return max(8.0, self.make_trajectory().duration + 5.0)

    def reference_distribution(self) -> ReferenceDistribution:
        """The training distribution a ``resample`` task draws from (``trajectory``'s
        fields)."""
        if not self.resample:
            raise ValueError('reference_distribution: the task does not resample')
        params = dict(self.trajectory)
        if isinstance(params.get('speed_limits'), list):
            params['speed_limits'] = tuple(params['speed_limits'])
        return ReferenceDistribution.of(params)

    def make_trajectory(self) -> PlanarTrajectory:
        """The reference: ``task``'s kind with ``trajectory``'s parameters (and the paper
        tasks' shorthand fields)."""
        if self.resample:
            raise ValueError('a resampling task has no one reference: its references are '
                             'reference_distribution().draw(seed)')
        params = dict(self.trajectory)
        for kind, shorthands in PAPER_FIELDS.items():
            for name, attr in shorthands.items():
                value = getattr(self, attr)
                if _same(value, _DEFAULTS[attr]):
                    if kind == self.task:
                        params.setdefault(name, value)
                elif kind != self.task:
                    raise ValueError(f'{attr} applies to task {kind!r} only; give the '
                                     f'parameters of {self.task!r} in trajectory')
                elif name in params and not _same(params[name], value):
                    raise ValueError(f'{attr}={value!r} and trajectory {name!r}='
                                     f'{params[name]!r} disagree: give one of them')
                else:
                    params[name] = value
        if self.task == 'point' and isinstance(params.get('goal'), list):
            params['goal'] = tuple(params['goal'])
        return make_trajectory(self.task, **params)


def _same(a: Any, b: Any) -> bool:
    """Whether two parameter values are equal (numbers, or pairs as tuples or lists)."""
    try:
        return bool(np.array_equal(np.asarray(a, dtype=float), np.asarray(b, dtype=float)))
    except (TypeError, ValueError, OverflowError):
        return a == b


_DEFAULTS = {f.name: f.default for f in fields(TaskConfig)}


def observation_size(kind: str) -> int:
    return len(ERROR_OBS_NAMES) if kind == 'error' else len(PAPER_OBS_NAMES)


def observe(kind: str, state: np.ndarray, ref: RefSample, prev_action: np.ndarray) -> np.ndarray:
    """Observation vectors (float32) for states ``(N, 6)`` and references ``(N, 3)``."""
    x, y, phi, vx, vy, om = (state[:, i] for i in range(6))
    ex, ey = ref.pose[:, 0] - x, ref.pose[:, 1] - y
    if kind == 'paper':
        c, s = np.cos(phi), np.sin(phi)
        dx, dy = c * vx - s * vy, s * vx + c * vy
        cols = [x, y, phi, dx, dy, om, ex, ey, ref.velocity[:, 0] - dx,
                ref.velocity[:, 1] - dy]
    else:
        c, s = np.cos(phi), np.sin(phi)
        vr, ar = ref.velocity, ref.acceleration
        cols = [(c * ex + s * ey) / POS_SCALE, (-s * ex + c * ey) / POS_SCALE,
                wrap_angle(ref.pose[:, 2] - phi) / HEADING_SCALE,
                (c * vr[:, 0] + s * vr[:, 1]) / VEL_SCALE,
                (-s * vr[:, 0] + c * vr[:, 1]) / VEL_SCALE,
                vr[:, 2] / RATE_SCALE,
                (c * ar[:, 0] + s * ar[:, 1]) / ACC_SCALE,
                (-s * ar[:, 0] + c * ar[:, 1]) / ACC_SCALE,
                vx / VEL_SCALE, vy / VEL_SCALE, om / RATE_SCALE]
    cols += [prev_action[:, 0], prev_action[:, 1], prev_action[:, 2]]
    return np.stack(cols, axis=1).astype(np.float32)


def step_reward(task: TaskConfig, state: np.ndarray, ref: RefSample, action: np.ndarray,
                prev_action: np.ndarray) -> tuple[np.ndarray, np.ndarray, dict[str, Any]]:
    """(reward, terminated, errors) of arriving at ``state`` ``(N, 6)`` with reference
    ``ref`` after ``action`` (normalised) that followed ``prev_action``."""
    x, y, phi = state[:, 0], state[:, 1], state[:, 2]
    ex, ey = ref.pose[:, 0] - x, ref.pose[:, 1] - y
    ephi = wrap_angle(ref.pose[:, 2] - phi)
    kind, bound = task.reward, task.bound
    if kind == 'tracking':
        reward = tracking_reward(x, y, ex, ey, ephi, action, prev_action, task.reward_weights,
                                 bound)
    elif kind == 'r1':
        reward = paper_r1(x, y, phi, ex, ey, bound)
    else:
        reward = paper_r2(x, y, ex, ey, bound)
    return reward, out_of_bounds(x, y, bound), {'pos_error': np.hypot(ex, ey),
                                                 'heading_error': ephi}


class TrackingVecEnv:
    """N robots doing the same task; actions are wheel-speed commands scaled to [-1, 1].

    Episodes end and restart per robot (same-step autoreset: the returned observation of
    a finished robot is its new episode's first; the last one is in
    ``info['final_obs']``).

    All robots follow one reference (``trajectory``), except with ``task.resample``: each
    robot then has its own (``trajectories[i]``, drawn from seed ``ref_seeds[i]`` when its
    episode starts), sampled at every control step from a table made when it was drawn
    (`reference`). With ``task.randomize`` each robot's episode also gets its own plant
    parameters (``OmniSim.set_robot_params``; the drive's feedforward keeps the nominal
    model), odometry noise on what it observes, and, at random, commands that act one
    control period late. The env's generator (``seed``) draws all of these, in a fixed
    order per reset: reference seeds, start offsets, then the randomisation.

    :param num_envs: N.
    :param task: the task and its scoring.
    :param params: the plant's parameters (perturb them for robustness studies; the
        nominal ones of the domain randomisation).
    :param sim_config: integration and drive settings.
    :param drive_params: the model the drive's feedforward uses (default: ``params``).
    :param seed: seeds the start-pose noise (and the references and randomisation).
    :param plant: the realistic plant (`omni_sim.realistic.effects.PlantDraw`, one for all
        robots or one each) instead of the paper's: the robots are then
        `omni_sim.realistic.robot.RealisticRobots`, and what a policy observes (and a
        controller acting on the observation sees, ``seen_state``) is the estimator's
        state, while rewards and errors are on the ground truth. ``params`` and
        ``drive_params`` must then be None (the plant holds both), and ``sim_config``
        defaults to `omni_sim.realistic.plant.realistic_config`.
    :param engine: with ``plant``: ``'analytic'`` (`RealisticSim`) or ``'mujoco'``.
    :param ekf: with ``plant``: the estimator's noises
        (`omni_sim.realistic.estimator.EkfConfig`; None: its defaults).
    """

    def __init__(self, num_envs: int = 1, task: TaskConfig | None = None,
                 params: RobotParams | None = None, sim_config: SimConfig | None = None,
                 drive_params: RobotParams | None = None, seed: int | None = None,
                 plant: Any = None, engine: str = 'analytic', ekf: Any = None) -> None:
        self.task = task or TaskConfig()
        self.robots = None
        if plant is not None:
            if params is not None or drive_params is not None:
                raise ValueError('a realistic plant holds its parameters and its nominal '
                                 'model: give params and drive_params only without it')
            if self.task.randomize is not None:
                raise ValueError("randomize perturbs the paper's plant: with a realistic "
                                 'plant, draw the plants instead')
            self.robots = RealisticRobots(plant, sim_config or realistic_config(), num_envs,
                                          engine, seed=0 if seed is None else seed, ekf=ekf)
            self.sim = self.robots.sim
        else:
            if ekf is not None:
                raise ValueError("ekf configures the realistic plant's estimator: give it "
                                 'with plant')
            self.sim = OmniSim(params, sim_config, num_robots=num_envs,
                               drive_params=drive_params)
        self.num_envs = num_envs
        self.dt = self.sim.config.control_dt
        self.max_steps = max(1, int(round(self.task.length_s / self.dt)))
        self.obs_size = observation_size(self.task.observation)
        self.action_size = 3
        #: rad/s of wheel speed per unit of normalised action.
        self.action_scale = self.sim.config.wheel_speed_max \
            if self.sim.config.drive_mode == 'velocity' else self.sim.params.u_max
        self.rng = np.random.default_rng(seed)
        self.prev_action = np.zeros((num_envs, 3))
        self.episode_return = np.zeros(num_envs)
        self.randomize: DomainRandomization | None = self.task.randomize
        if self.task.resample:
            self.distribution: ReferenceDistribution | None = \
                self.task.reference_distribution()
            self.trajectory: PlanarTrajectory | None = None
            self.trajectories: list[PlanarTrajectory | None] = [None] * num_envs
            #: per robot, the seed of its current reference (-1: none yet).
            self.ref_seeds = np.full(num_envs, -1, dtype=np.int64)
            # per robot, the reference at t = k control periods, k = 0..max_steps: pose,
            # velocity, acceleration (9 columns)
            self._ref_table = np.zeros((num_envs, self.max_steps + 1, 9))
        else:
            self.distribution = None
            self.trajectory = self.task.make_trajectory()
            #: the last (reference, time, sample): a step and its caller ask for the
            #: same time (`reference`)
            self._ref_last: tuple[PlanarTrajectory, Any, RefSample] | None = None
        if self.randomize is not None:
            #: per robot, its plant's factors on `omni_sim.params.PERTURBED`.
            self.param_factors = np.ones((num_envs, 4))
            #: per robot, whether its commands act one control period late.
            self.latency = np.zeros(num_envs, dtype=bool)
            self._pending = np.zeros((num_envs, 3))  # the command a late robot acts on next

    def _draw_references(self, idx: np.ndarray) -> np.ndarray:
        """New references for robots ``idx``; their start poses ``(len(idx), 3)``."""
        assert self.distribution is not None
        seeds = self.rng.integers(0, TRAIN_SEED_END, size=len(idx))
        for i, seed in zip(idx, seeds, strict=True):
            self._set_reference(int(i), int(seed))
        offsets = self.distribution.start_offset_draw(self.rng, len(idx))
        return self._ref_table[idx, 0, :3] + offsets

    def _set_reference(self, i: int, seed: int) -> None:
        traj = self.distribution.draw(seed)
        ref = traj.sample(np.arange(self.max_steps + 1) * self.dt)
        self.trajectories[i], self.ref_seeds[i] = traj, seed
        self._ref_table[i] = np.concatenate(ref, axis=-1)

    def _randomize_robots(self, idx: np.ndarray) -> None:
        dr, default = self.randomize, RobotParams()
        factors = [[getattr(p, n) / getattr(default, n) for n in PERTURBED]
                   for p in (perturbed_params(self.rng, dr.params) for _ in idx)]
        self.param_factors[idx] = factors
        self.sim.set_robot_params([self.sim.params.scaled(**dict(zip(PERTURBED, f, strict=True)))
                                   for f in factors], idx)
        self.latency[idx] = self.rng.random(len(idx)) < dr.latency_prob
        self._pending[idx] = 0.0

    def _reset_robots(self, idx: np.ndarray) -> None:
        if self.distribution is not None:
            pose = self._draw_references(idx)
        else:
            pose = np.zeros((len(idx), 3))
            if self.task.init_pose_noise > 0.0:
                pose = self.rng.normal(0.0, self.task.init_pose_noise, size=(len(idx), 3))
            if self.task.start == 'reference':
                pose = pose + self.trajectory.sample(0.0).pose
        if self.randomize is not None:
            self._randomize_robots(idx)
        if self.robots is not None:
            self.robots.reset(pose, indices=idx)
        else:
            self.sim.reset(pose, indices=idx)
        self.prev_action[idx] = 0.0
        self.episode_return[idx] = 0.0

    def state_dict(self) -> dict[str, Any]:
        """What a resumed run needs to continue exactly (numpy arrays and plain values):
        with ``resample`` the reference seeds too (the references are drawn again from
        them), with ``randomize`` the factors, latencies and pending commands (the sim's
        state holds the per-robot plants)."""
        out = {'sim': self.sim.state_dict() if self.robots is None else
               self.robots.state_dict(), 'prev_action': self.prev_action.copy(),
               'episode_return': self.episode_return.copy(),
               'rng': self.rng.bit_generator.state}
        if self.distribution is not None:
            out['ref_seeds'] = self.ref_seeds.copy()
        if self.randomize is not None:
            out.update(param_factors=self.param_factors.copy(), latency=self.latency.copy(),
                       pending=self._pending.copy(), seen_state=self.seen_state.copy())
        return out

    def load_state_dict(self, state: dict[str, Any]) -> None:
        (self.sim if self.robots is None else self.robots).load_state_dict(state['sim'])
        self.prev_action[...] = state['prev_action']
        self.episode_return[...] = state['episode_return']
        self.rng = np.random.default_rng()
        self.rng.bit_generator.state = state['rng']
        if self.distribution is not None:
            for i, seed in enumerate(np.asarray(state['ref_seeds'])):
                if seed >= 0 and seed != self.ref_seeds[i]:
                    self._set_reference(i, int(seed))
        if self.randomize is not None:
            self.param_factors[...] = state['param_factors']
            self.latency[...] = state['latency']
            self._pending[...] = state['pending']
            self.seen_state = np.array(state['seen_state'])
        elif self.robots is not None:  # the estimate
            self.seen_state = self.robots.estimate
        else:  # no noise: what was observed is the state itself
            self.seen_state = self.sim.state.reshape(self.num_envs, -1).copy()

    def privileged(self) -> np.ndarray:
        """``(N, PRIVILEGED_SIZE)``: what the estimator got wrong, for a critic that sees
        more than the policy (`omni_ddpg_agent.learning.config.AgentConfig.critic_extra`):
        the true pose minus the estimated one in the estimate's robot frame (cm, and the
        heading in 0.01 rad) and the true velocity minus the estimated one (0.1 m/s, 0.1
        rad/s). A realistic plant's only: elsewhere the policy sees the state itself."""
        if self.robots is None:
            raise ValueError('privileged: only a realistic plant has an estimator to be wrong')
        truth = self.sim.state.reshape(self.num_envs, 6)
        est = np.asarray(self.seen_state, dtype=np.float64).reshape(self.num_envs, 6)
        d = truth - est
        c, s = np.cos(est[:, 2]), np.sin(est[:, 2])
        out = np.empty((self.num_envs, PRIVILEGED_SIZE), dtype=np.float32)
        out[:, 0] = 100.0 * (c * d[:, 0] + s * d[:, 1])
        out[:, 1] = 100.0 * (-s * d[:, 0] + c * d[:, 1])
        out[:, 2] = 100.0 * wrap_angle(d[:, 2])
        out[:, 3:6] = 10.0 * d[:, 3:6]
        return out

    def reference(self) -> RefSample:
        if self.distribution is None:
            t, traj, last = self.sim.time, self.trajectory, self._ref_last
            if last is None or last[0] is not traj or not np.array_equal(last[1], t):
                last = self._ref_last = (traj, t, traj.sample(t))
            return last[2]
        k = np.minimum(self.sim.steps, self.max_steps)
        rows = self._ref_table[np.arange(self.num_envs), k]
        return RefSample(rows[:, 0:3], rows[:, 3:6], rows[:, 6:9])

    def _seen(self, state: np.ndarray, idx: np.ndarray | None = None) -> np.ndarray:
        """The state the policy observes: the estimator's on a realistic plant, with
        odometry noise under ``randomize``. The last observed states are kept in
        ``seen_state`` (what a controller acting on the observation, e.g. a residual's
        base, sees)."""
        if self.robots is not None:
            est = self.robots.estimate
            return est if idx is None else est[idx]
        if self.randomize is not None and self.randomize.odom_noise > 0.0:
            return state + self.rng.normal(0.0, self.randomize.odom_noise, size=state.shape)
        return state

    def _observe(self, ref: RefSample | None = None) -> np.ndarray:
        self.seen_state = self._seen(self.sim.state)
        return observe(self.task.observation, self.seen_state,
                       self.reference() if ref is None else ref, self.prev_action)

    def reset(self, seed: int | None = None) -> np.ndarray:
        if seed is not None:
            self.rng = np.random.default_rng(seed)
        self._reset_robots(np.arange(self.num_envs))
        return self._observe()

    def step(self, action: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray,
                                                np.ndarray, dict[str, Any]]:
        """Apply normalised actions ``(N, 3)`` in [-1, 1] (clipped) for one control period."""
        a = np.clip(np.asarray(action, dtype=np.float64).reshape(self.num_envs, 3), -1.0, 1.0)
        if not np.isfinite(a).all():
            raise ValueError('action must be finite')
        command = a * self.action_scale
        if self.randomize is not None:  # a late robot acts on its last command
            late = self.latency[:, None]
            command, self._pending = np.where(late, self._pending, command), command
        if self.robots is not None:
            self.robots.step(command)
            state = self.sim.state.reshape(self.num_envs, 6)
        else:
            state = self.sim.step(command)
        ref = self.reference()
        reward, terminated, info = step_reward(self.task, state, ref, a, self.prev_action)
        self.prev_action = a
        obs = self._observe(ref)
        truncated = (self.sim.steps >= self.max_steps) & ~terminated
        self.episode_return += reward
        info['saturated'] = self.sim.last_saturated
        done = terminated | truncated
        if done.any():
            idx = np.flatnonzero(done)
            info['final_obs'] = obs[idx].copy()
            info['done_idx'] = idx
            if self.robots is not None:  # the estimator's error at the episode's end
                info['final_privileged'] = self.privileged()[idx]
            info['episode_return'] = self.episode_return[idx].copy()
            self._reset_robots(idx)
            if self.distribution is None and self.randomize is None:
                obs[idx] = self._observe()[idx]
            else:  # only the restarted robots observe (and draw odometry noise)
                ref = self.reference()
                self.seen_state[idx] = self._seen(self.sim.state[idx], idx)
                obs[idx] = observe(self.task.observation, self.seen_state[idx],
                                   RefSample(*(x[idx] for x in ref)), self.prev_action[idx])
        return obs, reward.astype(np.float32), terminated, truncated, info
