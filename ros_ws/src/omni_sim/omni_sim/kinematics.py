"""Wheel kinematics of the 3-wheel omnidirectional robot (paper eqs. 13-15), ROS-free.

    r w1 = -1/2 vx + sqrt(3)/2 vy + L omega
    r w2 = -1/2 vx - sqrt(3)/2 vy + L omega
    r w3 =       vx               + L omega

All functions take arrays whose last axis holds the three values and broadcast over any
leading axes (one robot or a batch).
"""

from __future__ import annotations

import numpy as np

from omni_msgs_util.metrics import wrap_angle  # noqa: F401  (one definition, shared with metrics)

SQRT3 = float(np.sqrt(3.0))


def wheel_matrix(r: float, L: float) -> np.ndarray:
    """J with ``w = J @ [vx, vy, omega]`` (wheel rad/s from body m/s and rad/s)."""
    return np.array([
        [-0.5, SQRT3 / 2.0, L],
        [-0.5, -SQRT3 / 2.0, L],
        [1.0, 0.0, L],
    ]) / r


def body_matrix(r: float, L: float) -> np.ndarray:
    """J^-1 with ``[vx, vy, omega] = J^-1 @ w``."""
    return np.array([
        [-1.0 / 3.0, -1.0 / 3.0, 2.0 / 3.0],
        [1.0 / SQRT3, -1.0 / SQRT3, 0.0],
        [1.0 / (3.0 * L), 1.0 / (3.0 * L), 1.0 / (3.0 * L)],
    ]) * r


def wheel_speeds(body_velocity: np.ndarray, r: float, L: float) -> np.ndarray:
    """Wheel angular velocities (rad/s) from body velocities [vx, vy, omega]."""
    return np.asarray(body_velocity, dtype=float) @ wheel_matrix(r, L).T


def body_velocity(wheel_speed: np.ndarray, r: float, L: float) -> np.ndarray:
    """Body velocities [vx (m/s), vy (m/s), omega (rad/s)] from wheel speeds (rad/s)."""
    return np.asarray(wheel_speed, dtype=float) @ body_matrix(r, L).T


def world_to_body(vec_xy: np.ndarray, phi: np.ndarray) -> np.ndarray:
    """Rotate world-frame 2-vectors (last axis) into the robot frame at heading phi."""
    vec_xy = np.asarray(vec_xy, dtype=float)
    c, s = np.cos(phi), np.sin(phi)
    return np.stack([c * vec_xy[..., 0] + s * vec_xy[..., 1],
                     -s * vec_xy[..., 0] + c * vec_xy[..., 1]], axis=-1)


def body_to_world(vec_xy: np.ndarray, phi: np.ndarray) -> np.ndarray:
    """Rotate robot-frame 2-vectors (last axis) into the world frame: R(phi) v."""
    vec_xy = np.asarray(vec_xy, dtype=float)
    c, s = np.cos(phi), np.sin(phi)
    return np.stack([c * vec_xy[..., 0] - s * vec_xy[..., 1],
                     s * vec_xy[..., 0] + c * vec_xy[..., 1]], axis=-1)
