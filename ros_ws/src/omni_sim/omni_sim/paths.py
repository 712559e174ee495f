"""Waypoint paths, random smooth references and path following (ROS-free).

Two kinds of reference (registered with `omni_sim.trajectories.register`; built by name
with `omni_sim.references.make_trajectory`):

* ``'waypoints'`` (`Waypoints`): a polyline time-parameterised under a speed and an
  acceleration limit, from rest to rest, with continuous velocity; corners are blended
  by circular arcs (or the path stops at each waypoint).
* ``'random'`` (`RandomSmooth`): a seeded, band-limited random reference with bounded
  speed, acceleration and curvature: the training distribution of the general controller.

`PathFollower` turns a planner's path (the poses of a ``nav_msgs/Path``, as arrays) into
a ``'waypoints'`` reference from the robot's current pose, or rejects it with a reason
(`PathRejected`) and counts the rejections per reason; `reference_node` is its wiring.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass, field
from typing import Any, ClassVar

import numpy as np

from .feasibility import InfeasibleReference, check_feasible, drive_demand
from .params import RobotParams, SimConfig
from .trajectories import Planar, PlanarTrajectory, _finite, _pair, register

_LINE, _ARC = 0, 1
#: two consecutive points closer than this are the same point, m.
SAME_POINT = 1e-6


def _points(name: str, value: Any) -> tuple[tuple[float, float], ...]:
    """``value`` as a tuple of (x, y) pairs, checked: at least two, finite, no repeats."""
    if isinstance(value, np.ndarray):
        value = value.tolist()
    if not isinstance(value, (tuple, list)) or len(value) < 2:
        raise ValueError(f'{name} must be a list of at least two (x, y) points, got {value!r}')
    out = []
    for i, p in enumerate(value):
        if isinstance(p, np.ndarray):
            p = p.tolist()
        _pair(f'{name}[{i}]', p)
        out.append((float(p[0]), float(p[1])))
    for i in range(1, len(out)):
        if math.dist(out[i], out[i - 1]) < SAME_POINT:
            raise ValueError(f'{name}[{i}] repeats {name}[{i - 1}] ({out[i]!r}): consecutive '
                             'points must differ')
    return tuple(out)


@register
@dataclass(frozen=True)
class Waypoints(PlanarTrajectory):
    """A polyline through ``points``, driven from rest to rest under speed and acceleration
    limits, with continuous velocity.

    On each straight piece the speed follows a trapezoid (accelerate at ``max_accel``,
    cruise at ``max_speed``, decelerate). With ``stop_at_waypoints`` it comes to rest at
    every waypoint. Without, each corner is cut by a circular arc of radius at most
    ``corner_radius`` (smaller where the neighbouring segments are short: an arc takes at
    most half of each), driven at the constant speed ``min(max_speed, sqrt(max_accel r))``
    so that the centripetal acceleration v^2/r stays within ``max_accel``; a reversal (a
    turn of 180 degrees) is a stop. The speed at each corner is lowered where needed so
    that the pieces between can reach it. ``|v| <= max_speed`` and ``|a| <= max_accel``
    everywhere; the acceleration jumps where pieces join (`joins`).

    :param points: the waypoints ((x, y) pairs, m), at least two, consecutive ones distinct.
    :param max_speed: speed limit, m/s. :param max_accel: acceleration limit, m/s^2.
    :param stop_at_waypoints: stop at every waypoint (no blending).
    :param corner_radius: largest blend radius at a corner, m.
    :param heading: reference heading (default: constant 0 rad).
    """

    kind: ClassVar[str] = 'waypoints'
    points: tuple[tuple[float, float], ...] = ((0.0, 0.0), (1.0, 0.0), (1.0, 1.0), (0.0, 1.0))
    max_speed: float = 0.5
    max_accel: float = 0.5
    stop_at_waypoints: bool = False
    corner_radius: float = 0.2

    def _validate(self) -> None:
        object.__setattr__(self, 'points', _points('points', self.points))
        _finite('max_speed', self.max_speed, positive=True)
        _finite('max_accel', self.max_accel, positive=True)
        _finite('corner_radius', self.corner_radius, positive=True)
        if not isinstance(self.stop_at_waypoints, bool):
            raise ValueError(f'stop_at_waypoints must be true or false, got '
                             f'{self.stop_at_waypoints!r}')
        object.__setattr__(self, '_pieces', self._build())

    # --- construction ----------------------------------------------------------------------

    def _corners(self, P: np.ndarray, dirs: np.ndarray, lens: np.ndarray):
        """Per waypoint: tangent length l (m), arc radius r (m, 0: no arc), turn angle
        (rad), turn sign, and the speed limit there (m/s)."""
        K = len(P)
        ell, rad, turn, sign = (np.zeros(K) for _ in range(4))
        vlim = np.zeros(K)
        for i in range(1, K - 1):
            d_in, d_out = dirs[i - 1], dirs[i]
            th = math.acos(max(-1.0, min(1.0, float(d_in @ d_out))))
            if self.stop_at_waypoints or th > math.pi - 1e-6:
                continue  # rest here
            if th < 1e-9:  # straight on
                vlim[i] = self.max_speed
                continue
            half = math.tan(th / 2.0)
            rad[i] = min(self.corner_radius, 0.5 * min(lens[i - 1], lens[i]) / half)
            ell[i], turn[i] = rad[i] * half, th
            sign[i] = 1.0 if d_in[0] * d_out[1] - d_in[1] * d_out[0] > 0.0 else -1.0
            vlim[i] = min(self.max_speed, math.sqrt(self.max_accel * rad[i]))
        return ell, rad, turn, sign, vlim

    def _build(self) -> dict[str, np.ndarray]:
        P = np.asarray(self.points, dtype=float)
        seg = np.diff(P, axis=0)
        lens = np.hypot(seg[:, 0], seg[:, 1])
        dirs = seg / lens[:, None]
        ell, rad, turn, sign, v = self._corners(P, dirs, lens)
        A, vmax = self.max_accel, self.max_speed
        line = np.maximum(lens - ell[:-1] - ell[1:], 0.0)
        for i in range(1, len(P)):  # forward and backward passes: reachable corner speeds
            v[i] = min(v[i], math.sqrt(v[i - 1] ** 2 + 2.0 * A * line[i - 1]))
        for i in range(len(P) - 2, -1, -1):
            v[i] = min(v[i], math.sqrt(v[i + 1] ** 2 + 2.0 * A * line[i]))
        rows: list[tuple] = []  # kind, duration, p0, u, v0, a, centre, r, alpha0, w

        def add_line(p0, u, v0, a, dur):
            if dur > 1e-12:
                rows.append((_LINE, dur, p0, u, v0, a, (0.0, 0.0), 0.0, 0.0, 0.0))

        for i in range(len(P) - 1):
            u, s, v0, v1 = dirs[i], line[i], v[i], v[i + 1]
            a_pt = P[i] + ell[i] * u
            vp = min(vmax, math.sqrt((2.0 * A * s + v0 * v0 + v1 * v1) / 2.0))
            vp = max(vp, v0, v1)
            d1, d3 = (vp * vp - v0 * v0) / (2.0 * A), (vp * vp - v1 * v1) / (2.0 * A)
            d2 = max(s - d1 - d3, 0.0)
            add_line(a_pt, u, v0, A, (vp - v0) / A)
            add_line(a_pt + d1 * u, u, vp, 0.0, d2 / vp if vp > 0.0 else 0.0)
            add_line(a_pt + (d1 + d2) * u, u, vp, -A, (vp - v1) / A)
            j = i + 1
            if rad[j] > 0.0 and v[j] > 0.0:  # the arc at the next waypoint
                b_pt = P[j] - ell[j] * u
                centre = b_pt + sign[j] * rad[j] * np.array([-u[1], u[0]])
                alpha0 = math.atan2(b_pt[1] - centre[1], b_pt[0] - centre[0])
                w = sign[j] * v[j] / rad[j]
                rows.append((_ARC, turn[j] * rad[j] / v[j], b_pt, (0.0, 0.0), v[j], 0.0,
                             centre, rad[j], alpha0, w))
        dur = np.array([r[1] for r in rows])
        return {
            'kind': np.array([r[0] for r in rows]),
            't0': np.concatenate([[0.0], np.cumsum(dur)[:-1]]),
            'T': float(dur.sum()),
            'p0': np.array([r[2] for r in rows], dtype=float),
            'u': np.array([r[3] for r in rows], dtype=float),
            'v0': np.array([r[4] for r in rows]),
            'a': np.array([r[5] for r in rows]),
            'c': np.array([r[6] for r in rows], dtype=float),
            'r': np.array([r[7] for r in rows]),
            'alpha0': np.array([r[8] for r in rows]),
            'w': np.array([r[9] for r in rows]),
            'start': P[0], 'end': P[-1],
        }

    # --- evaluation ------------------------------------------------------------------------

    @property
    def duration(self) -> float:
        """Time from the first waypoint to rest at the last, s."""
        return self._pieces['T']

    @property
    def joins(self) -> np.ndarray:
        """Times where pieces join (the acceleration may jump there), s, from 0 to
        `duration`."""
        pc = self._pieces
        return np.append(pc['t0'], pc['T'])

    def planar(self, t: np.ndarray) -> Planar:
        pc = self._pieces
        t = np.asarray(t, dtype=float)
        tc = np.clip(t, 0.0, pc['T'])
        k = np.clip(np.searchsorted(pc['t0'], tc, side='right') - 1, 0, len(pc['t0']) - 1)
        tau = (tc - pc['t0'][k])[..., None]
        u, v0, a = pc['u'][k], pc['v0'][k][..., None], pc['a'][k][..., None]
        p_line = pc['p0'][k] + u * (v0 * tau + 0.5 * a * tau * tau)
        v_line, a_line = u * (v0 + a * tau), u * a
        r, w = pc['r'][k][..., None], pc['w'][k][..., None]
        ang = pc['alpha0'][k][..., None] + w * tau
        cs = np.concatenate([np.cos(ang), np.sin(ang)], axis=-1)
        sc = np.concatenate([-np.sin(ang), np.cos(ang)], axis=-1)  # d(cs)/d(ang)
        arc = (pc['kind'][k] == _ARC)[..., None]
        moving = ((t > 0.0) & (t < pc['T']))[..., None]
        p = np.where(arc, pc['c'][k] + r * cs, p_line)
        v = np.where(moving, np.where(arc, r * w * sc, v_line), 0.0)
        acc = np.where(moving, np.where(arc, -r * w * w * cs, a_line), 0.0)
        jerk = np.where(moving & arc, -r * w ** 3 * sc, 0.0)
        # at rest (before the start, after the end) the tangent is the first or last line's
        lines = np.flatnonzero(pc['kind'] != _ARC)
        u0, u1 = pc['u'][lines[0]], pc['u'][lines[-1]]
        rest_dir = np.where(t <= 0.5 * pc['T'], math.atan2(u0[1], u0[0]),
                            math.atan2(u1[1], u1[0]))
        return Planar(p, v, acc, jerk, rest_dir)


#: the longest `RandomSmooth`, s.
RANDOM_DURATION_MAX = 600.0
#: `RandomSmooth` checks the radius of curvature where the speed is at least this, m/s.
RADIUS_SPEED_MIN = 0.05
_MAX_DRAWS = 200
_MARGIN = 0.98  # the bounds are met with this much to spare
_KNOT_DT = 0.02  # s between the knots of `RandomSmooth`'s spline


def _smootherstep(x: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """S(x) = 6x^5 - 15x^4 + 10x^3 on [0, 1] and its derivative."""
    x2 = x * x
    return x2 * x * (10.0 - 15.0 * x + 6.0 * x2), 30.0 * x2 * (1.0 - x) ** 2


def _sines(t: np.ndarray, f: np.ndarray, amp: np.ndarray, phase: np.ndarray
           ) -> tuple[np.ndarray, np.ndarray]:
    """sum_k amp_k sin(2 pi f_k t + phase_k) and its time derivative."""
    w = 2.0 * math.pi * f
    arg = w * t[..., None] + phase
    return (amp * np.sin(arg)).sum(-1), (amp * w * np.cos(arg)).sum(-1)


def _quintic(h: float, p0, v0, a0, p1, v1, a1) -> np.ndarray:
    """Coefficients (6, ...) of the quintic on [0, h] with the given end values."""
    dp = p1 - p0 - v0 * h - 0.5 * a0 * h * h
    dv, da = v1 - v0 - a0 * h, a1 - a0
    return np.stack([p0, v0, 0.5 * a0, (10.0 * dp - 4.0 * dv * h + 0.5 * da * h * h) / h**3,
                     (-15.0 * dp + 7.0 * dv * h - da * h * h) / h**4,
                     (6.0 * dp - 3.0 * dv * h + 0.5 * da * h * h) / h**5])


def _integrate(v: np.ndarray, h: np.ndarray, inv_r: float, x0: tuple[float, float, float],
               pull: float, dt: float, n: int, extent: float = math.inf
               ) -> tuple[np.ndarray, np.ndarray] | None:
    """RK4 of ``d(x, y)/dt = v (cos theta, sin theta)``, ``dtheta/dt = v / R tanh(h +
    pull d^2 sin(angle to the start))`` over ``n`` steps of ``dt`` s (``v`` and ``h`` given
    at the knots and midpoints). Returns the states (n + 1, 3) and dtheta/dt at the knots,
    or None as soon as a knot lies farther than ``extent`` from the start by more than
    rounding (a draw `RandomSmooth` would reject: its own test of the extent decides the
    rest).

    Scalar floats throughout (a draw integrates 1,000 steps, up to 200 draws per
    reference): each cosine and sine is taken once per stage, the same operations in the
    same order as the plain form, so the result is the same to the bit."""
    sx, sy = float(x0[0]), float(x0[1])
    vs, hs = v.tolist(), h.tolist()
    cos, sin, tanh, hypot = math.cos, math.sin, math.tanh, math.hypot
    half, sixth = 0.5 * dt, dt / 6.0
    far = extent * (1.0 + 1e-9)
    x, y, th = (float(c) for c in x0)
    xs, ys, ths, W = [x], [y], [th], []
    for j in range(n):
        i = 2 * j
        # k1 at the knot (its distance to the start is the one the extent test sees)
        c, s_ = cos(th), sin(th)
        ex, ey = sx - x, sy - y
        d = hypot(ex, ey)
        if d > far:
            return None
        k1 = vs[i] * inv_r * tanh(hs[i] + pull * d * (c * ey - s_ * ex))
        W.append(k1)
        a1, b1 = vs[i] * c, vs[i] * s_
        x2, y2, t2 = x + half * a1, y + half * b1, th + half * k1
        c, s_ = cos(t2), sin(t2)
        ex, ey = sx - x2, sy - y2
        k2 = vs[i + 1] * inv_r * tanh(hs[i + 1] + pull * hypot(ex, ey) * (c * ey - s_ * ex))
        a2, b2 = vs[i + 1] * c, vs[i + 1] * s_
        x3, y3, t3 = x + half * a2, y + half * b2, th + half * k2
        c, s_ = cos(t3), sin(t3)
        ex, ey = sx - x3, sy - y3
        k3 = vs[i + 1] * inv_r * tanh(hs[i + 1] + pull * hypot(ex, ey) * (c * ey - s_ * ex))
        a3, b3 = vs[i + 1] * c, vs[i + 1] * s_
        x4, y4, t4 = x + dt * a3, y + dt * b3, th + dt * k3
        c, s_ = cos(t4), sin(t4)
        ex, ey = sx - x4, sy - y4
        k4 = vs[i + 2] * inv_r * tanh(hs[i + 2] + pull * hypot(ex, ey) * (c * ey - s_ * ex))
        a4, b4 = vs[i + 2] * c, vs[i + 2] * s_
        x = x + sixth * (a1 + 2 * a2 + 2 * a3 + a4)
        y = y + sixth * (b1 + 2 * b2 + 2 * b3 + b4)
        th = th + sixth * (k1 + 2 * k2 + 2 * k3 + k4)
        xs.append(x)
        ys.append(y)
        ths.append(th)
    c, s_ = cos(th), sin(th)
    ex, ey = sx - x, sy - y
    W.append(vs[2 * n] * inv_r * tanh(hs[2 * n] + pull * hypot(ex, ey) * (c * ey - s_ * ex)))
    return np.array([xs, ys, ths]).T.copy(), np.array(W)


@register
@dataclass(frozen=True)
class RandomSmooth(PlanarTrajectory):
    """A seeded random smooth reference, driven as speed and turn rate.

    The robot point moves at speed ``v(t)`` along direction ``theta(t)``:

    * ``v(t) = ramp(t) k (v_lo + (v_hi - v_lo) (1 + g(t)) / 2)``, with ``g`` a sum of
      ``components`` sinusoids (frequencies drawn in [0.2, 1] x ``bandwidth`` Hz, random
      phases and weights, normalised so |g| <= 1), ``v_hi`` drawn in [0.5, 1] x 0.98
      ``max_speed``, ``v_lo`` in [0, 0.6] x ``v_hi``; ``ramp`` rises from 0 to 1 over the
      first ``ramp`` s and falls back over the last (quintic smootherstep), so the
      reference starts at rest at ``start``, ends at rest and holds its last pose after
      ``duration``; ``k <= 1`` scales the speed so that the bound on the acceleration
      below stays within 0.98 ``max_accel``.
    * ``dtheta/dt = v / R tanh(h(t) + homing)``, ``h`` drawn like ``g`` (|h| <= 1.5),
      ``R`` drawn in [1, 3] x ``min_radius`` / 0.98, and ``homing`` a smooth pull back
      towards ``start`` growing with the distance from it; the initial direction is
      drawn in [0, 2 pi).

    So by construction: speed <= ``max_speed``; radius of curvature ``v / |dtheta/dt|
    >= R > min_radius`` everywhere; acceleration ``|a|^2 = (dv/dt)^2 + (v dtheta/dt)^2
    <= (dv/dt)^2 + v^4 / R^2 <= max_accel^2``. The motion is integrated (RK4 at 20 ms)
    and stored as a quintic spline through its position, velocity and acceleration at
    the knots (so pose, velocity, acceleration and jerk are exactly consistent, and
    continuous). A draw is kept if it stays within ``extent`` of ``start`` and the default
    robot (``RobotParams()``, ``SimConfig()``) can drive it (`omni_sim.feasibility`),
    otherwise the next draw of the same seeded generator is tried: same seed, same
    reference.

    Defaults (the general controller's training distribution): speed up to 1 m/s,
    acceleration up to 1.5 m/s^2, radius of curvature down to 0.3 m, signals of 0.05 to
    0.25 Hz, within 2.5 m of the start, 20 s.

    :param seed: the generator's seed (integer >= 0).
    :param duration: s, including both ramps (at most `RANDOM_DURATION_MAX`, 600 s: a draw
        integrates the whole path, and up to 200 draws are tried).
    :param ramp: ramp-in and ramp-out time, s.
    :param bandwidth: highest frequency of g and h, Hz. :param components: sinusoids each.
    :param max_speed: m/s. :param max_accel: m/s^2. :param min_radius: m.
    :param extent: largest distance from ``start``, m. :param start: (x, y), m.
    :param heading: reference heading (default: constant 0 rad).
    """

    kind: ClassVar[str] = 'random'
    seed: int = 0
    duration: float = 20.0  # type: ignore[assignment]
    ramp: float = 2.0
    bandwidth: float = 0.25
    components: int = 3
    max_speed: float = 1.0
    max_accel: float = 1.5
    min_radius: float = 0.3
    extent: float = 2.5
    start: tuple[float, float] = (0.0, 0.0)

    def _validate(self) -> None:
        for name in ('seed', 'components'):
            v = getattr(self, name)
            if isinstance(v, bool) or not isinstance(v, (int, np.integer)) or v < 0:
                raise ValueError(f'{name} must be a non-negative integer, got {v!r}')
        if not 1 <= self.components <= 20:
            raise ValueError(f'components must be 1 to 20, got {self.components!r}')
        for name in ('duration', 'ramp', 'bandwidth', 'max_speed', 'max_accel', 'min_radius',
                     'extent'):
            _finite(name, getattr(self, name), positive=True)
        if self.duration <= 2.0 * self.ramp:
            raise ValueError(f'duration must exceed 2 ramp = {2.0 * self.ramp!r} s, got '
                             f'{self.duration!r}')
        if self.duration > RANDOM_DURATION_MAX:
            raise ValueError(f'duration must be at most {RANDOM_DURATION_MAX:g} s, got '
                             f'{self.duration!r}')
        _pair('start', self.start)
        object.__setattr__(self, '_spline', self._draw())

    def _signal(self, rng: np.random.Generator, scale: float):
        K = int(self.components)
        f = rng.uniform(0.2, 1.0, K) * self.bandwidth
        amp = rng.uniform(0.2, 1.0, K)
        return f, scale * amp / amp.sum(), rng.uniform(0.0, 2.0 * math.pi, K)

    def _speed(self, t: np.ndarray, g, v_lo: float, v_hi: float
               ) -> tuple[np.ndarray, np.ndarray]:
        """v(t) before the scale k, and dv/dt."""
        D, Tr = self.duration, self.ramp
        x_in, x_out = np.clip(t / Tr, 0.0, 1.0), np.clip((D - t) / Tr, 0.0, 1.0)
        (s_in, ds_in), (s_out, ds_out) = _smootherstep(x_in), _smootherstep(x_out)
        win, dwin = s_in * s_out, (ds_in * s_out - s_in * ds_out) / Tr
        gv, dg = _sines(t, *g)
        base, dbase = v_lo + (v_hi - v_lo) * 0.5 * (1.0 + gv), (v_hi - v_lo) * 0.5 * dg
        return win * base, dwin * base + win * dbase

    def _draw(self) -> dict[str, Any]:
        robot, drive = RobotParams(), SimConfig()
        rng = np.random.default_rng(int(self.seed))
        n = int(math.ceil(self.duration / _KNOT_DT))
        dt = self.duration / n
        t_all = np.linspace(0.0, self.duration, 2 * n + 1)  # knots and midpoints
        sx, sy = (float(c) for c in self.start)
        for _ in range(_MAX_DRAWS):
            g, h = self._signal(rng, 1.0), self._signal(rng, 1.5)
            v_hi = _MARGIN * self.max_speed * rng.uniform(0.5, 1.0)
            v_lo = v_hi * rng.uniform(0.0, 0.6)
            R = self.min_radius / _MARGIN * rng.uniform(1.0, 3.0)
            theta = rng.uniform(0.0, 2.0 * math.pi)
            v, dv = self._speed(t_all, g, v_lo, v_hi)
            bound = np.sqrt(dv * dv + v**4 / (R * R)).max()
            k = min(1.0, _MARGIN * self.max_accel / bound)
            v, dv = k * v, k * dv
            hv = _sines(t_all, *h)[0]

            path = _integrate(v, hv, 1.0 / R, (sx, sy, theta), 2.0 / self.extent**2, dt, n,
                              self.extent)
            if path is None:
                continue
            X, W = path
            if np.hypot(X[:, 0] - sx, X[:, 1] - sy).max() > self.extent:
                continue
            vk, dvk, th = v[::2], dv[::2], X[:, 2]
            u = np.stack([np.cos(th), np.sin(th)], axis=-1)
            nrm = np.stack([-u[:, 1], u[:, 0]], axis=-1)
            P, V = X[:, :2], vk[:, None] * u
            A = dvk[:, None] * u + (vk * W)[:, None] * nrm
            spline = {'dt': dt, 'n': n, 'start': P[0].copy(), 'end': P[-1].copy(),
                      'dir': (float(th[0]), float(th[-1])),
                      'coef': _quintic(dt, P[:-1], V[:-1], A[:-1], P[1:], V[1:], A[1:])}
            m = self._eval(spline, np.linspace(0.0, self.duration, 4 * n + 1))
            phi, dphi, ddphi = self.heading.profile(np.linspace(0.0, self.duration, 4 * n + 1),
                                                    m)
            w, ui = drive_demand(np.column_stack([m.p, phi]), np.column_stack([m.v, dphi]),
                                 np.column_stack([m.a, ddphi]), robot)
            if np.abs(w).max() > _MARGIN * drive.wheel_speed_max or \
                    np.abs(ui).max() > _MARGIN * robot.u_max:
                continue
            return spline
        raise ValueError(f'random: no draw of seed {self.seed} met the bounds in {_MAX_DRAWS} '
                         'tries; raise extent or lower max_speed')

    def _eval(self, sp: dict[str, Any], t: np.ndarray) -> Planar:
        dt, n, coef = sp['dt'], sp['n'], sp['coef']
        k = np.clip(np.floor(t / dt).astype(int), 0, n - 1)
        tau = np.clip(t - k * dt, 0.0, dt)[..., None]
        c = coef[:, k]  # (6, t.shape, 2)
        p = c[0] + tau * (c[1] + tau * (c[2] + tau * (c[3] + tau * (c[4] + tau * c[5]))))
        v = c[1] + tau * (2 * c[2] + tau * (3 * c[3] + tau * (4 * c[4] + tau * 5 * c[5])))
        a = 2 * c[2] + tau * (6 * c[3] + tau * (12 * c[4] + tau * 20 * c[5]))
        j = 6 * c[3] + tau * (24 * c[4] + tau * 60 * c[5])
        inside = ((t > 0.0) & (t < self.duration))[..., None]  # at rest at both ends
        p = np.where(t[..., None] <= 0.0, sp['start'],
                     np.where(t[..., None] >= self.duration, sp['end'], p))
        # at rest at both ends: the tangent is the direction it starts or stops along
        rest_dir = np.where(t <= 0.5 * self.duration, sp['dir'][0], sp['dir'][1])
        return Planar(p, np.where(inside, v, 0.0), np.where(inside, a, 0.0),
                      np.where(inside, j, 0.0), rest_dir)

    def planar(self, t: np.ndarray) -> Planar:
        return self._eval(self._spline, np.asarray(t, dtype=float))


PATH_REJECTIONS = ('no_odometry', 'empty', 'non_finite', 'frame', 'too_short', 'infeasible')


class PathRejected(ValueError):
    """A path that cannot be followed; ``reason`` is one of `PATH_REJECTIONS`."""

    def __init__(self, reason: str, message: str) -> None:
        self.reason = reason
        super().__init__(f'{reason}: {message}')


@dataclass
class PathFollower:
    """Turns a planner's path into a ``'waypoints'`` reference from the robot's pose.

    The reference starts at rest at the robot's position, goes through the path's
    positions (those within ``merge_distance`` of the previous point are dropped, so a
    path that starts at the robot is fine) and holds the robot's heading. It is refused
    (`PathRejected`, counted in `rejected` per reason) when there is no odometry yet, the
    path is empty, a pose (or the robot's) is not finite, its frame is not one of
    ``frames``, it is shorter than ``min_length``, or the robot cannot drive it
    (`omni_sim.feasibility`, or a path too long or too large to drive at all).

    :param max_speed: m/s. :param max_accel: m/s^2. :param stop_at_waypoints: stop at
        every pose. :param corner_radius: m. :param min_length: m.
    :param merge_distance: m. :param params: robot for the feasibility check (default
        `RobotParams()`). :param config: drive for it (default `SimConfig()`).
    """

    max_speed: float = 0.5
    max_accel: float = 0.5
    stop_at_waypoints: bool = False
    corner_radius: float = 0.2
    min_length: float = 0.05
    merge_distance: float = 0.01
    params: Any = None
    config: Any = None
    rejected: dict[str, int] = field(default_factory=lambda: dict.fromkeys(PATH_REJECTIONS, 0))
    accepted: int = 0

    def __post_init__(self) -> None:
        for name in ('max_speed', 'max_accel', 'corner_radius'):
            _finite(name, getattr(self, name), positive=True)
        for name in ('min_length', 'merge_distance'):
            _finite(name, getattr(self, name), nonneg=True)
        if not isinstance(self.stop_at_waypoints, bool):
            raise ValueError(f'stop_at_waypoints must be true or false, got '
                             f'{self.stop_at_waypoints!r}')

    def _reject(self, reason: str, message: str) -> PathRejected:
        self.rejected[reason] += 1
        return PathRejected(reason, message)

    def plan(self, poses: np.ndarray, frame_id: str, frames: Sequence[str],
             robot_pose: np.ndarray | None) -> Waypoints:
        """The reference for path ``poses`` ``(K, 3)`` (x, y in m, phi in rad) given in
        ``frame_id``, from ``robot_pose`` (x, y, phi; None: no odometry yet).

        :raises PathRejected: naming the reason.
        """
        poses = np.asarray(poses, dtype=float).reshape(-1, 3)
        if robot_pose is None:
            raise self._reject('no_odometry', 'no odometry yet: the robot pose is unknown')
        if len(poses) == 0:
            raise self._reject('empty', 'the path has no poses')
        if not np.isfinite(poses).all():
            k = int(np.argmax(~np.isfinite(poses).all(axis=1)))
            raise self._reject('non_finite', f'pose {k} is not finite: {poses[k].tolist()}')
        robot_pose = np.asarray(robot_pose, dtype=float)
        if not np.isfinite(robot_pose[:3]).all():
            raise self._reject('non_finite', 'the robot pose (odometry) is not finite: '
                               f'{robot_pose[:3].tolist()}')
        if frame_id not in frames:
            raise self._reject('frame', f'frame {frame_id!r} is not the odometry frame '
                               f'{sorted(set(frames))}')
        pts = [robot_pose[:2]]
        merge = max(self.merge_distance, SAME_POINT)  # (Waypoints refuses closer points)
        for p in poses[:, :2]:
            if math.dist(p, pts[-1]) > merge:
                pts.append(p)
        length = float(sum(math.dist(a, b) for a, b in zip(pts, pts[1:], strict=False)))
        if len(pts) < 2 or length < self.min_length:
            raise self._reject('too_short', f'the path is {length:.3f} m long from the robot; '
                               f'at least {self.min_length} m needed')
        try:
            traj = Waypoints(points=tuple(tuple(p) for p in np.asarray(pts).tolist()),
                             max_speed=self.max_speed, max_accel=self.max_accel,
                             stop_at_waypoints=self.stop_at_waypoints,
                             corner_radius=self.corner_radius, heading=float(robot_pose[2]))
            check_feasible(traj, self.params, self.config)
        except InfeasibleReference as err:
            raise self._reject('infeasible', str(err)) from None
        except ValueError as err:  # coordinates or a length past what can be driven
            raise self._reject('infeasible', f'the path cannot be driven: {err}') from None
        self.accepted += 1
        return traj




__all__ = ['PATH_REJECTIONS', 'RADIUS_SPEED_MIN', 'RANDOM_DURATION_MAX', 'PathFollower',
           'PathRejected', 'RandomSmooth', 'Waypoints']
