"""Training settings: one dataclass, every field documented, and the presets.

`TrainSettings` is what ``omni-train`` exposes as flags (``--actor-lr 1e-4`` and so on);
a preset fills the fields first and explicit flags override it.

Presets:

* ``paper``: the paper's DDPG settings (MATLAB R2019a Reinforcement Learning Toolbox):
  gamma 0.99, minibatch 128, buffer 1e6, tau 1e-3 with a soft update every step,
  Ornstein-Uhlenbeck noise with theta 1, Ts 1 and sigma 0.1 (so uncorrelated N(0, 0.1^2)
  in action units, the action range being [-1, 1]), Adam 1e-3 for actor and critic,
  gradient threshold 1 with MATLAB's per-tensor "l2norm", L2 regularisation 1e-5. The
  paper gives no network sizes; MATLAB's examples use 400-300, which this preset takes.
* ``default``: what learns fastest here (see the package README for the measurements):
  a smaller 128-128 network (more updates per second on 2 cores), tau 5e-3 (targets
  follow 5x sooner), batch 128, Gaussian noise of 0.1, no gradient clipping or weight
  decay (neither helped), 8 parallel robots with start-pose noise so that the buffer
  holds varied errors from the first episodes.
"""

from __future__ import annotations

import argparse
import dataclasses
from dataclasses import dataclass, fields
from typing import Any

from .ddpg import AgentConfig

PRESETS: dict[str, dict[str, Any]] = {
    'paper': {
        'hidden': (400, 300), 'gamma': 0.99, 'batch_size': 128, 'buffer_size': 1_000_000,
        'tau': 1e-3, 'noise': 'ou', 'noise_sigma': 0.1, 'noise_theta': 1.0, 'noise_ts': 1.0,
        'actor_lr': 1e-3, 'critic_lr': 1e-3, 'grad_clip': 1.0, 'grad_clip_method': 'l2norm',
        'weight_decay': 1e-5, 'envs': 1, 'init_pose_noise': 0.0,
    },
    'default': {},
}


@dataclass
class TrainSettings:
    """Everything a training run depends on."""

    task: str = 'circle'
    """'circle' or 'point'."""
    algo: str = 'ddpg'
    """'ddpg' or 'td3'."""
    preset: str = 'default'
    """'default' or 'paper' (see the module docstring)."""
    seed: int = 0
    """seeds networks, exploration, replay sampling and start poses."""
    steps: int = 400_000
    """environment steps in all (over all parallel robots)."""
    envs: int = 8
    """robots simulated in parallel."""
    out: str = ''
    """run folder (default runs/<task>-<algo>-<preset>-s<seed>)."""
    hidden: tuple[int, ...] = (128, 128)
    """hidden layer sizes of actor and critic."""
    gamma: float = 0.99
    """discount factor."""
    tau: float = 5e-3
    """target smoothing factor (soft update every actor update)."""
    actor_lr: float = 1e-3
    """actor learning rate (Adam)."""
    critic_lr: float = 1e-3
    """critic learning rate (Adam)."""
    weight_decay: float = 0.0
    """L2 regularisation on the weights."""
    grad_clip: float = 0.0
    """gradient threshold (0: off)."""
    grad_clip_method: str = 'l2norm'
    """'l2norm' (per tensor, MATLAB) or 'global-l2norm'."""
    batch_size: int = 128
    """minibatch size."""
    buffer_size: int = 1_000_000
    """replay buffer capacity, transitions."""
    learning_starts: int = 5_000
    """environment steps of uniform random actions before learning."""
    updates_per_step: float = 0.25
    """gradient updates per environment step."""
    noise: str = 'gaussian'
    """exploration noise: 'gaussian' or 'ou' (MATLAB's update)."""
    noise_sigma: float = 0.1
    """noise standard deviation, normalised action units."""
    noise_theta: float = 1.0
    """OU mean attraction constant."""
    noise_ts: float = 1.0
    """OU sample time (MATLAB's Ts)."""
    policy_delay: int = 0
    """critic updates per actor and target update (0: 1 for DDPG, 2 for TD3)."""
    target_noise: float = 0.2
    """TD3 target smoothing noise std, action units."""
    target_noise_clip: float = 0.5
    """TD3 target smoothing noise bound."""
    observation: str = 'error'
    """'error' (default) or 'paper'."""
    reward: str = 'tracking'
    """'tracking', 'r1' or 'r2'."""
    episode_length: float = 0.0
    """s per episode (0: the task's default)."""
    init_pose_noise: float = 0.05
    """std of the training start pose around the origin (m, rad); evaluation starts at 0."""
    eval_every: int = 10_000
    """environment steps between deterministic evaluations."""
    settle: float = 5.0
    """s left out of the evaluation RMSE."""
    stop_metric: str = 'rmse'
    """what stops training early: 'rmse' (m, evaluation), 'reward' (evaluation return), or
    'none'."""
    stop_threshold: float = 0.0
    """stop when the windowed average of stop_metric passes this (rmse below it, reward
    above it); 0: never."""
    stop_window: int = 3
    """evaluations in the window."""
    checkpoint_every: int = 20_000
    """environment steps between checkpoints."""
    max_minutes: float = 0.0
    """stop after this wall time (0: no limit)."""
    threads: int = 1
    """torch threads (1 is fastest for these network sizes on 2 cores)."""
    flush_denormals: bool = True
    """treat subnormal floats as zero (torch.set_flush_denormal, for the whole process):
    weight decay and Adam's second moments otherwise leave subnormal values in the
    networks that slow every matrix product, by 10x and more with the paper preset."""
    progress: bool = True
    """show a progress bar."""

    def agent_config(self) -> AgentConfig:
        delay = self.policy_delay or (2 if self.algo == 'td3' else 1)
        return AgentConfig(algo=self.algo, hidden=tuple(self.hidden), gamma=self.gamma,
                           tau=self.tau, actor_lr=self.actor_lr, critic_lr=self.critic_lr,
                           weight_decay=self.weight_decay, grad_clip=self.grad_clip,
                           grad_clip_method=self.grad_clip_method, policy_delay=delay,
                           target_noise=self.target_noise,
                           target_noise_clip=self.target_noise_clip)

    def validate(self) -> None:
        checks = [
            (self.task in ('circle', 'point'), 'task must be circle or point'),
            (self.preset in PRESETS, f'preset must be one of {sorted(PRESETS)}'),
            (self.steps > 0, 'steps must be positive'),
            (self.envs > 0, 'envs must be positive'),
            (self.batch_size > 0, 'batch_size must be positive'),
            (self.buffer_size >= self.batch_size, 'buffer_size must be >= batch_size'),
            (self.updates_per_step >= 0, 'updates_per_step must be >= 0'),
            (self.noise in ('gaussian', 'ou'), 'noise must be gaussian or ou'),
            (self.noise_sigma >= 0, 'noise_sigma must be >= 0'),
            (self.eval_every > 0, 'eval_every must be positive'),
            (self.checkpoint_every > 0, 'checkpoint_every must be positive'),
            (self.stop_metric in ('rmse', 'reward', 'none'),
             'stop_metric must be rmse, reward or none'),
            (self.stop_window > 0, 'stop_window must be positive'),
            (self.threads > 0, 'threads must be positive'),
        ]
        for ok, message in checks:
            if not ok:
                raise ValueError(message)
        self.agent_config()  # validates the learner's settings

    def to_dict(self) -> dict[str, Any]:
        return dataclasses.asdict(self)

    @classmethod
    def from_dict(cls, d: dict[str, Any]) -> TrainSettings:
        known = {f.name for f in fields(cls)}
        unknown = set(d) - known
        if unknown:
            raise ValueError(f'unknown settings {sorted(unknown)}')
        s = cls(**d)
        s.hidden = tuple(s.hidden)
        return s


def _field_docs() -> dict[str, str]:
    """The one-line docstrings under each field (read from this file's source)."""
    import ast
    import inspect
    tree = ast.parse(inspect.getsource(TrainSettings))
    docs, body = {}, tree.body[0].body
    for node, nxt in zip(body, body[1:]):
        if isinstance(node, ast.AnnAssign) and isinstance(nxt, ast.Expr) \
                and isinstance(nxt.value, ast.Constant):
            docs[node.target.id] = ' '.join(str(nxt.value.value).split())
    return docs


def build_parser(prog: str, description: str) -> argparse.ArgumentParser:
    ap = argparse.ArgumentParser(prog=prog, description=description,
                                 formatter_class=argparse.ArgumentDefaultsHelpFormatter)
    docs = _field_docs()
    defaults = TrainSettings()
    for f in fields(TrainSettings):
        flag = '--' + f.name.replace('_', '-')
        default = getattr(defaults, f.name)
        kw: dict[str, Any] = {'dest': f.name, 'default': None,
                              'help': f'{docs.get(f.name, "")} (default: {default!r})'}
        if isinstance(default, bool):
            ap.add_argument(flag, action=argparse.BooleanOptionalAction, **kw)
        elif isinstance(default, tuple):
            ap.add_argument(flag, type=int, nargs='+', **kw)
        else:
            ap.add_argument(flag, type=type(default), **kw)
    ap.add_argument('--resume', metavar='DIR', default=None,
                    help='continue the run in DIR from its checkpoint')
    return ap


def settings_from_args(args: argparse.Namespace) -> TrainSettings:
    """Preset values first, then the flags given on the command line."""
    given = {f.name: getattr(args, f.name) for f in fields(TrainSettings)
             if getattr(args, f.name, None) is not None}
    preset = given.get('preset', 'default')
    if preset not in PRESETS:
        raise ValueError(f'preset must be one of {sorted(PRESETS)}, got {preset!r}')
    values = {**PRESETS[preset], **given}
    s = TrainSettings(**{k: (tuple(v) if k == 'hidden' else v) for k, v in values.items()})
    s.validate()
    return s
