"""Classical tracking controllers on the same interface as a learned policy (ROS-free).

A controller maps the robot state ``[x, y, phi, vx, vy, omega]`` and the reference
(pose, velocity, acceleration in the world frame, see `omni_sim.trajectories`) to three
wheel-speed commands in rad/s. Everything broadcasts over a leading batch axis.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from omni_sim.kinematics import wheel_matrix, wrap_angle
from omni_sim.params import RobotParams


@dataclass
class WorldPID:
    """World-frame PID on position with velocity feedforward, then inverse kinematics.

    ``v_world = v_ref + kp e + ki int(e) + kd de/dt``, ``omega = omega_ref + kp_phi e_phi``,
    rotated into the robot frame and turned into wheel speeds with eqs. 13-15, then
    clipped to ``wheel_speed_max``: what a ROS user would put in front of the robot.

    :param kp: position gain, 1/s. :param ki: integral gain, 1/s^2. :param kd: derivative
        gain (on the error), dimensionless. :param kp_phi: heading gain, 1/s.
    :param dt: control period, s (for the integral and derivative).
    :param wheel_speed_max: command bound, rad/s.
    """

    kp: float = 4.0
    ki: float = 1.0
    kd: float = 0.0
    kp_phi: float = 4.0
    dt: float = 0.02
    wheel_speed_max: float = 40.0
    params: RobotParams = field(default_factory=RobotParams)

    def __post_init__(self) -> None:
        self._J = wheel_matrix(self.params.r, self.params.L)
        self.reset()

    def reset(self) -> None:
        self._integral: np.ndarray | float = 0.0
        self._prev_error: np.ndarray | None = None

    def __call__(self, state: np.ndarray, ref_pose: np.ndarray, ref_vel: np.ndarray,
                 ref_acc: np.ndarray | None = None) -> np.ndarray:
        state = np.asarray(state, dtype=float)
        e = np.asarray(ref_pose, dtype=float)[..., :2] - state[..., :2]
        ephi = wrap_angle(np.asarray(ref_pose)[..., 2] - state[..., 2])
        self._integral = self._integral + e * self.dt
        de = np.zeros_like(e) if self._prev_error is None else (e - self._prev_error) / self.dt
        self._prev_error = e
        v = np.asarray(ref_vel, dtype=float)[..., :2] + self.kp * e + self.ki * self._integral \
            + self.kd * de
        om = np.asarray(ref_vel, dtype=float)[..., 2] + self.kp_phi * ephi
        phi = state[..., 2]
        c, s = np.cos(phi), np.sin(phi)
        body = np.stack([c * v[..., 0] + s * v[..., 1], -s * v[..., 0] + c * v[..., 1], om],
                        axis=-1)
        return np.clip(body @ self._J.T, -self.wheel_speed_max, self.wheel_speed_max)
