"""Robot and simulator parameters (ROS-free).

`RobotParams` is Table 1 of the paper plus the input bound; the coefficients of the
corrected model (a1, a2, a3, b1, b2) are derived from it. `SimConfig` holds the
integration and drive settings. Both are frozen and validated on construction: a bad
value raises `ValueError` naming the parameter.
"""

from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass, field

import numpy as np

DRIVE_MODES = ('velocity', 'voltage')


def _check_positive(owner: object, names: tuple[str, ...]) -> None:
    for name in names:
        value = getattr(owner, name)
        if isinstance(value, bool) or not isinstance(value, (int, float)):
            raise ValueError(f'{name} must be a number, got {value!r}')
        if not math.isfinite(value) or value <= 0.0:
            raise ValueError(f'{name} must be positive and finite, got {value!r}')


@dataclass(frozen=True)
class RobotParams:
    """Physical parameters of the 3-wheel omnidirectional robot (paper, Table 1).

    :param I_v: moment of inertia of the robot about its centre, kg m^2.
    :param M: mass of the robot, kg.
    :param L: distance from the centre to each wheel, m.
    :param k: drive gain from input u to wheel torque (N m per unit of u).
    :param c: viscous friction of each wheel, kg m^2/s.
    :param I_w: moment of inertia of each wheel (the paper's I_R), kg m^2.
    :param r: wheel radius, m.
    :param u_max: bound on each wheel's drive input |u_i| (the paper gives none).
    """

    I_v: float = 11.25
    M: float = 9.4
    L: float = 0.178
    k: float = 0.448
    c: float = 0.1889
    I_w: float = 0.02108
    r: float = 0.0245
    u_max: float = 20.0

    def __post_init__(self) -> None:
        _check_positive(self, tuple(f.name for f in dataclasses.fields(self)))

    @property
    def a1(self) -> float:
        """Translational damping of the body velocity, 1/s."""
        return -3.0 * self.c / (3.0 * self.I_w + 2.0 * self.M * self.r**2)

    @property
    def a2(self) -> float:
        """Coupling between translation and rotation (dimensionless)."""
        return 2.0 * self.M * self.r**2 / (3.0 * self.I_w + 2.0 * self.M * self.r**2)

    @property
    def a3(self) -> float:
        """Rotational damping, 1/s."""
        return -3.0 * self.c * self.L**2 / (3.0 * self.I_w * self.L**2 + self.I_v * self.r**2)

    @property
    def b1(self) -> float:
        """Input gain of the translational accelerations (m/s^2 per unit of u)."""
        return self.k * self.r / (3.0 * self.I_w + 2.0 * self.M * self.r**2)

    @property
    def b2(self) -> float:
        """Input gain of the angular acceleration (rad/s^2 per unit of u)."""
        return self.k * self.r * self.L / (3.0 * self.I_w * self.L**2 + self.I_v * self.r**2)

    def coefficients(self) -> tuple[float, float, float, float, float]:
        """(a1, a2, a3, b1, b2) of the corrected model."""
        return (self.a1, self.a2, self.a3, self.b1, self.b2)

    def scaled(self, **factors: float) -> RobotParams:
        """A copy with some parameters multiplied, e.g. ``scaled(M=1.2, c=0.8)``."""
        unknown = set(factors) - {f.name for f in dataclasses.fields(self)}
        if unknown:
            raise ValueError(f'unknown robot parameter(s): {sorted(unknown)}')
        return dataclasses.replace(
            self, **{name: getattr(self, name) * f for name, f in factors.items()})


@dataclass(frozen=True)
class SimConfig:
    """Integration and drive settings of the simulator.

    :param physics_dt: RK4 integration period, s.
    :param control_dt: control period (one command is held for it), s; an integer
        multiple of ``physics_dt``.
    :param drive_mode: ``'velocity'``: commands are wheel angular-velocity setpoints,
        rad/s, turned into u by the per-wheel drive; ``'voltage'``: commands are u itself.
    :param wheel_speed_max: bound on commanded wheel speeds |w_i|, rad/s (velocity mode).
    :param drive_kp: proportional gain of the wheel-speed loop, u per rad/s.
    :param drive_ki: integral gain of the wheel-speed loop, u per rad.
    :param drive_feedforward: add the model's steady-state input for the setpoint.
    """

    physics_dt: float = 0.005
    control_dt: float = 0.02
    drive_mode: str = 'velocity'
    wheel_speed_max: float = 40.0
    drive_kp: float = 1.5
    drive_ki: float = 5.0
    drive_feedforward: bool = True
    substeps: int = field(init=False)

    def __post_init__(self) -> None:
        _check_positive(self, ('physics_dt', 'control_dt', 'wheel_speed_max'))
        for name in ('drive_kp', 'drive_ki'):
            value = getattr(self, name)
            if isinstance(value, bool) or not isinstance(value, (int, float)) \
                    or not math.isfinite(value) or value < 0.0:
                raise ValueError(f'{name} must be a non-negative number, got {value!r}')
        if self.drive_mode not in DRIVE_MODES:
            raise ValueError(f'drive_mode must be one of {DRIVE_MODES}, got {self.drive_mode!r}')
        ratio = self.control_dt / self.physics_dt
        n = round(ratio)
        if n < 1 or abs(ratio - n) > 1e-9 * max(1.0, ratio):
            raise ValueError(
                f'control_dt ({self.control_dt}) must be an integer multiple of '
                f'physics_dt ({self.physics_dt})')
        object.__setattr__(self, 'substeps', n)


#: The parameters the robust evaluation and the domain randomisation perturb: mass,
#: inertias and friction.
PERTURBED = ('M', 'I_v', 'I_w', 'c')


def perturbed_params(seed: int | np.random.Generator, fraction: float) -> RobotParams:
    """`RobotParams()` with each of `PERTURBED` scaled by a factor drawn uniformly in
    [1 - ``fraction``, 1 + ``fraction``], in that order, from ``numpy.random.default_rng(seed)``
    (a seed, or a generator that is drawn from and advanced)."""
    rng = np.random.default_rng(seed)
    return RobotParams().scaled(**{n: float(rng.uniform(1 - fraction, 1 + fraction))
                                   for n in PERTURBED})
