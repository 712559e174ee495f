"""Deterministic evaluation of a controller on the task (ROS-free).

A controller is anything with ``act(obs, state, ref)`` and ``reset()``
(`omni_ddpg_agent.control.policy_controller.Controller`: a learned actor's
`PolicyController` or a classical controller). The rollout starts at rest where the task
starts the robot (``TaskConfig.start``: the origin, or on the reference), runs one
episode, and measures with `omni_msgs_util.metrics.tracking_metrics`.
"""

from __future__ import annotations

import dataclasses
from collections.abc import Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np

from omni_msgs_util.metrics import tracking_metrics
from omni_sim.params import RobotParams, SimConfig
from omni_sim.realistic.effects import PlantDraw
from omni_sim.realistic.estimator import EkfConfig
from omni_sim.tracking import TaskConfig, TrackingVecEnv, observe
from omni_sim.trajectories import RefSample

from ..control.policy_controller import Controller


@dataclass
class Plant:
    """The simulated robot an evaluation runs on.

    :param params: the plant's parameters (perturbed for robustness studies).
    :param drive_params: the model the drive's feedforward uses (the nominal one).
    :param odom_noise: std of the noise on the state the controller sees
        (x, y in m, phi in rad, velocities in m/s and rad/s).
    :param realistic: a realistic plant (`omni_sim.realistic.effects.PlantDraw`) instead of
        the paper's: the controller then sees the estimator's state, fed by the plant's
        sensors (``params``, ``drive_params`` and ``odom_noise`` do not apply), and the
        metrics are on the ground truth.
    :param engine: with ``realistic``: ``'analytic'`` or ``'mujoco'``.
    :param ekf: with ``realistic``: the estimator's noises
        (`omni_sim.realistic.estimator.EkfConfig`; None: its defaults).
    """

    params: RobotParams | None = None
    drive_params: RobotParams | None = None
    sim_config: SimConfig | None = None
    odom_noise: float = 0.0
    seed: int = 0
    realistic: PlantDraw | None = None
    engine: str = 'analytic'
    ekf: EkfConfig | None = None


def rollout(controller: Controller, task: TaskConfig, plant: Plant | None = None,
            settle: float = 5.0) -> dict[str, Any]:
    """One deterministic episode from rest at the task's start pose (no start-pose noise);
    metrics and the trajectory."""
    plant = plant or Plant()
    task = dataclasses.replace(task, init_pose_noise=0.0)
    if plant.realistic is not None:
        env = TrackingVecEnv(1, task, None, plant.sim_config, None, seed=plant.seed,
                             plant=plant.realistic, engine=plant.engine, ekf=plant.ekf)
    else:
        env = TrackingVecEnv(1, task, plant.params, plant.sim_config, plant.drive_params)
    rng = np.random.default_rng(plant.seed)
    # what the env observes is what the controller sees on the paper's plant without
    # noise (the same state, reference and last action): its observation is used as is
    # (not under a task's randomisation, whose odometry noise the env adds)
    own_obs = plant.realistic is None and plant.odom_noise == 0.0 and env.randomize is None
    env_obs = env.reset()
    controller.reset()
    _preview(controller, env)
    times, poses, refs, cmds, estimates, ret, slipping = [], [], [], [], [], 0.0, 0
    state, ref = env.sim.state.reshape(1, 6), env.reference()
    for _ in range(env.max_steps):
        if plant.realistic is not None:
            # the estimator's state (the true one for an oracle)
            seen = (state if _sees_truth(controller) else env.seen_state).copy()
        else:
            seen = state.copy()
            if plant.odom_noise > 0.0:
                seen = seen + rng.normal(0.0, plant.odom_noise, size=seen.shape)
        obs = env_obs if own_obs else observe(task.observation, seen, ref, env.prev_action)
        cmd = np.asarray(controller.act(obs[0], seen[0], RefSample(*(a[0] for a in ref))),
                         dtype=np.float64)
        env_obs, reward, term, trunc, _ = env.step((cmd / env.action_scale)[None, :])
        ret += float(reward[0])
        if term[0] or trunc[0]:
            # the env has already restarted the episode (same-step autoreset), so its state
            # is the next start: this last step is not recorded, and the trajectory ends
            # one control step before the episode does (the return includes that step).
            break
        state, ref = env.sim.state.reshape(1, 6), env.reference()
        times.append(np.asarray(env.sim.time).reshape(-1)[0])
        poses.append(state[0, :3])
        refs.append(ref.pose[0])
        cmds.append(cmd)
        if plant.realistic is not None:
            estimates.append(env.seen_state[0, :3].copy())
            slipping += int(np.asarray(env.sim.last_slipping).reshape(-1)[0] > 0)
    t, pose, ref_pose, cmd = (np.array(times), np.array(poses), np.array(refs),
                              np.array(cmds))
    metrics = tracking_metrics(t, pose, ref_pose, cmd, settle=settle)
    metrics['episode_return'] = ret
    out = {'metrics': metrics, 't': t, 'pose': pose, 'ref_pose': ref_pose, 'command': cmd}
    if plant.realistic is not None:
        out['estimate'] = _estimate_metrics(metrics, t, pose, estimates, slipping, settle)
    return out


def _sees_truth(controller: Controller) -> bool:
    """Whether the controller is an oracle that runs on the true state
    (`omni_ddpg_agent.control.mpc.VelocityMPC` with ``model='truth'``)."""
    return bool(getattr(controller, 'sees_truth', False))


def _preview(controller: Controller, env: TrackingVecEnv) -> None:
    """Hand a controller that previews the reference (``set_trajectory``) the episode's
    reference, from the present time."""
    if hasattr(controller, 'set_trajectory') and env.trajectory is not None:
        controller.set_trajectory(env.trajectory, float(np.asarray(env.sim.time).reshape(-1)[0]))


def _estimate_metrics(metrics: dict[str, Any], t: np.ndarray, pose: np.ndarray,
                      estimates: list, slipping: int, settle: float) -> np.ndarray:
    """Add the estimator's RMSE from the truth after ``settle`` and the share of control
    periods with a wheel slipping to ``metrics``; the estimates as an array."""
    est = np.array(estimates)
    after = t >= settle
    err = np.hypot(*(est[after, :2] - pose[after, :2]).T) if after.any() else np.zeros(0)
    metrics['estimate_rmse_m'] = float(np.sqrt(np.mean(err ** 2))) if err.size else 0.0
    metrics['slip_share'] = int(slipping) / max(1, len(t))
    return est


def rollout_plants(controllers: Sequence[Controller], task: TaskConfig,
                   plants: Sequence[PlantDraw], sim_config: SimConfig | None = None,
                   engine: str = 'analytic', seed: int = 0, settle: float = 5.0,
                   ekf: EkfConfig | None = None) -> list[dict[str, Any]]:
    """`rollout` on each realistic plant at once: one environment of ``len(plants)``
    robots (one episode each, the k-th robot on ``plants[k]`` driven by
    ``controllers[k]``, which must not share state), so the per-step work of the
    environment, the sensors and the estimator is done once for all. Each robot's figures
    are those `rollout` gives on its plant, but for the sensors' noise: the batch draws it
    from one stream seeded with ``seed``. ``ekf``: the estimator's noises (None: its
    defaults)."""
    if len(controllers) != len(plants) or not plants:
        raise ValueError(f'give one controller per plant, got {len(controllers)} for '
                         f'{len(plants)}')
    task = dataclasses.replace(task, init_pose_noise=0.0)
    n = len(plants)
    env = TrackingVecEnv(n, task, None, sim_config, None, seed=seed, plant=list(plants),
                         engine=engine, ekf=ekf)
    env.reset()
    for c in controllers:
        c.reset()
        _preview(c, env)
    truth = np.array([_sees_truth(c) for c in controllers])
    rows: list[dict[str, list]] = [{'t': [], 'pose': [], 'ref': [], 'cmd': [], 'est': []}
                                   for _ in range(n)]
    ret, slipping = np.zeros(n), np.zeros(n, dtype=np.int64)
    live = np.ones(n, dtype=bool)
    ref = env.reference()
    cmd = np.zeros((n, 3))
    for _ in range(env.max_steps):
        seen = env.seen_state.copy()
        if truth.any():
            seen[truth] = env.sim.state.reshape(n, 6)[truth]
        obs = observe(task.observation, seen, ref, env.prev_action)
        for i in np.flatnonzero(live):
            cmd[i] = controllers[i].act(obs[i], seen[i], RefSample(*(a[i] for a in ref)))
        _, reward, term, trunc, _ = env.step(cmd / env.action_scale)
        ret[live] += reward[live]
        live &= ~(term | trunc)  # as in `rollout`: the last step of an episode is not kept
        if not live.any():
            break
        state, ref = env.sim.state.reshape(n, 6), env.reference()
        t = np.asarray(env.sim.time).reshape(-1)
        slip = np.asarray(env.sim.last_slipping).reshape(-1) > 0
        for i in np.flatnonzero(live):
            r = rows[i]
            r['t'].append(t[i])
            r['pose'].append(state[i, :3].copy())
            r['ref'].append(ref.pose[i].copy())
            r['cmd'].append(cmd[i].copy())
            r['est'].append(env.seen_state[i, :3].copy())
            slipping[i] += slip[i]
    outs = []
    for i, r in enumerate(rows):
        t, pose, ref_pose, c = (np.array(r['t']), np.array(r['pose']), np.array(r['ref']),
                                np.array(r['cmd']))
        metrics = tracking_metrics(t, pose, ref_pose, c, settle=settle)
        metrics['episode_return'] = float(ret[i])
        est = _estimate_metrics(metrics, t, pose, r['est'], slipping[i], settle)
        outs.append({'metrics': metrics, 't': t, 'pose': pose, 'ref_pose': ref_pose,
                     'command': c, 'estimate': est})
    return outs
