"""Reference trajectories (ROS-free): the paper's point-to-point and circle tasks.

Each trajectory maps time since the episode start ``t`` (s, scalar or array) to a
`RefSample`: pose ``[x, y, phi]`` (m, m, rad) in the world frame, velocity
``[dx/dt, dy/dt, dphi/dt]`` and acceleration, both in the world frame.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import NamedTuple

import numpy as np

TASKS = ('point', 'circle')


class RefSample(NamedTuple):
    """Reference at some times; each field has shape ``t.shape + (3,)``."""

    pose: np.ndarray
    velocity: np.ndarray
    acceleration: np.ndarray


def _finite(name: str, value: float, positive: bool = False, nonneg: bool = False) -> None:
    if isinstance(value, bool) or not isinstance(value, (int, float)) or not math.isfinite(value):
        raise ValueError(f'{name} must be a finite number, got {value!r}')
    if positive and value <= 0.0:
        raise ValueError(f'{name} must be positive, got {value!r}')
    if nonneg and value < 0.0:
        raise ValueError(f'{name} must be non-negative, got {value!r}')


@dataclass(frozen=True)
class PointToPoint:
    """Straight line from ``start`` to ``goal`` with a minimum-jerk time profile.

    :param start: start position (x, y), m.
    :param goal: goal position (x, y), m. The paper's reward windows imply (1, 1).
    :param duration: time to travel the line, s; 0 makes the reference a step to the
        goal (the paper's set-point task).
    :param heading: reference heading, rad, held constant (the robot is holonomic).
    """

    start: tuple[float, float] = (0.0, 0.0)
    goal: tuple[float, float] = (1.0, 1.0)
    duration: float = 3.0
    heading: float = 0.0

    def __post_init__(self) -> None:
        for name in ('start', 'goal'):
            pair = getattr(self, name)
            if len(pair) != 2:
                raise ValueError(f'{name} must be (x, y), got {pair!r}')
            for v in pair:
                _finite(name, v)
        _finite('duration', self.duration, nonneg=True)
        _finite('heading', self.heading)

    def sample(self, t: np.ndarray | float) -> RefSample:
        t = np.asarray(t, dtype=float)
        p0, p1 = np.asarray(self.start, dtype=float), np.asarray(self.goal, dtype=float)
        if self.duration > 0.0:
            tau = np.clip(t / self.duration, 0.0, 1.0)
            s = tau**3 * (10.0 - 15.0 * tau + 6.0 * tau**2)
            ds = 30.0 * tau**2 * (1.0 - tau) ** 2 / self.duration
            dds = 60.0 * tau * (1.0 - tau) * (1.0 - 2.0 * tau) / self.duration**2
        else:
            s, ds, dds = np.ones_like(t), np.zeros_like(t), np.zeros_like(t)
        d = p1 - p0
        pose = np.stack([p0[0] + s * d[0], p0[1] + s * d[1],
                         np.full_like(t, self.heading)], axis=-1)
        vel = np.stack([ds * d[0], ds * d[1], np.zeros_like(t)], axis=-1)
        acc = np.stack([dds * d[0], dds * d[1], np.zeros_like(t)], axis=-1)
        return RefSample(pose, vel, acc)

    def path(self, num: int = 50) -> np.ndarray:
        """Poses along the whole trajectory, shape ``(num, 3)``, for viewers."""
        return self.sample(np.linspace(0.0, max(self.duration, 1e-9), num)).pose


@dataclass(frozen=True)
class Circle:
    """``x = cx + R sin(w t + phase)``, ``y = cy + R cos(w t + phase)`` (paper section 5).

    :param radius: R, m.
    :param omega: angular rate w along the circle, rad/s (positive: clockwise seen from
        above, as the paper's formula runs).
    :param center: (cx, cy), m.
    :param phase: phase at t = 0, rad.
    :param heading: reference heading, rad, held constant.
    """

    radius: float = 1.0
    omega: float = 0.5
    center: tuple[float, float] = (0.0, 0.0)
    phase: float = 0.0
    heading: float = 0.0

    def __post_init__(self) -> None:
        _finite('radius', self.radius, positive=True)
        _finite('omega', self.omega)
        if self.omega == 0.0:
            raise ValueError('omega must be non-zero')
        if len(self.center) != 2:
            raise ValueError(f'center must be (x, y), got {self.center!r}')
        for v in self.center:
            _finite('center', v)
        _finite('phase', self.phase)
        _finite('heading', self.heading)

    def sample(self, t: np.ndarray | float) -> RefSample:
        t = np.asarray(t, dtype=float)
        R, w = self.radius, self.omega
        a = w * t + self.phase
        s, c = np.sin(a), np.cos(a)
        zero = np.zeros_like(t)
        pose = np.stack([self.center[0] + R * s, self.center[1] + R * c,
                         np.full_like(t, self.heading)], axis=-1)
        vel = np.stack([R * w * c, -R * w * s, zero], axis=-1)
        acc = np.stack([-R * w * w * s, -R * w * w * c, zero], axis=-1)
        return RefSample(pose, vel, acc)

    def path(self, num: int = 100) -> np.ndarray:
        """Poses along one lap, shape ``(num, 3)``, for viewers."""
        return self.sample(np.linspace(0.0, 2.0 * math.pi / abs(self.omega), num)).pose


Trajectory = PointToPoint | Circle


def make_trajectory(task: str, **kwargs: object) -> Trajectory:
    """Build the trajectory of ``task`` ('point' or 'circle') with its parameters."""
    if task == 'point':
        return PointToPoint(**kwargs)  # type: ignore[arg-type]
    if task == 'circle':
        return Circle(**kwargs)  # type: ignore[arg-type]
    raise ValueError(f'task must be one of {TASKS}, got {task!r}')
