"""The learner's settings (ROS-free, no torch): `AgentConfig`, every field documented.

`omni_ddpg_agent.training.settings.TrainSettings` is this class with the training run's
settings added, so each field is defined once; `check_field_types` checks any such
dataclass against its annotations. Kept apart from `omni_ddpg_agent.learning.ddpg` so
that reading or checking settings (``omni-launch train``, sweep files) never imports
torch.
"""

from __future__ import annotations

import math
import numbers
from dataclasses import dataclass, fields
from typing import Any

GRAD_CLIP_METHODS = ('l2norm', 'global-l2norm', 'none')
ALGOS = ('ddpg', 'td3')


@dataclass
class AgentConfig:
    """Settings of the learner. `omni_ddpg_agent.training.settings.TrainSettings` is this
    class with the training run's settings added, so each of these fields is defined here
    only (its presets and ``omni-train`` flags included)."""

    algo: str = 'ddpg'
    """'ddpg' or 'td3'."""
    hidden: tuple[int, ...] = (128, 128)
    """hidden layer sizes of actor and critic."""
    gamma: float = 0.99
    """discount factor."""
    n_step: int = 1
    """steps of reward in each critic target: r_t + ... + gamma^(n-1) r_(t+n-1) +
    gamma^n Q'(s_(t+n)), cut at the episode's end (1: the one-step target of DDPG and TD3).
    The replay buffer is then `omni_ddpg_agent.learning.ddpg.NStepReplayBuffer`; the returns
    are the exploring policy's, so n > 1 is biased off-policy (keep it small, e.g. 3)."""
    tau: float = 5e-3
    """target smoothing factor: on each actor update (every policy_delay critic updates) the
    targets move this fraction of the way to the networks."""
    actor_lr: float = 1e-3
    """actor learning rate (Adam)."""
    critic_lr: float = 1e-3
    """critic learning rate (Adam; each critic)."""
    weight_decay: float = 0.0
    """L2 regularisation on the weight matrices, not the biases (MATLAB's
    L2RegularizationFactor)."""
    grad_clip: float = 0.0
    """gradient threshold (0: off)."""
    grad_clip_method: str = 'l2norm'
    """'l2norm' (each tensor on its own, MATLAB's default), 'global-l2norm' (over a network)
    or 'none'."""
    policy_delay: int = 0
    """critic updates per actor and target update (0: 1 for DDPG, 2 for TD3)."""
    actor_warmup: int = 0
    """critic updates before the first actor and target update (0: none). Fine-tuning
    (init_actor) wants some: the new critic first learns the values of the actor it
    starts from, so the first actor steps follow a critic that knows it."""
    actor_zero_init: bool = False
    """the actor's last layer starts at zero, so that the new actor outputs 0 everywhere. A
    residual actor (`TrainSettings.residual`) then starts as its base alone: its first
    evaluation, at step 0, is the base's, and exploration starts around the base."""
    critic_extra: int = 0
    """privileged columns the critic sees and the actor does not (asymmetric actor-critic,
    Pinto et al. 2018): the replay buffer's observations are the actor's followed by these,
    the critic takes all of them, the actor the first ``obs_size``. 0: none."""
    target_noise: float = 0.2
    """TD3 target policy smoothing: std of the noise on the target action, normalised action
    units."""
    target_noise_clip: float = 0.5
    """TD3: bound of that noise, normalised action units."""
    caps_temporal: float = 0.0
    """CAPS temporal smoothness weight lambda_T on mean ||pi(s) - pi(s')||^2 in the actor
    loss, s' the transition's next observation (normalised action units squared; 0: off)."""
    caps_spatial: float = 0.0
    """CAPS spatial smoothness weight lambda_S on mean ||pi(s) - pi(s + N(0, caps_sigma^2))||^2
    in the actor loss (0: off)."""
    caps_sigma: float = 0.05
    """CAPS spatial term: std of the observation perturbation, observation units."""
    action_penalty: float = 0.0
    """weight lambda_A on mean ||pi(s)||^2 in the actor loss (normalised action units
    squared; 0: off). With a residual base it pulls the learned correction to 0 wherever
    the critic sees no gain in it, so that the base acts alone where it is good."""

    def __post_init__(self) -> None:
        if isinstance(self.hidden, list):
            self.hidden = tuple(self.hidden)
        self.validate()

    @property
    def resolved_policy_delay(self) -> int:
        """``policy_delay``, its 0 replaced by the algorithm's value (1 for DDPG, 2 for TD3)."""
        return self.policy_delay or (2 if self.algo == 'td3' else 1)

    def validate(self) -> None:
        """Raise ValueError on a setting of the wrong type (each field's annotation: a
        float is a finite number, an int a whole number, a str a string, a bool true or
        false) or out of range."""
        check_field_types(self)
        if self.algo not in ALGOS:
            raise ValueError(f'algo must be one of {ALGOS}, got {self.algo!r}')
        if self.grad_clip_method not in GRAD_CLIP_METHODS:
            raise ValueError(f'grad_clip_method must be one of {GRAD_CLIP_METHODS}')
        if not 0.0 < self.tau <= 1.0:
            raise ValueError(f'tau must be in (0, 1], got {self.tau}')
        if not 0.0 <= self.gamma <= 1.0:
            raise ValueError(f'gamma must be in [0, 1], got {self.gamma}')
        if not 1 <= self.n_step <= 1000:
            raise ValueError(f'n_step must be in [1, 1000], got {self.n_step}')
        if self.critic_extra < 0:
            raise ValueError(f'critic_extra must be >= 0, got {self.critic_extra}')
        if self.actor_warmup < 0:
            raise ValueError(f'actor_warmup must be >= 0, got {self.actor_warmup}')
        if self.policy_delay < 0:
            raise ValueError('policy_delay must be >= 0 (0: 1 for DDPG, 2 for TD3)')
        if not self.hidden or any(h < 1 for h in self.hidden):
            raise ValueError(f'hidden must be positive sizes, got {self.hidden}')
        for name in ('caps_temporal', 'caps_spatial', 'action_penalty'):
            if not getattr(self, name) >= 0.0:
                raise ValueError(f'{name} must be >= 0, got {getattr(self, name)}')
        if not self.caps_sigma > 0.0:
            raise ValueError(f'caps_sigma must be positive, got {self.caps_sigma}')
        for name in ('actor_lr', 'critic_lr'):
            if not getattr(self, name) > 0.0:
                raise ValueError(f'{name} must be positive, got {getattr(self, name)}')
        if self.weight_decay < 0.0 or self.grad_clip < 0.0:
            raise ValueError('weight_decay and grad_clip must be >= 0 (0: off)')


def _whole(value: Any) -> Any:
    """``value`` as an int if it is a whole number (3 or 3.0; not a bool), else itself."""
    if isinstance(value, float) and value.is_integer():
        return int(value)
    return value


def _is_int(value: Any) -> bool:
    return isinstance(value, numbers.Integral) and not isinstance(value, bool)


def check_field_types(obj: Any) -> None:
    """Check (and normalise) each field of the dataclass ``obj`` against its annotation:
    ``float`` a finite real number (stored as a float), ``int`` a whole number (3.0 is
    stored as 3), ``bool`` true or false, ``str`` a string, ``tuple[int, ...]`` a sequence
    of whole numbers (stored as a tuple of ints); other annotations are left to the
    range checks. Raises ValueError naming the field."""
    for f in fields(obj):
        value, kind = getattr(obj, f.name), f.type
        if kind == 'float':
            ok = isinstance(value, numbers.Real) and not isinstance(value, bool)
            if ok:
                try:
                    value = float(value)
                except OverflowError:  # an integer past the float range
                    ok = False
            ok = ok and math.isfinite(value)
            what = 'a finite number'
        elif kind == 'int':
            value = _whole(value)
            ok, what = _is_int(value), 'a whole number'
            value = int(value) if ok else value
        elif kind == 'bool':
            ok, what = isinstance(value, bool), 'true or false'
        elif kind == 'str':
            ok, what = isinstance(value, str), 'a string'
        elif kind == 'tuple[int, ...]':
            what = 'a list of whole numbers'
            ok = isinstance(value, (tuple, list)) and all(_is_int(_whole(v)) for v in value)
            value = tuple(int(_whole(v)) for v in value) if ok else value
        else:
            continue
        if not ok:
            raise ValueError(f'{f.name} must be {what}, got {value!r}')
        setattr(obj, f.name, value)
