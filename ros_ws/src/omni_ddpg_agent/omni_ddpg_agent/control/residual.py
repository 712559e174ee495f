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

With ``history`` H (``--residual-history``, the ``'error'`` observation) the actor also
sees the last H observations' `HISTORY_OBS_NAMES` (the estimated body velocity and the
command before it: 6 values each, oldest first, after the integral's): how this robot
has answered its commands over the last H periods. That is the rapid-motor-adaptation
idea (Kumar et al. 2021) in its plainest form, frame stacking: a policy that sees the
plant draw's response can adapt to it without being told its parameters. At an
episode's start the history is the first observation's values repeated (no past).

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

from omni_sim.tracking import ERROR_OBS_NAMES, VEL_SCALE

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
#: the 'error' observation's values ``history`` keeps from each past period
HISTORY_OBS_NAMES = ('vx', 'vy', 'omega', 'prev_a1', 'prev_a2', 'prev_a3')
_HISTORY_COLUMNS = slice(ERROR_OBS_NAMES.index('vx'), ERROR_OBS_NAMES.index('prev_a3') + 1)
assert ERROR_OBS_NAMES[_HISTORY_COLUMNS] == HISTORY_OBS_NAMES
#: the longest history a residual keeps, periods
MAX_HISTORY = 50


class ObservationHistory:
    """The last ``length`` observations' `HISTORY_OBS_NAMES` of ``n`` robots.

    Called with the present observations ``(n, 14)``, it returns the history before them,
    float32 ``(n, 6 length)`` oldest first, and then keeps the present; a robot just reset
    (or never seen) has the present repeated as its past.
    """

    def __init__(self, n: int, length: int) -> None:
        self.length = length
        self.buffer = np.zeros((n, length, len(HISTORY_OBS_NAMES)), dtype=np.float32)
        self.fresh = np.ones(n, dtype=bool)

    def peek(self, index: np.ndarray | slice = slice(None)) -> np.ndarray:
        """The history of robots ``index`` as it stands, without keeping anything."""
        rows = self.buffer[index]
        return rows.reshape(len(rows), -1).copy()

    def __call__(self, obs: np.ndarray) -> np.ndarray:
        cols = np.asarray(obs, dtype=np.float32)[:, _HISTORY_COLUMNS]
        if self.fresh.any():
            self.buffer[self.fresh] = cols[self.fresh, None, :]
            self.fresh[:] = False
        out = self.peek()
        self.buffer[:, :-1] = self.buffer[:, 1:].copy()
        self.buffer[:, -1] = cols
        return out

    def reset(self, mask: np.ndarray | None = None) -> None:
        if mask is None:
            self.fresh[:] = True
        else:
            self.fresh |= np.asarray(mask, dtype=bool)

    def state_dict(self) -> dict[str, Any]:
        return {'buffer': self.buffer.copy(), 'fresh': self.fresh.copy()}

    def load_state_dict(self, state: dict[str, Any]) -> None:
        self.buffer = np.array(state['buffer'], dtype=np.float32)
        self.fresh = np.array(state['fresh'], dtype=bool)


class ResidualObservation:
    """What a residual appends to one robot's observation in deployment: the base's
    integral (``observe_integral``) and the history (``history``); `PolicyController`
    calls it with the observation and resets it with the base."""

    def __init__(self, base: WorldPID, integral: bool, history: int) -> None:
        self.base, self.integral = base, integral
        self.history = ObservationHistory(1, history) if history else None

    def __call__(self, obs: np.ndarray) -> np.ndarray:
        parts = [integral_observation(self.base, 1)[0]] if self.integral else []
        if self.history is not None:
            parts.append(self.history(np.asarray(obs)[None])[0])
        return np.concatenate(parts)

    def reset(self) -> None:
        if self.history is not None:
            self.history.reset()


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
    :param history: periods of `HISTORY_OBS_NAMES` the actor observes (see the module
        docstring; 0: none).
    """

    kind: str = 'none'
    scale: float = 1.0
    base: Mapping[str, float] = field(default_factory=dict)
    saturation: str = 'clip'
    observe_integral: bool = False
    history: int = 0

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
        if isinstance(self.history, bool) or not isinstance(self.history, int) \
                or not 0 <= self.history <= MAX_HISTORY:
            raise ValueError(f'residual_history must be a whole number in [0, {MAX_HISTORY}], '
                             f'got {self.history!r}')
        if self.kind == 'none':
            if self.history:
                raise ValueError("residual 'none' keeps no history: the history is the "
                                 "residual wrapper's (a 'pid', 'pd' or 'feedforward' base)")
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
                  gains: dict | None = None, history: int = 0) -> Residual:
        """The setting ``kind`` with the base's default gains for a robot commanded every
        ``control_dt`` s with wheel speeds bounded by ``wheel_speed_max`` rad/s (and, for
        ``'pid'``, the integrals' zone in m, the world-frame integral gain ``ki``, None:
        `WorldPID`'s, and the robot-frame one ``ki_body``, both 1/s^2, and whether the
        actor observes the latter integral). ``gains`` (a 'pid' base's, e.g. a tuned
        controller file's) replace the defaults and those three; ``history`` as the
        field."""
        if kind == 'none':
            return cls('none', scale, saturation=saturation, observe_integral=observe_integral,
                       history=history)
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
        return cls(kind, scale, base, saturation, observe_integral, history)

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
        if self.history:
            out['residual_history'] = self.history
        return out

    @property
    def extra_obs(self) -> int:
        """How many values the residual appends to the observation (the integral's 2, the
        history's 6 per period)."""
        return (len(INTEGRAL_OBS_NAMES) if self.observe_integral else 0) \
            + len(HISTORY_OBS_NAMES) * self.history

    @classmethod
    def from_meta(cls, meta: Mapping[str, Any]) -> Residual:
        """The setting an actor file records (an older file without it: ``'none'``);
        ValueError where the record is inconsistent, with itself or with the file's
        drive mode, action scale and control period."""
        kind = meta.get('residual', 'none')
        if kind == 'none':
            if {'residual_scale', 'residual_base', 'residual_saturation',
                    'residual_observe_integral', 'residual_history'} & set(meta):
                raise ValueError("residual 'none' with residual settings recorded "
                                 '(residual_scale, residual_base, residual_saturation, '
                                 'residual_observe_integral, residual_history)')
            return cls('none')
        for key in ('residual_scale', 'residual_base'):
            if key not in meta:
                raise ValueError(f'residual {kind!r} without {key!r}')
        if not isinstance(meta['residual_base'], Mapping):
            raise ValueError(f"residual_base must be a mapping, got {meta['residual_base']!r}")
        residual = cls(kind, meta['residual_scale'], meta['residual_base'],
                       meta.get('residual_saturation', 'clip'),
                       meta.get('residual_observe_integral', False),
                       meta.get('residual_history', 0))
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
        observe = ResidualObservation(base, self.observe_integral, self.history) \
            if self.extra_obs else None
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
        self.history = ObservationHistory(env.num_envs, residual.history) \
            if residual.history else None

    def __getattr__(self, name: str) -> Any:
        return getattr(self.__dict__['env'], name)

    @property
    def obs_size(self) -> int:
        """The env's observation length, and the residual's values (`Residual.extra_obs`)."""
        return self.env.obs_size + self.residual.extra_obs

    def _observed(self, obs: np.ndarray, integral: np.ndarray | None = None,
                  history: np.ndarray | None = None) -> np.ndarray:
        """``obs`` with the base's integral (`integral_observation`, or ``integral``) and
        the history (`ObservationHistory`, which then keeps ``obs``; or ``history``)
        appended where the residual observes them."""
        parts = [obs]
        if self.residual.observe_integral:
            parts.append(integral_observation(self.base, len(obs)) if integral is None
                         else integral)
        if self.history is not None:
            parts.append(self.history(obs) if history is None else history)
        return parts[0] if len(parts) == 1 else np.concatenate(parts, axis=1)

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
        if self.history is not None:
            self.history.reset()
        return self._observed(obs)

    def step(self, action: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray,
                                                np.ndarray, dict[str, Any]]:
        total = self.command(action)
        obs, *rest, info = self.env.step(total / self.env.action_scale)
        info['command'] = total
        if 'done_idx' in info:
            idx = info['done_idx']
            if 'final_obs' in info:  # a finished episode's last observation: its memory
                integral = integral_observation(self.base, self.env.num_envs)[idx] \
                    if self.residual.observe_integral else None
                history = self.history.peek(idx) if self.history is not None else None
                info['final_obs'] = self._observed(info['final_obs'], integral, history)
            mask = np.zeros(self.env.num_envs, dtype=bool)
            mask[idx] = True
            self.base.reset(mask)
            if self.history is not None:
                self.history.reset(mask)
        return (self._observed(obs), *rest, info)

    def state_dict(self) -> dict[str, Any]:
        out = {**self.env.state_dict(), 'residual_base': self.base.state_dict()}
        if self.history is not None:
            out['residual_history'] = self.history.state_dict()
        return out

    def load_state_dict(self, state: dict[str, Any]) -> None:
        state = dict(state)
        self.base.load_state_dict(state.pop('residual_base'))
        if self.history is not None:
            self.history.load_state_dict(state.pop('residual_history'))
        self.env.load_state_dict(state)


def wrap(env: Any, residual: Residual) -> Any:
    """``env`` with ``residual``'s base inside (`ResidualVecEnv`), or ``env`` itself for
    ``'none'``."""
    return env if residual.kind == 'none' else ResidualVecEnv(env, residual)
