"""Deterministic evaluation of a controller or a learned policy on the task (ROS-free).

A *controller* here is anything with ``act(obs, state, ref) -> wheel speeds (rad/s)``
for one robot: `PolicyController` wraps a learned actor (it reads the observation), the
classical ones read the state and the reference. The rollout starts at rest where the
task starts the robot (``TaskConfig.start``: the origin, or on the reference), runs one
episode, and measures with `omni_msgs_util.metrics.tracking_metrics`.
"""

from __future__ import annotations

import dataclasses
from collections.abc import Callable
from dataclasses import dataclass
from typing import Any, Protocol

import numpy as np

from omni_msgs_util.metrics import tracking_metrics
from omni_sim.params import RobotParams, SimConfig
from omni_sim.tracking import TaskConfig, TrackingVecEnv, observe
from omni_sim.trajectories import RefSample


class Controller(Protocol):
    def act(self, obs: np.ndarray, state: np.ndarray, ref: RefSample) -> np.ndarray: ...

    def reset(self) -> None: ...


def saturate(command: np.ndarray, bound: float, how: str = 'clip') -> np.ndarray:
    """Wheel commands ``(..., 3)`` brought within ``bound``: ``'clip'`` clips each wheel;
    ``'scale'`` divides each robot's three by one factor (the largest over the bound), which
    keeps the direction of the body twist they make."""
    if how == 'clip':
        return np.clip(command, -bound, bound)
    peak = np.abs(command).max(axis=-1, keepdims=True)
    return command * np.minimum(1.0, bound / np.maximum(peak, 1e-300))


class PolicyController:
    """A policy on normalised actions (``obs -> [-1, 1]^3``) as a controller.

    :param policy: the policy. :param action_scale: command per unit of action (rad/s).
    :param base: a residual policy's base controller (`omni_ddpg_agent.residual`): the
        command is then ``clip(base.act(...) + residual_scale * action_scale * policy(obs),
        -action_scale, action_scale)``, and the base's alone while the base is at
        standstill (`omni_ddpg_agent.controllers.WorldPID.at_standstill`: the reference
        has stood still for its ``standstill_after``; the policy is not run then); None:
        ``action_scale * policy(obs)``.
    :param residual_scale: the residual's share of the command range.
    :param observe: values to append to the observation before the policy sees it (the
        base's integral, `omni_ddpg_agent.residual.Residual.observe_integral`); None: none.
    """

    def __init__(self, policy: Callable[[np.ndarray], np.ndarray], action_scale: float,
                 base: Controller | None = None, residual_scale: float = 1.0,
                 saturation: str = 'clip',
                 observe: Callable[[], np.ndarray] | None = None) -> None:
        self.policy, self.action_scale = policy, action_scale
        self.base, self.residual_scale = base, residual_scale
        self.saturation, self.observe = saturation, observe

    def act(self, obs: np.ndarray, state: np.ndarray, ref: RefSample) -> np.ndarray:
        if self.observe is not None:
            obs = np.concatenate([obs, self.observe()]).astype(np.float32)
        if self.base is None:
            return np.asarray(self.policy(obs), dtype=np.float64) * self.action_scale
        base = self.base.act(obs, state, ref)
        if getattr(self.base, 'at_standstill', False):
            return saturate(base, self.action_scale, self.saturation)
        a = np.clip(np.asarray(self.policy(obs), dtype=np.float64), -1.0, 1.0)
        cmd = base + self.residual_scale * self.action_scale * a
        return saturate(cmd, self.action_scale, self.saturation)

    def reset(self) -> None:
        if self.base is not None:
            self.base.reset()


@dataclass
class Plant:
    """The simulated robot an evaluation runs on.

    :param params: the plant's parameters (perturbed for robustness studies).
    :param drive_params: the model the drive's feedforward uses (the nominal one).
    :param odom_noise: std of the noise on the state the controller sees
        (x, y in m, phi in rad, velocities in m/s and rad/s).
    """

    params: RobotParams | None = None
    drive_params: RobotParams | None = None
    sim_config: SimConfig | None = None
    odom_noise: float = 0.0
    seed: int = 0


def rollout(controller: Controller, task: TaskConfig, plant: Plant | None = None,
            settle: float = 5.0) -> dict[str, Any]:
    """One deterministic episode from rest at the task's start pose (no start-pose noise);
    metrics and the trajectory."""
    plant = plant or Plant()
    task = dataclasses.replace(task, init_pose_noise=0.0)
    env = TrackingVecEnv(1, task, plant.params, plant.sim_config, plant.drive_params)
    rng = np.random.default_rng(plant.seed)
    env.reset()
    controller.reset()
    times, poses, refs, cmds, ret = [], [], [], [], 0.0
    state, ref = env.sim.state, env.reference()
    for _ in range(env.max_steps):
        seen = state.copy()
        if plant.odom_noise > 0.0:
            seen = seen + rng.normal(0.0, plant.odom_noise, size=seen.shape)
        obs = observe(task.observation, seen, ref, env.prev_action)
        cmd = np.asarray(controller.act(obs[0], seen[0], RefSample(*(a[0] for a in ref))),
                         dtype=np.float64)
        _, reward, term, trunc, _ = env.step((cmd / env.action_scale)[None, :])
        ret += float(reward[0])
        if term[0] or trunc[0]:
            # the env has already restarted the episode (same-step autoreset), so its state
            # is the next start: this last step is not recorded, and the trajectory ends
            # one control step before the episode does (the return includes that step).
            break
        state, ref = env.sim.state, env.reference()
        times.append(env.sim.time[0])
        poses.append(state[0, :3])
        refs.append(ref.pose[0])
        cmds.append(cmd)
    t, pose, ref_pose, cmd = (np.array(times), np.array(poses), np.array(refs),
                              np.array(cmds))
    metrics = tracking_metrics(t, pose, ref_pose, cmd, settle=settle)
    metrics['episode_return'] = ret
    return {'metrics': metrics, 't': t, 'pose': pose, 'ref_pose': ref_pose, 'command': cmd}
