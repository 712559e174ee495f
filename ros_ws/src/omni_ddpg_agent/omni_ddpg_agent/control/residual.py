"""Residual learning: the learned action added to a classical controller's command (ROS-free).

``omni-train --residual pid|pd|feedforward`` trains the actor on the combined system. Each
control period the robot receives

    command = clip(base(state, reference) + residual_scale * action_scale * a,
                   -action_scale, action_scale)    (rad/s of wheel speed)

with ``a`` in [-1, 1]^3 the actor's output, ``action_scale`` the wheel-speed bound
(40 rad/s) and ``base`` one of:

* ``'pid'``: `omni_ddpg_agent.control.controllers.WorldPID` with its default gains (what
  ``omni-eval --policy pid`` runs), or with the integral gains and zone of
  ``--residual-ki``, ``--residual-ki-body`` (the integral in the robot frame) and
  ``--residual-integral-zone``;
* ``'pd'``: the same with the integral gain 0: the reference feedforward and proportional
  feedback, no memory. A PID's integral is state the actor does not observe: after a
  large start offset it winds up and the actor cannot tell how much of the command is
  that;
* ``'feedforward'``: the same law with every gain 0: the reference velocity rotated into
  the robot frame by its measured heading and mapped to wheel speeds by the inverse
  kinematics, no error feedback;
* ``'none'``: no base, the actor's action is the command (``residual_scale`` unused).

A base with a standstill mode (`WorldPID`'s ``standstill_after``, set after training by
``omni-actor rebase --standstill-after S --standstill-gain G``) holds the pose
alone once the reference has stood still that long: the actor's action is not added then,
in deployment as in `ResidualVecEnv`.

``saturation`` says how a total past the bound is brought back: ``'clip'`` (default)
clips each wheel, which turns the body twist the three wheels make; ``'scale'`` divides
all three by the same factor, so the robot keeps the direction of the commanded twist
(and its rotation to translation ratio) at a lower speed.

The observation is unchanged; its previous action (``prev_a1..3``) is the total command
sent, over ``action_scale``, in training (the environment's ``prev_action``) as in
deployment (`omni_ddpg_agent.control.tracker.Tracker`,
`omni_ddpg_agent.evaluation.rollout.rollout`). With
``observe_integral`` (``--residual-observe-integral``, a ``'pid'`` base whose world-frame
``ki`` is 0) two values follow it, `INTEGRAL_OBS_NAMES`: what the base's robot-frame
integral adds to the robot-frame velocity, ``ki_body int(R^T e)``, over
``omni_sim.tracking.VEL_SCALE``, as it stands before the step (0 at an episode's start),
so that the actor can tell how much of the base's command is that memory.

`Residual` is the setting: it builds the base, writes and checks the exported actor's
metadata (``residual``, ``residual_scale``, ``residual_base``: the base's gains) and wraps
a policy as the controller that deployment runs; `ResidualVecEnv` is the training
environment with the base inside. Both use the one `WorldPID` (N robots at once in
training, one in deployment).
"""

from __future__ import annotations

import math
from collections.abc import Callable, Mapping
from dataclasses import dataclass, field, fields
from typing import Any

import numpy as np

from omni_sim.tracking import VEL_SCALE

from .controllers import FEEDBACK_GAINS, WorldPID
from .policy_controller import SATURATIONS, PolicyController, residual_command

RESIDUALS = ('none', 'pid', 'pd', 'feedforward')
#: the WorldPID fields an actor file records for its base (all but the robot's params).
BASE_FIELDS = tuple(f.name for f in fields(WorldPID) if f.name != 'params')
#: base fields added since actors were first shipped, and the value an older record means.
OPTIONAL_BASE = {'integral_zone': 0.0, 'ki_body': 0.0, 'standstill_after': 0.0,
                 'standstill_gain': 1.0, 'accel_ff': 0.0, 'anti_windup': False}
#: the observation values ``observe_integral`` appends (robot frame, over VEL_SCALE).
INTEGRAL_OBS_NAMES = ('vx_integral_body', 'vy_integral_body')


def _gain(value: float | bool) -> float | bool:
    """A base field as its record keeps it: a switch as it is, a number as a float."""
    return value if isinstance(value, bool) else float(value)


def integral_observation(base: WorldPID, n: int) -> np.ndarray:
    """The `INTEGRAL_OBS_NAMES` values of ``base``'s ``n`` robots, float32 ``(n, 2)``."""
    return (base.integral_velocity(n) / VEL_SCALE).astype(np.float32)


@dataclass(frozen=True)
class Residual:
    """Which base controller the learned action is added to, and how.

    :param kind: ``'none'``, ``'pid'``, ``'pd'`` or ``'feedforward'``.
    :param scale: the residual's share of the command range: a full action of 1 adds
        ``scale * action_scale`` (rad/s).
    :param base: the base's `WorldPID` fields (gains in 1/s, 1/s^2; ``dt`` in s;
        ``wheel_speed_max`` in rad/s; ``integral_zone`` in m); empty for ``'none'``.
    :param saturation: ``'clip'`` or ``'scale'`` (see the module docstring).
    :param observe_integral: the actor observes the base's robot-frame integral (see the
        module docstring; a ``'pid'`` base with ``ki`` 0).
    """

    kind: str = 'none'
    scale: float = 1.0
    base: Mapping[str, float] = field(default_factory=dict)
    saturation: str = 'clip'
    observe_integral: bool = False

    def __post_init__(self) -> None:
        if self.kind not in RESIDUALS:
            raise ValueError(f'residual must be one of {RESIDUALS}, got {self.kind!r}')
        if not (isinstance(self.scale, (int, float)) and math.isfinite(self.scale)
                and self.scale > 0.0):
            raise ValueError(f'residual_scale must be a positive number, got {self.scale!r}')
        if self.saturation not in SATURATIONS:
            raise ValueError(f'residual_saturation must be one of {SATURATIONS}, got '
                             f'{self.saturation!r}')
        base = dict(self.base)
        if self.kind != 'none' and base:
            base = {**OPTIONAL_BASE, **base}
        object.__setattr__(self, 'base', base)
        if not isinstance(self.observe_integral, bool):
            raise ValueError(f'residual_observe_integral must be true or false, got '
                             f'{self.observe_integral!r}')
        if self.kind == 'none':
            if base:
                raise ValueError("residual 'none' has no base controller, but its gains are "
                                 f'given: {base}')
            if self.saturation != 'clip':
                raise ValueError("residual 'none' has no total command to saturate")
            if self.observe_integral:
                raise ValueError("residual 'none' has no integral to observe")
            return
        unknown = set(base) - set(BASE_FIELDS)
        missing = set(BASE_FIELDS) - set(base)
        if unknown or missing:
            raise ValueError(f'residual base gains: unknown {sorted(unknown)}, missing '
                             f'{sorted(missing)}; expected {list(BASE_FIELDS)}')
        try:
            WorldPID(**base)  # the base's own checks: finite, >= 0, periods and bounds
        except (ValueError, TypeError) as err:
            raise ValueError(f'residual base {err}') from None
        if self.kind == 'pd' and (base['ki'] != 0.0 or base['ki_body'] != 0.0):
            raise ValueError(f"residual 'pd' has no integral, but its gains ki, ki_body are "
                             f"{base['ki']}, {base['ki_body']}")
        if self.observe_integral and (self.kind != 'pid' or base['ki'] != 0.0):
            raise ValueError("residual_observe_integral observes a 'pid' base's robot-frame "
                             f"integral, and needs its ki at 0; residual {self.kind!r}, ki "
                             f"{base['ki']}")
        feedback = any(base[g] != 0.0 for g in FEEDBACK_GAINS)
        if self.kind == 'feedforward' and feedback:
            raise ValueError(f"residual 'feedforward' has no feedback, but its gains are "
                             f'{ {g: base[g] for g in FEEDBACK_GAINS} }')

    @classmethod
    def for_robot(cls, kind: str, scale: float, control_dt: float, wheel_speed_max: float,
                  integral_zone: float = 0.0, saturation: str = 'clip', ki: float | None = None,
                  ki_body: float = 0.0, observe_integral: bool = False,
                  gains: dict | None = None) -> Residual:
        """The setting ``kind`` with the base's default gains for a robot commanded every
        ``control_dt`` s with wheel speeds bounded by ``wheel_speed_max`` rad/s (and, for
        ``'pid'``, the integrals' zone in m, the world-frame integral gain ``ki``, None:
        `WorldPID`'s, and the robot-frame one ``ki_body``, both 1/s^2, and whether the
        actor observes the latter integral). ``gains`` (a 'pid' base's, e.g. a tuned
        controller file's) replace the defaults and those three."""
        if kind == 'none':
            return cls('none', scale, saturation=saturation, observe_integral=observe_integral)
        for name, value in (('residual_integral_zone', integral_zone),
                            ('residual_ki', ki), ('residual_ki_body', ki_body)):
            if value and kind != 'pid':
                raise ValueError(f"{name} is the 'pid' base's, not {kind!r}'s")
        defaults = WorldPID()
        base = {name: _gain(getattr(defaults, name)) for name in BASE_FIELDS}
        base.update(dt=float(control_dt), wheel_speed_max=float(wheel_speed_max),
                    integral_zone=float(integral_zone), ki_body=float(ki_body))
        if ki is not None:
            base['ki'] = float(ki)
        if gains:
            if kind != 'pid':
                raise ValueError(f"a base's gains are the 'pid' base's, not {kind!r}'s")
            unknown = set(gains) - set(BASE_FIELDS) - {'dt', 'wheel_speed_max'}
            if unknown:
                raise ValueError(f'unknown base gain(s) {sorted(unknown)}')
            base.update({k: _gain(v) for k, v in gains.items()
                         if k not in ('dt', 'wheel_speed_max')})
        if kind == 'feedforward':
            base.update({g: 0.0 for g in FEEDBACK_GAINS})
        elif kind == 'pd':
            base['ki'] = 0.0
        return cls(kind, scale, base, saturation, observe_integral)

    def make_base(self) -> WorldPID | None:
        """A fresh base controller (None for ``'none'``); one or N robots."""
        return None if self.kind == 'none' else WorldPID(**self.base)

    def meta(self) -> dict[str, Any]:
        """What an exported actor records (plain values)."""
        if self.kind == 'none':
            return {'residual': 'none'}
        out = {'residual': self.kind, 'residual_scale': float(self.scale),
               'residual_base': dict(self.base)}
        if self.saturation != 'clip':  # an older reader would take the file for 'clip'
            out['residual_saturation'] = self.saturation
        if self.observe_integral:
            out['residual_observe_integral'] = True
        return out

    @property
    def extra_obs(self) -> int:
        """How many values the residual appends to the observation (0 or 2)."""
        return len(INTEGRAL_OBS_NAMES) if self.observe_integral else 0

    @classmethod
    def from_meta(cls, meta: Mapping[str, Any]) -> Residual:
        """The setting an actor file records (an older file without it: ``'none'``);
        ValueError where the record is inconsistent, with itself or with the file's
        drive mode, action scale and control period."""
        kind = meta.get('residual', 'none')
        if kind == 'none':
            if {'residual_scale', 'residual_base', 'residual_saturation',
                    'residual_observe_integral'} & set(meta):
                raise ValueError("residual 'none' with residual settings recorded "
                                 '(residual_scale, residual_base, residual_saturation, '
                                 'residual_observe_integral)')
            return cls('none')
        for key in ('residual_scale', 'residual_base'):
            if key not in meta:
                raise ValueError(f'residual {kind!r} without {key!r}')
        if not isinstance(meta['residual_base'], Mapping):
            raise ValueError(f"residual_base must be a mapping, got {meta['residual_base']!r}")
        residual = cls(kind, meta['residual_scale'], meta['residual_base'],
                       meta.get('residual_saturation', 'clip'),
                       meta.get('residual_observe_integral', False))
        drive = meta.get('drive_mode', 'velocity')
        if drive != WorldPID.drive_mode:
            raise ValueError(f'residual {kind!r} adds to wheel-speed commands, but the actor '
                             f'drives {drive!r}')
        checks = (('action_scale', 'wheel_speed_max'), ('control_dt', 'dt'))
        for key, base_key in checks:
            if key in meta and not math.isclose(float(meta[key]), residual.base[base_key],
                                                 rel_tol=1e-9):
                raise ValueError(f'residual base {base_key}={residual.base[base_key]} but the '
                                 f'actor records {key}={meta[key]}')
        return residual

    def controller(self, policy: Callable[[np.ndarray], np.ndarray],
                   action_scale: float) -> PolicyController:
        """``policy`` (observation -> action in [-1, 1]) as the controller deployment runs:
        with a fresh base added for a residual."""
        if self.kind == 'none':
            return PolicyController(policy, action_scale)
        base = self.make_base()
        observe = (lambda: integral_observation(base, 1)[0]) if self.observe_integral else None
        return PolicyController(policy, action_scale, base=base, residual_scale=self.scale,
                                saturation=self.saturation, observe=observe)


class ResidualVecEnv:
    """A `omni_sim.tracking.TrackingVecEnv` whose actions are residuals on a base
    controller (see the module docstring): `step` takes actions ``(N, 3)`` in [-1, 1],
    adds them, scaled, to the base's command for the current states and references, and
    steps the robots with the total. Observations, rewards and episodes are the env's
    (the reward's action terms see the total command); the base's memory is cleared
    with each robot's episode. Everything else is read through to the env.

    :param env: the robots. :param residual: the setting (not ``'none'``).
    """

    def __init__(self, env: Any, residual: Residual) -> None:
        if residual.kind == 'none':
            raise ValueError("ResidualVecEnv needs a base controller, not residual 'none'")
        drive = env.sim.config.drive_mode
        if drive != WorldPID.drive_mode:
            raise ValueError(f'residual {residual.kind!r} needs the velocity drive, not {drive!r}')
        if not math.isclose(residual.base['wheel_speed_max'], env.action_scale, rel_tol=1e-9):
            raise ValueError(f"residual base wheel_speed_max={residual.base['wheel_speed_max']}"
                             f' differs from the env action scale {env.action_scale}')
        self.env, self.residual = env, residual
        self.base = residual.make_base()

    def __getattr__(self, name: str) -> Any:
        return getattr(self.__dict__['env'], name)

    @property
    def obs_size(self) -> int:
        """The env's observation length, and the residual's values (`Residual.extra_obs`)."""
        return self.env.obs_size + self.residual.extra_obs

    def _observed(self, obs: np.ndarray, integral: np.ndarray | None = None) -> np.ndarray:
        """``obs`` with the base's integral (`integral_observation`, or ``integral``)
        appended where the residual observes it."""
        if not self.residual.observe_integral:
            return obs
        if integral is None:
            integral = integral_observation(self.base, len(obs))
        return np.concatenate([obs, integral], axis=1)

    def command(self, action: np.ndarray) -> np.ndarray:
        """The total command (rad/s, ``(N, 3)``, clipped to the action scale) for residual
        actions ``(N, 3)`` at the current states and references; advances the base's
        memory."""
        env = self.env
        ref = env.reference()
        # the base sees what the policy observes (with odometry noise under randomisation)
        base = self.base(env.seen_state, ref.pose, ref.velocity, ref.acceleration)
        action = np.asarray(action, dtype=np.float64).reshape(env.num_envs, 3)
        # at standstill the base alone, as deployed (PolicyController)
        return residual_command(base, action, self.residual.scale, env.action_scale,
                                self.residual.saturation, self.base.at_standstill)

    def reset(self, seed: int | None = None) -> np.ndarray:
        obs = self.env.reset(seed=seed)
        self.base.reset()
        return self._observed(obs)

    def step(self, action: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray,
                                                np.ndarray, dict[str, Any]]:
        total = self.command(action)
        obs, *rest, info = self.env.step(total / self.env.action_scale)
        info['command'] = total
        if 'done_idx' in info:
            if 'final_obs' in info:  # a finished episode's last observation: its integral
                integral = integral_observation(self.base, self.env.num_envs)
                info['final_obs'] = self._observed(info['final_obs'],
                                                   integral[info['done_idx']])
            mask = np.zeros(self.env.num_envs, dtype=bool)
            mask[info['done_idx']] = True
            self.base.reset(mask)
        return (self._observed(obs), *rest, info)

    def state_dict(self) -> dict[str, Any]:
        return {**self.env.state_dict(), 'residual_base': self.base.state_dict()}

    def load_state_dict(self, state: dict[str, Any]) -> None:
        state = dict(state)
        self.base.load_state_dict(state.pop('residual_base'))
        self.env.load_state_dict(state)


def wrap(env: Any, residual: Residual) -> Any:
    """``env`` with ``residual``'s base inside (`ResidualVecEnv`), or ``env`` itself for
    ``'none'``."""
    return env if residual.kind == 'none' else ResidualVecEnv(env, residual)
