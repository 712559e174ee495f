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
  updates (every ``policy_delay`` critic updates; 2 by default, 1 for DDPG).
* Targets: a soft update by ``tau`` on every actor update, so every ``policy_delay``
  critic updates.
* Smoothness (CAPS, Mysore et al. 2021): ``caps_temporal`` and ``caps_spatial`` add
  ``mean ||mu(s) - mu(s')||^2`` and ``mean ||mu(s) - mu(s + N(0, caps_sigma^2))||^2`` to
  the actor loss (0: off, and the update is then the one without them).
* Speed: at these sizes (128-128 MLPs, minibatches of 128) an autograd update is bound
  by per-call overhead, not arithmetic. `Agent.update` therefore writes the forward and
  backward passes of the MLPs out (28 matrix products and about 50 other tensor calls
  per DDPG update with its actor step, no graph), keeps each network's parameters in one
  flat tensor (`FlatParams`) so that Adam (`FlatAdam`, PyTorch's fused Adam kernel) and
  the soft target update are one call each on a whole network, samples a minibatch as
  one gather of contiguous replay rows, and computes the reported losses only when asked
  (``stats``). The private PyTorch operators this needs live in
  `omni_ddpg_agent.learning.kernels` (each checked against one torch version, with a public
  fallback); the textbook autograd update of the same networks is
  `omni_ddpg_agent.learning.reference`, and the result equals it to float64 rounding (a test runs
  both). The trainer runs it single-threaded (fastest on 2 cores).
"""

from __future__ import annotations

import math
from typing import NamedTuple

import numpy as np
import torch
from torch import nn

from . import kernels
from .config import AgentConfig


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
    """Deterministic policy: observation -> action in [-1, 1].

    ``members`` > 1: an ensemble of that many actors folded into one network
    (`omni_ddpg_agent.actors.ensemble`): the last hidden layer gives each member's action
    (``members * act_size`` values after the ``tanh``), and a last linear layer their mean.
    """

    def __init__(self, obs_size: int, act_size: int, hidden: tuple[int, ...],
                 members: int = 1) -> None:
        super().__init__()
        self.obs_size, self.act_size, self.hidden = obs_size, act_size, tuple(hidden)
        self.members = members
        if members == 1:
            self.net = mlp([obs_size, *hidden, act_size], nn.Tanh())
        else:
            self.net = nn.Sequential(*mlp([obs_size, *hidden, members * act_size], nn.Tanh()),
                                     nn.Linear(members * act_size, act_size))

    def forward(self, obs: torch.Tensor) -> torch.Tensor:
        return self.net(obs)


class QNetwork(nn.Module):
    """Critic: (observation, action) -> Q value."""

    def __init__(self, obs_size: int, act_size: int, hidden: tuple[int, ...]) -> None:
        super().__init__()
        self.net = mlp([obs_size + act_size, *hidden, 1])

    def forward(self, obs: torch.Tensor, act: torch.Tensor) -> torch.Tensor:
        return self.net(torch.cat([obs, act], dim=-1))


class Networks(NamedTuple):
    actor: Actor
    actor_target: Actor
    qfs: nn.ModuleList
    qf_targets: nn.ModuleList


def make_networks(obs_size: int, act_size: int, config: AgentConfig, seed: int) -> Networks:
    """The actor, the critic(s) (two for TD3) and their targets, initialised from ``seed``
    (the targets start as copies); `Agent` and the reference learner build them here, so
    the same seed gives both the same initial weights."""
    torch.manual_seed(seed)
    h = config.hidden
    actor, actor_target = Actor(obs_size, act_size, h), Actor(obs_size, act_size, h)
    if config.actor_zero_init:
        last = [m for m in actor.net if isinstance(m, nn.Linear)][-1]
        with torch.no_grad():
            last.weight.zero_()
            last.bias.zero_()
    n_critics = 2 if config.algo == 'td3' else 1
    critic_in = obs_size + config.critic_extra  # the actor's observation and the privileged
    qfs = nn.ModuleList([QNetwork(critic_in, act_size, h) for _ in range(n_critics)])
    qf_targets = nn.ModuleList([QNetwork(critic_in, act_size, h) for _ in range(n_critics)])
    actor_target.load_state_dict(actor.state_dict())
    qf_targets.load_state_dict(qfs.state_dict())
    return Networks(actor, actor_target, qfs, qf_targets)


class Batch(NamedTuple):
    obs: torch.Tensor
    actions: torch.Tensor
    rewards: torch.Tensor
    next_obs: torch.Tensor
    dones: torch.Tensor


class ReplayBuffer:
    """Ring buffer of transitions, preallocated for its capacity in float32.

    One row per transition, ``[obs | action | reward | next_obs | done]``, so that a
    minibatch is one gather of contiguous rows (``obs``, ``actions``... are column views of
    the same array). One transition costs ``4 * (2 * obs_size + act_size + 2)`` bytes:
    132 bytes with the default 14-value observation, so 1e6 transitions take 132 MB.
    """

    def __init__(self, capacity: int, obs_size: int, act_size: int, seed: int = 0) -> None:
        if capacity < 1:
            raise ValueError('capacity must be >= 1')
        self.capacity, self.obs_size, self.act_size = int(capacity), obs_size, act_size
        o, a = obs_size, act_size
        self.data = np.zeros((self.capacity, 2 * o + a + 2), dtype=np.float32)
        self._cols = {'obs': slice(0, o), 'actions': slice(o, o + a),
                      'rewards': o + a, 'next_obs': slice(o + a + 1, 2 * o + a + 1),
                      'dones': 2 * o + a + 1}
        for name, cols in self._cols.items():
            setattr(self, name, self.data[:, cols])
        self.pos = 0
        self.size = 0
        self.rng = np.random.default_rng(seed)

    @property
    def bytes_per_transition(self) -> int:
        return 4 * (2 * self.obs_size + self.act_size + 2)

    @property
    def nbytes(self) -> int:
        return self.data.nbytes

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
        """A minibatch drawn uniformly with replacement; the tensors are column views of
        one gathered block."""
        idx = self.rng.integers(0, self.size, size=batch_size)
        rows = torch.from_numpy(self.data.take(idx, axis=0))
        c = self._cols
        return Batch(rows[:, c['obs']], rows[:, c['actions']], rows[:, c['rewards']],
                     rows[:, c['next_obs']], rows[:, c['dones']])

    def state_dict(self) -> dict:
        n = self.size
        state = {'capacity': self.capacity, 'pos': self.pos, 'size': n,
                 'rng': _rng_state(self.rng)}
        for name in self._cols:
            state[name] = torch.from_numpy(getattr(self, name)[:n].copy())
        return state

    def load_state_dict(self, state: dict) -> None:
        if int(state['capacity']) != self.capacity:
            raise ValueError('replay buffer capacity differs from the checkpoint')
        n = int(state['size'])
        for name in self._cols:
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


class FlatParams:
    """The parameters of some modules moved into one flat float32 tensor, each module
    parameter becoming a view of it, with a gradient tensor of the same layout.

    A module keeps working as before (``forward``, ``state_dict``, ``load_state_dict``
    write into the flat tensor), and whole-network operations (the optimiser step, the
    soft target update) become one call on ``flat``.

    :param modules: the modules, in order; :param weight_decay: L2 factor on the weight
        matrices (the biases get none).
    """

    def __init__(self, modules: list[nn.Module], weight_decay: float = 0.0) -> None:
        named = [(n, p) for m in modules for n, p in m.named_parameters()]
        self.params = [p for _, p in named]
        self.flat = torch.cat([p.detach().reshape(-1) for p in self.params])
        self.grad = torch.zeros_like(self.flat)
        self.decay = torch.zeros_like(self.flat) if weight_decay > 0.0 else None
        self.grads, offset = [], 0
        for name, p in named:
            n = p.numel()
            p.data = self.flat[offset:offset + n].view_as(p)
            p.requires_grad_(False)
            if self.decay is not None and name.endswith('weight'):
                self.decay[offset:offset + n] = weight_decay
            self.grads.append(self.grad[offset:offset + n].view_as(p))
            offset += n

    def layers(self, first: int, count: int) -> list[tuple[torch.Tensor, ...]]:
        """(weight, bias, weight gradient, bias gradient) of ``count`` linear layers from
        parameter pair ``first`` on."""
        p, g = self.params, self.grads
        return [(p[2 * i], p[2 * i + 1], g[2 * i], g[2 * i + 1])
                for i in range(first, first + count)]


class FlatAdam:
    """Adam (Kingma & Ba; ``torch.optim.Adam``'s update, with L2 weight decay added to the
    gradient) on one `FlatParams`: one or a handful of tensor calls per step, whatever the
    number of layers.

    The step is PyTorch's fused Adam kernel (what ``torch.optim.Adam(fused=True)`` calls,
    `kernels.fused_adam_`) where this torch has the checked one, otherwise the same
    arithmetic in seven tensor calls (``fused=False`` forces those).
    """

    def __init__(self, params: FlatParams, lr: float, betas: tuple[float, float] = (0.9, 0.999),
                 eps: float = 1e-8, fused: bool | None = None) -> None:
        self.p, self.lr, self.betas, self.eps = params, lr, betas, eps
        self.exp_avg = torch.zeros_like(params.flat)
        self.exp_avg_sq = torch.zeros_like(params.flat)
        self.fused = kernels.fused_adam_ is not None if fused is None else fused
        if self.fused and kernels.fused_adam_ is None:
            raise ValueError(f'fused Adam asked for, but torch {torch.__version__} lacks the '
                             'checked fused Adam kernel (see kernels.py)')
        self._denom = None if self.fused else torch.zeros_like(params.flat)
        self._step = torch.zeros((), dtype=params.flat.dtype)  # the fused kernel's step
        self.steps = 0

    def step(self) -> None:
        b1, b2 = self.betas
        flat, grad = self.p.flat, self.p.grad
        if self.p.decay is not None:
            grad.addcmul_(flat, self.p.decay)
        self.steps += 1
        if self.fused:
            self._step.fill_(self.steps)
            kernels.fused_adam_(flat, grad, self.exp_avg, self.exp_avg_sq, self._step,
                                lr=self.lr, beta1=b1, beta2=b2, eps=self.eps)
            return
        self.exp_avg.lerp_(grad, 1.0 - b1)
        self.exp_avg_sq.mul_(b2).addcmul_(grad, grad, value=1.0 - b2)
        torch.sqrt(self.exp_avg_sq, out=self._denom)
        self._denom.div_(math.sqrt(1.0 - b2 ** self.steps)).add_(self.eps)
        flat.addcdiv_(self.exp_avg, self._denom, value=-self.lr / (1.0 - b1 ** self.steps))

    def state_dict(self) -> dict:
        return {'exp_avg': self.exp_avg.clone(), 'exp_avg_sq': self.exp_avg_sq.clone(),
                'steps': self.steps}

    def load_state_dict(self, state: dict) -> None:
        if state['exp_avg'].shape != self.exp_avg.shape:
            raise RuntimeError(f'optimizer state of size {tuple(state["exp_avg"].shape)} does '
                               f'not fit parameters of size {tuple(self.exp_avg.shape)}')
        self.exp_avg.copy_(state['exp_avg'])
        self.exp_avg_sq.copy_(state['exp_avg_sq'])
        self.steps = int(state['steps'])


_relu_backward = kernels.relu_backward
_tanh_backward = kernels.tanh_backward


def _forward(layers: list[tuple[torch.Tensor, ...]], x: torch.Tensor,
             tanh: bool = False) -> list[torch.Tensor]:
    """An MLP's forward pass (ReLU between layers, ``tanh`` on the output if asked); returns
    the input and every layer's activated output, which the backward pass needs."""
    acts = [x]
    last = len(layers) - 1
    for i, (w, b, *_) in enumerate(layers):
        x = torch.addmm(b, x, w.t())
        if i < last:
            x.relu_()
        elif tanh:
            x.tanh_()
        acts.append(x)
    return acts


def _backward(layers: list[tuple[torch.Tensor, ...]], acts: list[torch.Tensor],
              grad_out: torch.Tensor, params: bool = True,
              input_cols: slice | None = None) -> torch.Tensor | None:
    """Back-propagate ``grad_out`` (the loss gradient at the pre-activation output of the
    last layer) through an MLP run by `_forward`: writes the weight and bias gradients
    (if ``params``) and returns the gradient at the input columns ``input_cols`` (None if
    not asked)."""
    d = grad_out
    for i in range(len(layers) - 1, -1, -1):
        w, _, gw, gb = layers[i]
        if params:
            torch.mm(d.t(), acts[i], out=gw)
            torch.sum(d, 0, out=gb)
        if i > 0:
            d = _relu_backward(d.mm(w), acts[i], 0.0)
        elif input_cols is not None:
            return d.mm(w[:, input_cols])
    return None


class Agent:
    """DDPG or TD3 learner on normalised actions.

    The networks are ordinary modules (`Actor`, `QNetwork`) whose parameters live in
    flat tensors (`FlatParams`), one for the actor and one for the critic(s), each with
    its target copy. `update` runs the forward and backward passes written out for these
    MLPs (no autograd graph), `FlatAdam` steps each flat tensor at once and the soft
    target update is one ``lerp`` per flat tensor: the same mathematics as the textbook
    autograd update (the tests compare the two), in a fraction of the tensor calls.

    :param obs_size: observation length. :param act_size: action length.
    :param config: the settings. :param seed: seeds the networks' initialisation.
    """

    def __init__(self, obs_size: int, act_size: int, config: AgentConfig,
                 seed: int = 0) -> None:
        self.config = config
        h = config.hidden
        self.actor, self.actor_target, self.qfs, self.qf_targets = make_networks(
            obs_size, act_size, config, seed)
        n_critics = len(self.qfs)
        wd = config.weight_decay
        self.actor_params = FlatParams([self.actor], wd)
        self.critic_params = FlatParams(list(self.qfs), wd)
        self.actor_target_params = FlatParams([self.actor_target])
        self.critic_target_params = FlatParams(list(self.qf_targets))
        self.actor_optimizer = FlatAdam(self.actor_params, config.actor_lr)
        self.critic_optimizer = FlatAdam(self.critic_params, config.critic_lr)
        n = len(h) + 1
        self._actor = self.actor_params.layers(0, n)
        self._actor_t = self.actor_target_params.layers(0, n)
        self._qfs = [self.critic_params.layers(k * n, n) for k in range(n_critics)]
        self._qfs_t = [self.critic_target_params.layers(k * n, n) for k in range(n_critics)]
        self._targets = [self.actor_target_params.flat, self.critic_target_params.flat]
        self._sources = [self.actor_params.flat, self.critic_params.flat]
        self.obs_size = obs_size
        critic_in = obs_size + config.critic_extra
        self._act_cols = slice(critic_in, critic_in + act_size)
        self.generator = torch.Generator().manual_seed(seed + 1)
        self.updates = 0
        self.last_actor_loss = float('nan')

    @torch.no_grad()
    def act(self, obs: np.ndarray) -> np.ndarray:
        """Deterministic actions ``(N, act)`` for observations ``(N, obs)``."""
        x = torch.as_tensor(obs, dtype=torch.float32)
        out = _forward(self._actor, x.reshape(-1, x.shape[-1]), tanh=True)[-1]
        return out.reshape(x.shape[:-1] + out.shape[-1:]).numpy()

    def _clip(self, params: FlatParams) -> None:
        c = self.config
        if c.grad_clip <= 0.0 or c.grad_clip_method == 'none':
            return
        norms = kernels.foreach_norm(params.grads)
        if c.grad_clip_method == 'global-l2norm':
            total = torch.linalg.vector_norm(torch.stack(norms))
            params.grad.mul_((c.grad_clip / (total + 1e-6)).clamp_(max=1.0))
        else:  # per tensor, as torch.nn.utils.clip_grad_norm_ on each tensor alone
            scale = [(c.grad_clip / (n + 1e-6)).clamp_(max=1.0) for n in norms]
            kernels.foreach_mul_(params.grads, scale)

    @torch.no_grad()
    def update(self, batch: Batch, stats: bool = True) -> dict[str, float]:
        """One gradient step of the critic(s), and every ``policy_delay`` of the actor and
        the soft target update.

        The actor loss is ``-mean Q_1(s, mu(s))`` plus, where their weights are set, the
        CAPS smoothness terms (Mysore et al. 2021) ``caps_temporal * mean ||mu(s) -
        mu(s')||^2`` and ``caps_spatial * mean ||mu(s) - mu(s~)||^2``, s~ = s + N(0,
        caps_sigma^2) drawn from the learner's generator, and ``action_penalty * mean
        ||mu(s)||^2``.

        Returns the critic loss, the first critic's mean value and the last actor loss;
        with ``stats=False`` they are not computed (NaN; the trainer asks for them only on
        the updates whose losses it checks or logs)."""
        c = self.config
        obs, actions, rewards, next_obs, dones = batch
        # the actor's columns (the critic also sees the privileged ones after them)
        na = self.obs_size
        obs_a, next_obs_a = (obs, next_obs) if not c.critic_extra else (obs[:, :na],
                                                                         next_obs[:, :na])
        # target: r + gamma (1 - done) min_k Q'_k(s', mu'(s') [+ clipped noise])
        next_actions = _forward(self._actor_t, next_obs_a, tanh=True)[-1]
        if c.algo == 'td3':
            noise = torch.randn(next_actions.shape, generator=self.generator)
            noise.mul_(c.target_noise).clamp_(-c.target_noise_clip, c.target_noise_clip)
            next_actions = next_actions.add_(noise).clamp_(-1.0, 1.0)
        next_x = torch.cat([next_obs, next_actions], dim=1)
        target_q = _forward(self._qfs_t[0], next_x)[-1]
        for layers in self._qfs_t[1:]:
            target_q = torch.minimum(target_q, _forward(layers, next_x)[-1])
        not_done = torch.rsub(dones, 1.0).mul_(c.gamma)
        next_q_value = torch.addcmul(rewards, not_done, target_q.view(-1)).view(-1, 1)
        # critic(s): mean squared TD error, summed over the critics
        x = torch.cat([obs, actions], dim=1)
        scale = 2.0 / len(obs)
        qf_loss = qf1_values = math.nan
        for k, layers in enumerate(self._qfs):
            acts = _forward(layers, x)
            if stats and k == 0:
                qf1_values, qf_loss = float(acts[-1].mean()), 0.0
            diff = acts[-1].sub_(next_q_value)
            if stats:
                qf_loss += float(torch.dot(diff.view(-1), diff.view(-1))) / len(obs)
            _backward(layers, acts, diff.mul_(scale))
        self._clip(self.critic_params)
        self.critic_optimizer.step()
        self.updates += 1
        out = {'qf_loss': qf_loss, 'qf1_values': qf1_values}
        if self.updates > c.actor_warmup and self.updates % c.resolved_policy_delay == 0:
            # actor: maximise Q_1(s, mu(s)) with the critic just updated (and the CAPS
            # terms: one forward pass on the rows [s; s'; s~], one backward pass)
            n = len(obs)
            caps = [w for w in (c.caps_temporal, c.caps_spatial) if w > 0.0]
            rows = [obs_a]
            if c.caps_temporal > 0.0:
                rows.append(next_obs_a)
            if c.caps_spatial > 0.0:
                noise = torch.randn(obs_a.shape, generator=self.generator)
                rows.append(noise.mul_(c.caps_sigma).add_(obs_a))
            pi = _forward(self._actor, torch.cat(rows) if caps else obs_a, tanh=True)
            mu = pi[-1][:n] if caps else pi[-1]
            q_acts = _forward(self._qfs[0], torch.cat([obs, mu], dim=1))
            if stats:
                self.last_actor_loss = -float(q_acts[-1].mean())
            grad_q = torch.full_like(q_acts[-1], -1.0 / n)
            grad_a = _backward(self._qfs[0], q_acts, grad_q, params=False,
                               input_cols=self._act_cols)
            if c.action_penalty > 0.0:  # d/d mu of w mean ||mu||^2 is 2 w mu / n
                if stats:
                    self.last_actor_loss += c.action_penalty * float(
                        torch.dot(mu.reshape(-1), mu.reshape(-1))) / n
                grad_a = torch.add(grad_a, mu, alpha=2.0 * c.action_penalty / n)
            if caps:  # d/d mu of w mean ||mu - mu_k||^2 is 2 w (mu - mu_k) / n, -that for mu_k
                grad_pi = torch.empty_like(pi[-1])
                grad_pi[:n] = grad_a
                for k, w in enumerate(caps, start=1):
                    diff = torch.sub(mu, pi[-1][k * n:(k + 1) * n])
                    if stats:
                        self.last_actor_loss += w * float(torch.dot(diff.view(-1),
                                                                    diff.view(-1))) / n
                    diff.mul_(2.0 * w / n)
                    grad_pi[:n] += diff
                    torch.neg(diff, out=grad_pi[k * n:(k + 1) * n])
                grad_a = grad_pi
            _backward(self._actor, pi, _tanh_backward(grad_a, pi[-1]))
            self._clip(self.actor_params)
            self.actor_optimizer.step()
            self._soft_update()
        out['actor_loss'] = self.last_actor_loss
        return out

    @torch.no_grad()
    def _soft_update(self) -> None:
        kernels.foreach_lerp_(self._targets, self._sources, self.config.tau)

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
