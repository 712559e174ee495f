"""DDPG and TD3 (ROS-free, PyTorch): networks, replay buffer, exploration noise, updates.

Names follow the papers: ``actor``, ``actor_target``, ``qf1`` (and ``qf2`` for TD3),
``qf1_target``, ``next_q_value``. Actions are normalised to [-1, 1] (tanh output).

Design choices, all settings in `AgentConfig`:

* Gradient clipping: ``grad_clip_method='l2norm'`` clips each parameter tensor's gradient
  norm on its own (MATLAB's default ``"l2norm"``); ``'global-l2norm'`` clips the norm over
  all of a network's parameters (``torch.nn.utils.clip_grad_norm_``).
* L2 regularisation: a weight-decay term on the weight matrices only (not the biases),
  through the optimiser.
* TD3 (``algo='td3'``): twin critics with the minimum in the target, target policy
  smoothing (clipped Gaussian noise on the target action), delayed actor and target
  updates (every ``policy_delay`` critic updates).
* Speed: soft target updates with fused ``torch._foreach`` calls under ``no_grad``;
  the Adam optimisers are built with ``foreach`` kernels; the networks are small MLPs,
  run single-threaded by the trainer (fastest on 2 cores).
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import NamedTuple

import numpy as np
import torch
from torch import nn

GRAD_CLIP_METHODS = ('l2norm', 'global-l2norm', 'none')
ALGOS = ('ddpg', 'td3')


@dataclass
class AgentConfig:
    """Settings of the learner (see the presets in `omni_ddpg_agent.settings`)."""

    algo: str = 'ddpg'
    """'ddpg' or 'td3'."""
    hidden: tuple[int, ...] = (128, 128)
    """hidden layer sizes of actor and critic."""
    gamma: float = 0.99
    """discount factor."""
    tau: float = 0.005
    """target smoothing factor, soft update every step."""
    actor_lr: float = 1e-3
    """Adam learning rate of the actor."""
    critic_lr: float = 1e-3
    """Adam learning rate of the critic(s)."""
    weight_decay: float = 0.0
    """L2 regularisation on the weights (MATLAB's L2RegularizationFactor)."""
    grad_clip: float = 0.0
    """gradient threshold; 0 disables clipping."""
    grad_clip_method: str = 'l2norm'
    """'l2norm' (per tensor, MATLAB's default), 'global-l2norm' or 'none'."""
    policy_delay: int = 1
    """critic updates per actor update (TD3 uses 2)."""
    target_noise: float = 0.2
    """TD3 target policy smoothing: std of the noise on the target action (action units)."""
    target_noise_clip: float = 0.5
    """TD3: bound of that noise."""

    def __post_init__(self) -> None:
        if self.algo not in ALGOS:
            raise ValueError(f'algo must be one of {ALGOS}, got {self.algo!r}')
        if self.grad_clip_method not in GRAD_CLIP_METHODS:
            raise ValueError(f'grad_clip_method must be one of {GRAD_CLIP_METHODS}')
        if not 0.0 < self.tau <= 1.0:
            raise ValueError(f'tau must be in (0, 1], got {self.tau}')
        if not 0.0 <= self.gamma <= 1.0:
            raise ValueError(f'gamma must be in [0, 1], got {self.gamma}')
        if self.policy_delay < 1:
            raise ValueError('policy_delay must be >= 1')
        if not self.hidden or any(h < 1 for h in self.hidden):
            raise ValueError(f'hidden must be positive sizes, got {self.hidden}')
        self.hidden = tuple(int(h) for h in self.hidden)


def mlp(sizes: list[int], out_act: nn.Module | None = None) -> nn.Sequential:
    layers: list[nn.Module] = []
    for i in range(len(sizes) - 1):
        layers.append(nn.Linear(sizes[i], sizes[i + 1]))
        if i < len(sizes) - 2:
            layers.append(nn.ReLU())
    if out_act is not None:
        layers.append(out_act)
    return nn.Sequential(*layers)


class Actor(nn.Module):
    """Deterministic policy: observation -> action in [-1, 1]."""

    def __init__(self, obs_size: int, act_size: int, hidden: tuple[int, ...]) -> None:
        super().__init__()
        self.obs_size, self.act_size, self.hidden = obs_size, act_size, tuple(hidden)
        self.net = mlp([obs_size, *hidden, act_size], nn.Tanh())

    def forward(self, obs: torch.Tensor) -> torch.Tensor:
        return self.net(obs)


class QNetwork(nn.Module):
    """Critic: (observation, action) -> Q value."""

    def __init__(self, obs_size: int, act_size: int, hidden: tuple[int, ...]) -> None:
        super().__init__()
        self.net = mlp([obs_size + act_size, *hidden, 1])

    def forward(self, obs: torch.Tensor, act: torch.Tensor) -> torch.Tensor:
        return self.net(torch.cat([obs, act], dim=-1))


class Batch(NamedTuple):
    obs: torch.Tensor
    actions: torch.Tensor
    rewards: torch.Tensor
    next_obs: torch.Tensor
    dones: torch.Tensor


class ReplayBuffer:
    """Ring buffer of transitions, preallocated for its capacity in float32.

    One transition costs ``4 * (2 * obs_size + act_size + 2)`` bytes (observation, next
    observation, action, reward, done flag as float32): 136 bytes with the default
    14-value observation, so 1e6 transitions take 136 MB.
    """

    def __init__(self, capacity: int, obs_size: int, act_size: int, seed: int = 0) -> None:
        if capacity < 1:
            raise ValueError('capacity must be >= 1')
        self.capacity, self.obs_size, self.act_size = int(capacity), obs_size, act_size
        self.obs = np.zeros((self.capacity, obs_size), dtype=np.float32)
        self.next_obs = np.zeros((self.capacity, obs_size), dtype=np.float32)
        self.actions = np.zeros((self.capacity, act_size), dtype=np.float32)
        self.rewards = np.zeros(self.capacity, dtype=np.float32)
        self.dones = np.zeros(self.capacity, dtype=np.float32)
        self.pos = 0
        self.size = 0
        self.rng = np.random.default_rng(seed)

    @property
    def bytes_per_transition(self) -> int:
        return 4 * (2 * self.obs_size + self.act_size + 2)

    @property
    def nbytes(self) -> int:
        return sum(a.nbytes for a in (self.obs, self.next_obs, self.actions, self.rewards,
                                      self.dones))

    def add(self, obs: np.ndarray, actions: np.ndarray, rewards: np.ndarray,
            next_obs: np.ndarray, dones: np.ndarray) -> None:
        """Store a batch of transitions (leading axis = number of transitions)."""
        n = len(obs)
        idx = (self.pos + np.arange(n)) % self.capacity
        self.obs[idx], self.actions[idx], self.rewards[idx] = obs, actions, rewards
        self.next_obs[idx], self.dones[idx] = next_obs, dones
        self.pos = int((self.pos + n) % self.capacity)
        self.size = int(min(self.size + n, self.capacity))

    def sample(self, batch_size: int) -> Batch:
        idx = self.rng.integers(0, self.size, size=batch_size)
        return Batch(torch.from_numpy(self.obs[idx]), torch.from_numpy(self.actions[idx]),
                     torch.from_numpy(self.rewards[idx]), torch.from_numpy(self.next_obs[idx]),
                     torch.from_numpy(self.dones[idx]))

    def state_dict(self) -> dict:
        n = self.size
        return {'capacity': self.capacity, 'pos': self.pos, 'size': n,
                'obs': torch.from_numpy(self.obs[:n].copy()),
                'next_obs': torch.from_numpy(self.next_obs[:n].copy()),
                'actions': torch.from_numpy(self.actions[:n].copy()),
                'rewards': torch.from_numpy(self.rewards[:n].copy()),
                'dones': torch.from_numpy(self.dones[:n].copy()),
                'rng': _rng_state(self.rng)}

    def load_state_dict(self, state: dict) -> None:
        if int(state['capacity']) != self.capacity:
            raise ValueError('replay buffer capacity differs from the checkpoint')
        n = int(state['size'])
        for name in ('obs', 'next_obs', 'actions', 'rewards', 'dones'):
            getattr(self, name)[:n] = state[name].numpy()
        self.pos, self.size = int(state['pos']), n
        self.rng = _rng_from_state(state['rng'])


def _rng_state(rng: np.random.Generator) -> dict:
    s = rng.bit_generator.state
    return {'bit_generator': s['bit_generator'], 'state': int(s['state']['state']),
            'inc': int(s['state']['inc']), 'has_uint32': int(s['has_uint32']),
            'uinteger': int(s['uinteger'])}


def _rng_from_state(d: dict) -> np.random.Generator:
    rng = np.random.default_rng()
    rng.bit_generator.state = {'bit_generator': d['bit_generator'],
                               'state': {'state': int(d['state']), 'inc': int(d['inc'])},
                               'has_uint32': int(d['has_uint32']),
                               'uinteger': int(d['uinteger'])}
    return rng


class OrnsteinUhlenbeckNoise:
    """MATLAB's OU noise: ``v += theta (mu - v) Ts + sigma sqrt(Ts) N(0, 1)``.

    With theta = 1 and Ts = 1 (the paper's settings) each step's value is uncorrelated
    N(mu, sigma^2). ``sigma`` is in normalised action units (the action range is 2).
    """

    def __init__(self, shape: tuple[int, ...], sigma: float, theta: float = 1.0,
                 ts: float = 1.0, mu: float = 0.0, seed: int = 0) -> None:
        self.shape, self.sigma, self.theta, self.ts, self.mu = shape, sigma, theta, ts, mu
        self.rng = np.random.default_rng(seed)
        self.value = np.full(shape, mu, dtype=np.float64)

    def reset(self, mask: np.ndarray | None = None) -> None:
        """Back to the mean (all, or the rows where ``mask`` is true)."""
        if mask is None:
            self.value[...] = self.mu
        else:
            self.value[mask] = self.mu

    def __call__(self) -> np.ndarray:
        self.value += self.theta * (self.mu - self.value) * self.ts \
            + self.sigma * math.sqrt(self.ts) * self.rng.standard_normal(self.shape)
        return self.value.copy()

    def state_dict(self) -> dict:
        return {'value': torch.from_numpy(self.value.copy()), 'rng': _rng_state(self.rng)}

    def load_state_dict(self, state: dict) -> None:
        self.value = state['value'].numpy().copy()
        self.rng = _rng_from_state(state['rng'])


class GaussianNoise(OrnsteinUhlenbeckNoise):
    """Uncorrelated N(0, sigma^2) noise (OU with theta = 1, Ts = 1)."""

    def __init__(self, shape: tuple[int, ...], sigma: float, seed: int = 0) -> None:
        super().__init__(shape, sigma, theta=1.0, ts=1.0, seed=seed)


class Agent:
    """DDPG or TD3 learner on normalised actions.

    :param obs_size: observation length. :param act_size: action length.
    :param config: the settings. :param seed: seeds the networks' initialisation.
    """

    def __init__(self, obs_size: int, act_size: int, config: AgentConfig,
                 seed: int = 0) -> None:
        self.config = config
        torch.manual_seed(seed)
        h = config.hidden
        self.actor = Actor(obs_size, act_size, h)
        self.actor_target = Actor(obs_size, act_size, h)
        n_critics = 2 if config.algo == 'td3' else 1
        self.qfs = nn.ModuleList([QNetwork(obs_size, act_size, h) for _ in range(n_critics)])
        self.qf_targets = nn.ModuleList([QNetwork(obs_size, act_size, h)
                                         for _ in range(n_critics)])
        self.actor_target.load_state_dict(self.actor.state_dict())
        self.qf_targets.load_state_dict(self.qfs.state_dict())
        for p in list(self.actor_target.parameters()) + list(self.qf_targets.parameters()):
            p.requires_grad_(False)
        self.actor_optimizer = torch.optim.Adam(
            _param_groups(self.actor, config.weight_decay), lr=config.actor_lr, foreach=True)
        self.critic_optimizer = torch.optim.Adam(
            _param_groups(self.qfs, config.weight_decay), lr=config.critic_lr, foreach=True)
        self._pairs = (list(self.actor_target.parameters()) +
                       list(self.qf_targets.parameters()),
                       list(self.actor.parameters()) + list(self.qfs.parameters()))
        self._critic_params = list(self.qfs.parameters())
        self._actor_params = list(self.actor.parameters())
        self.generator = torch.Generator().manual_seed(seed + 1)
        self.updates = 0
        self.last_actor_loss = float('nan')

    @torch.no_grad()
    def act(self, obs: np.ndarray) -> np.ndarray:
        """Deterministic action(s) for observation(s)."""
        return self.actor(torch.as_tensor(obs, dtype=torch.float32)).numpy()

    def _clip(self, params: list[torch.Tensor]) -> None:
        c = self.config
        if c.grad_clip <= 0.0 or c.grad_clip_method == 'none':
            return
        if c.grad_clip_method == 'global-l2norm':
            nn.utils.clip_grad_norm_(params, c.grad_clip)
        else:
            for p in params:
                nn.utils.clip_grad_norm_([p], c.grad_clip)

    def update(self, batch: Batch) -> dict[str, float]:
        """One gradient step of the critic(s), and of the actor every ``policy_delay``."""
        c = self.config
        obs, actions, rewards, next_obs, dones = batch
        with torch.no_grad():
            next_actions = self.actor_target(next_obs)
            if c.algo == 'td3':
                noise = torch.randn(next_actions.shape, generator=self.generator) \
                    * c.target_noise
                next_actions = (next_actions + noise.clamp(-c.target_noise_clip,
                                                           c.target_noise_clip)).clamp(-1, 1)
            target_q = self.qf_targets[0](next_obs, next_actions)
            for qf_target in self.qf_targets[1:]:
                target_q = torch.minimum(target_q, qf_target(next_obs, next_actions))
            next_q_value = rewards + (1.0 - dones) * c.gamma * target_q.squeeze(-1)
        q_values = [qf(obs, actions).squeeze(-1) for qf in self.qfs]
        qf_loss = sum(nn.functional.mse_loss(q, next_q_value) for q in q_values)
        self.critic_optimizer.zero_grad(set_to_none=True)
        qf_loss.backward()
        self._clip(self._critic_params)
        self.critic_optimizer.step()
        self.updates += 1
        out = {'qf_loss': float(qf_loss.detach()),
               'qf1_values': float(q_values[0].detach().mean())}
        if self.updates % c.policy_delay == 0:
            actor_loss = -self.qfs[0](obs, self.actor(obs)).mean()
            self.actor_optimizer.zero_grad(set_to_none=True)
            actor_loss.backward()
            self._clip(self._actor_params)
            self.actor_optimizer.step()
            self.last_actor_loss = float(actor_loss.detach())
            self._soft_update()
        out['actor_loss'] = self.last_actor_loss
        return out

    @torch.no_grad()
    def _soft_update(self) -> None:
        targets, sources = self._pairs
        torch._foreach_mul_(targets, 1.0 - self.config.tau)
        torch._foreach_add_(targets, sources, alpha=self.config.tau)

    def state_dict(self) -> dict:
        return {'actor': self.actor.state_dict(), 'actor_target': self.actor_target.state_dict(),
                'qfs': self.qfs.state_dict(), 'qf_targets': self.qf_targets.state_dict(),
                'actor_optimizer': self.actor_optimizer.state_dict(),
                'critic_optimizer': self.critic_optimizer.state_dict(),
                'generator': self.generator.get_state(), 'updates': self.updates}

    def load_state_dict(self, state: dict) -> None:
        self.actor.load_state_dict(state['actor'])
        self.actor_target.load_state_dict(state['actor_target'])
        self.qfs.load_state_dict(state['qfs'])
        self.qf_targets.load_state_dict(state['qf_targets'])
        self.actor_optimizer.load_state_dict(state['actor_optimizer'])
        self.critic_optimizer.load_state_dict(state['critic_optimizer'])
        self.generator.set_state(state['generator'])
        self.updates = int(state['updates'])


def _param_groups(module: nn.Module, weight_decay: float) -> list[dict]:
    weights = [p for n, p in module.named_parameters() if n.endswith('weight')]
    others = [p for n, p in module.named_parameters() if not n.endswith('weight')]
    return [{'params': weights, 'weight_decay': weight_decay},
            {'params': others, 'weight_decay': 0.0}]

