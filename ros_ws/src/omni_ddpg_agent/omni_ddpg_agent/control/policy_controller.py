"""A learned policy as a controller, and the residual's sum (ROS-free, no torch).

A *controller* is anything with ``act(obs, state, ref) -> command`` for one robot (wheel
speeds in rad/s for the velocity drive, the model's inputs u for the voltage drive) and
``reset()``: `PolicyController` wraps a learned actor (it reads the observation), the
classical ones (`omni_ddpg_agent.control.controllers`) read the state and the reference.

`residual_command` is the one place where a residual actor's action meets its base
controller's command: deployment (`PolicyController`) and training
(`omni_ddpg_agent.control.residual.ResidualVecEnv`) both call it, so that they cannot
disagree on the sum, the bound or the standstill gate.
"""

from __future__ import annotations

from collections.abc import Callable
from typing import Protocol

import numpy as np

from omni_sim.trajectories import RefSample

#: How a total command past the bound is brought back (`saturate`).
SATURATIONS = ('clip', 'scale')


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


def residual_command(base: np.ndarray, action: np.ndarray, residual_scale: float,
                     bound: float, saturation: str = 'clip',
                     standstill: np.ndarray | bool = False) -> np.ndarray:
    """The command a residual actor sends: ``saturate(base + residual_scale * bound * a)``
    with ``a`` the action clipped to [-1, 1], and the base's command alone where the base is
    at standstill (`omni_ddpg_agent.control.controllers.WorldPID.at_standstill`).

    :param base: the base controller's commands, ``(..., 3)`` (rad/s).
    :param action: the actor's actions, the same shape (normalised units).
    :param residual_scale: the residual's share of the command range.
    :param bound: the command bound (rad/s), which is also the action's scale.
    :param standstill: one bool, or one per robot.
    """
    a = np.clip(np.asarray(action, dtype=np.float64).reshape(np.shape(base)), -1.0, 1.0)
    a = np.where(np.asarray(standstill)[..., None], 0.0, a)
    return saturate(base + residual_scale * bound * a, bound, saturation)


class PolicyController:
    """A policy on normalised actions (``obs -> [-1, 1]^3``) as a controller.

    :param policy: the policy. :param action_scale: command per unit of action (rad/s).
    :param base: a residual policy's base controller (`omni_ddpg_agent.control.residual`):
        the command is then `residual_command` of the base's and the policy's, the policy
        not run while the base is at standstill; None: ``action_scale * policy(obs)``.
    :param residual_scale: the residual's share of the command range.
    :param saturation: ``'clip'`` or ``'scale'`` (`saturate`).
    :param observe: the values to append to the observation before the policy sees it, from
        the observation (`omni_ddpg_agent.control.residual.ResidualObservation`: the base's
        integral, the history), reset with the controller where it has ``reset``; None:
        none.
    """

    def __init__(self, policy: Callable[[np.ndarray], np.ndarray], action_scale: float,
                 base: Controller | None = None, residual_scale: float = 1.0,
                 saturation: str = 'clip',
                 observe: Callable[[np.ndarray], np.ndarray] | None = None) -> None:
        self.policy, self.action_scale = policy, action_scale
        self.base, self.residual_scale = base, residual_scale
        self.saturation, self.observe = saturation, observe

    def act(self, obs: np.ndarray, state: np.ndarray, ref: RefSample) -> np.ndarray:
        if self.observe is not None:
            obs = np.concatenate([obs, self.observe(obs)]).astype(np.float32)
        if self.base is None:
            return np.asarray(self.policy(obs), dtype=np.float64) * self.action_scale
        base = self.base.act(obs, state, ref)
        standstill = bool(getattr(self.base, 'at_standstill', False))
        action = np.zeros(3) if standstill else self.policy(obs)  # not run at standstill
        return residual_command(base, action, self.residual_scale, self.action_scale,
                                self.saturation, standstill)

    def reset(self) -> None:
        if self.base is not None:
            self.base.reset()
        if hasattr(self.observe, 'reset'):
            self.observe.reset()
