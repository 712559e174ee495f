"""Whether the robot can drive a reference at all (ROS-free).

A reference is feasible when, driven exactly, it never asks for a wheel speed past the
command bound ``SimConfig.wheel_speed_max`` (rad/s, velocity mode) nor for a drive input
past ``RobotParams.u_max``. Both follow from the reference alone: its body-frame velocity
gives the wheel speeds (inverse kinematics, `omni_sim.kinematics`), and its velocity and
acceleration give the inputs the model needs (`omni_sim.dynamics.steady_input`). An
infeasible reference is refused (`InfeasibleReference`, naming the limit, the value, the
bound and the time) rather than tracked badly.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from .dynamics import steady_input
from .kinematics import wheel_speeds, world_to_body
from .params import RobotParams, SimConfig

#: default sampling period of `check_feasible`, s (the physics period).
DEFAULT_DT = 0.005
#: the most samples `check_feasible` takes (5000 s of reference at the default period); a
#: longer reference is refused, so that a check's time and memory stay bounded.
MAX_SAMPLES = 1_000_000
_CHUNK = 50_000  # samples evaluated at once


class InfeasibleReference(ValueError):
    """A reference breaks a limit of the robot.

    :ivar limit: ``'wheel_speed_max'`` or ``'u_max'``. :ivar value: the demand (rad/s or u).
    :ivar bound: the limit's value. :ivar t: when, s. :ivar index: the wheel (0, 1, 2).
    """

    def __init__(self, limit: str, value: float, bound: float, t: float, index: int) -> None:
        self.limit, self.value, self.bound, self.t, self.index = limit, value, bound, t, index
        if limit == 'wheel_speed_max':
            text = (f'wheel {index + 1} speed {value:.1f} rad/s at t = {t:.2f} s exceeds '
                    f'wheel_speed_max = {bound:g} rad/s')
        else:
            text = (f'drive input u{index + 1} = {value:.1f} at t = {t:.2f} s exceeds '
                    f'u_max = {bound:g}')
        super().__init__(text)


@dataclass(frozen=True)
class Feasibility:
    """The demand of a feasible reference and its bounds.

    :param max_wheel_speed: largest |wheel speed| the reference needs, rad/s.
    :param wheel_speed_max: its bound, rad/s.
    :param max_input: largest |u| it needs. :param u_max: its bound.
    """

    max_wheel_speed: float
    wheel_speed_max: float
    max_input: float
    u_max: float

    @property
    def wheel_margin(self) -> float:
        """Share of the wheel-speed bound left unused (0: at the bound)."""
        return 1.0 - self.max_wheel_speed / self.wheel_speed_max

    @property
    def input_margin(self) -> float:
        """Share of the input bound left unused."""
        return 1.0 - self.max_input / self.u_max


def drive_demand(pose: np.ndarray, velocity: np.ndarray, acceleration: np.ndarray,
                 params: RobotParams) -> tuple[np.ndarray, np.ndarray]:
    """Wheel speeds (rad/s) and drive inputs u that driving a reference exactly needs.

    :param pose: ``(..., 3)`` x, y (m), phi (rad). :param velocity: ``(..., 3)`` world-frame
        d/dt of the pose. :param acceleration: ``(..., 3)`` its world-frame d2/dt2.
    :returns: ``(wheel speeds, u)``, each ``(..., 3)``.
    """
    phi, om = pose[..., 2], velocity[..., 2]
    vb = world_to_body(velocity[..., :2], phi)
    ab = world_to_body(acceleration[..., :2], phi)
    vx, vy = vb[..., 0], vb[..., 1]
    # d/dt (R(phi)^T v_world) = R^T a_world + omega (vy, -vx)
    dvx, dvy = ab[..., 0] + om * vy, ab[..., 1] - om * vx
    w = wheel_speeds(np.stack([vx, vy, om], axis=-1), params.r, params.L)
    u = np.stack(steady_input(vx, vy, om, *params.coefficients(), dvx, dvy,
                              acceleration[..., 2]), axis=-1)
    return w, u


def check_feasible(traj, params: RobotParams | None = None, config: SimConfig | None = None,
                   t_end: float | None = None, dt: float | None = None) -> Feasibility:
    """Check that the robot can drive ``traj`` (any kind of `omni_sim.trajectories`).

    :param params: the robot (default `RobotParams()`): ``u_max`` and the model.
    :param config: the drive (default `SimConfig()`): ``wheel_speed_max`` in velocity mode
        (in voltage mode only the input bound applies).
    :param t_end: check ``[0, t_end]`` s (default: the trajectory's ``duration``, a lap for
        periodic kinds; finite kinds rest afterwards).
    :param dt: sampling period, s (default 5 ms).
    :raises InfeasibleReference: at the largest excess of the first limit broken (wheel
        speed first), naming it; ValueError if the reference is not finite, or longer than
        `MAX_SAMPLES` periods.
    :returns: the largest demands and the bounds.
    """
    params = params or RobotParams()
    config = config or SimConfig()
    t_end = float(traj.duration if t_end is None else t_end)
    dt = DEFAULT_DT if dt is None else float(dt)
    if not dt > 0.0:
        raise ValueError(f'dt must be positive, got {dt!r}')
    if not (math.isfinite(t_end) and t_end >= 0.0):
        raise ValueError(f'the reference must last a finite time >= 0, got {t_end!r} s')
    if not t_end / dt <= MAX_SAMPLES - 1:
        raise ValueError(f'the reference is too long to check: {t_end:.6g} s is more than '
                         f'{MAX_SAMPLES} periods of {dt:g} s')
    t = np.linspace(0.0, t_end, max(2, int(np.ceil(t_end / dt)) + 1))
    # the largest |wheel speed| and |u|: (value, t, wheel); the first of equal maxima
    best = {'w': (-1.0, 0.0, 0), 'u': (-1.0, 0.0, 0)}
    for lo in range(0, len(t), _CHUNK):
        tc = t[lo:lo + _CHUNK]
        ref = traj.sample(tc)
        w, u = drive_demand(ref.pose, ref.velocity, ref.acceleration, params)
        if not (np.isfinite(w).all() and np.isfinite(u).all()):
            k = int(np.argmax(~(np.isfinite(w).all(-1) & np.isfinite(u).all(-1))))
            raise ValueError(f'the reference is not finite at t = {tc[k]:.2f} s')
        for key, a in (('w', np.abs(w)), ('u', np.abs(u))):
            k, i = np.unravel_index(int(np.argmax(a)), a.shape)
            if a[k, i] > best[key][0]:
                best[key] = (float(a[k, i]), float(tc[k]), int(i))
    wheel, drive = best['w'], best['u']
    if config.drive_mode == 'velocity' and wheel[0] > config.wheel_speed_max:
        raise InfeasibleReference('wheel_speed_max', wheel[0], config.wheel_speed_max,
                                  wheel[1], wheel[2])
    if drive[0] > params.u_max:
        raise InfeasibleReference('u_max', drive[0], params.u_max, drive[1], drive[2])
    return Feasibility(wheel[0], config.wheel_speed_max, drive[0], params.u_max)


__all__ = ['DEFAULT_DT', 'MAX_SAMPLES', 'Feasibility', 'InfeasibleReference', 'check_feasible',
           'drive_demand']
