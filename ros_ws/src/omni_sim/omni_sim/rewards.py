"""Rewards for the tracking tasks (ROS-free), vectorised over a batch of robots.

* ``r1``, ``r2``: the paper's rewards (section 4.3) exactly as printed:

      R1 = r1 + r2,  r1 = -2 (x_e^2 + y_e^2) + 2 [0.9 < x < 1.1] + 2 [0.9 < y < 1.1]
                          + 2 [theta < 2]
      R2 = r3 + r2,  r3 = 0.01 ((1/|x_e| if |x_e| > 0.05 else 50)
                                + (1/|y_e| if |y_e| > 0.05 else 50))
      r2 = -20 if |x| >= 5 or |y| >= 5 else 0

  (the windows of R1 reward being near (1, 1) whatever the task: they only make
  sense for the point task).
* ``tracking`` (default):

      -(w_pos |e_p| + w_log ln(1 + |e_p| / e0) + w_heading |e_phi|
        + w_heading_log ln(1 + |e_phi| / phi0) + w_rate |a - a_prev|^2)  plus r2.

  The distance, not its square, keeps a gradient down to zero error, and the logarithmic
  terms make it steeper still within about ``e0`` (1 cm) and ``phi0`` (0.01 rad), which
  is what precise tracking needs: the difference between a 1 cm and a 2 cm policy is
  then large in the critic's values. The action-rate term (on normalised actions) damps
  chatter. Weights in `TrackingReward`.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

REWARDS = ('tracking', 'r1', 'r2')
OUT_OF_BOUNDS_PENALTY = -20.0


@dataclass(frozen=True)
class TrackingReward:
    """Weights of the default reward.

    :param w_pos: per metre of position error.
    :param w_log: weight of ``ln(1 + |e_p| / e0)``. :param e0: m.
    :param w_heading: per radian of heading error.
    :param w_heading_log: weight of ``ln(1 + |e_phi| / phi0)``. :param phi0: rad.
    :param w_rate: per squared change of the normalised action between steps.
    """

    w_pos: float = 10.0
    w_log: float = 1.0
    e0: float = 0.01
    w_heading: float = 2.0
    w_heading_log: float = 0.5
    phi0: float = 0.01
    w_rate: float = 0.05


def out_of_bounds(x: np.ndarray, y: np.ndarray, bound: float = 5.0) -> np.ndarray:
    """The paper's episode end: |x| or |y| at or past ``bound`` (m)."""
    return (np.abs(x) >= bound) | (np.abs(y) >= bound)


def paper_r1(x, y, theta, x_e, y_e, bound: float = 5.0) -> np.ndarray:
    """The paper's R1 = r1 + r2 (as printed)."""
    r1 = (-2.0 * (x_e**2 + y_e**2)
          + 2.0 * ((0.9 < x) & (x < 1.1))
          + 2.0 * ((0.9 < y) & (y < 1.1))
          + 2.0 * (theta < 2.0))
    return r1 + OUT_OF_BOUNDS_PENALTY * out_of_bounds(x, y, bound)


def paper_r2(x, y, x_e, y_e, bound: float = 5.0) -> np.ndarray:
    """The paper's R2 = r3 + r2 (as printed)."""
    ax, ay = np.abs(x_e), np.abs(y_e)
    with np.errstate(divide='ignore'):
        rx = np.where(ax > 0.05, 1.0 / np.maximum(ax, 0.05), 50.0)
        ry = np.where(ay > 0.05, 1.0 / np.maximum(ay, 0.05), 50.0)
    return 0.01 * (rx + ry) + OUT_OF_BOUNDS_PENALTY * out_of_bounds(x, y, bound)


def tracking_reward(x, y, x_e, y_e, phi_e, action, prev_action,
                    weights: TrackingReward = TrackingReward(),
                    bound: float = 5.0) -> np.ndarray:
    """The default reward (see the module docstring)."""
    w = weights
    dist, head = np.hypot(x_e, y_e), np.abs(phi_e)
    rate = np.sum((np.asarray(action) - np.asarray(prev_action)) ** 2, axis=-1)
    r = -(w.w_pos * dist + w.w_log * np.log1p(dist / w.e0) + w.w_heading * head
          + w.w_heading_log * np.log1p(head / w.phi0) + w.w_rate * rate)
    return r + OUT_OF_BOUNDS_PENALTY * out_of_bounds(x, y, bound)
