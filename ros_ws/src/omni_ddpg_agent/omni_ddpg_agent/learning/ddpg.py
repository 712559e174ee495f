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
* Seeds: `BatchedAgent` runs K seeds' learners as one, their networks stacked along a
  leading axis (`StackedParams`) and the same update code on ``(K, B, n)`` tensors with
  batched products; it equals the K lone learners bit for bit (`ALIGN`).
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
    """A minibatch. With n-step returns (`NStepReplayBuffer`) ``rewards`` are the n-step
    discounted sums, ``boot_obs`` the observation the target bootstraps from (n steps on,
    or the episode's last) and ``discounts`` its factor (gamma^k, 0 after a termination);
    ``next_obs`` stays the next step's (the CAPS temporal term's)."""
    obs: torch.Tensor
    actions: torch.Tensor
    rewards: torch.Tensor
    next_obs: torch.Tensor
    dones: torch.Tensor
    boot_obs: torch.Tensor | None = None
    discounts: torch.Tensor | None = None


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
        self._cols: dict[str, slice | int] = {}
        width = 0
        for name, n in self._layout():  # a width of 0: one column, indexed as a vector
            self._cols[name] = width if n == 0 else slice(width, width + n)
            width += max(n, 1)
        self.data = np.zeros((self.capacity, width), dtype=np.float32)
        for name, cols in self._cols.items():
            setattr(self, name, self.data[:, cols])
        self.pos = 0
        self.size = 0
        self.rng = np.random.default_rng(seed)

    def _layout(self) -> list[tuple[str, int]]:
        o, a = self.obs_size, self.act_size
        return [('obs', o), ('actions', a), ('rewards', 0), ('next_obs', o), ('dones', 0)]

    @property
    def bytes_per_transition(self) -> int:
        return self.data.itemsize * self.data.shape[1]

    @property
    def nbytes(self) -> int:
        return self.data.nbytes

    def add(self, obs: np.ndarray, actions: np.ndarray, rewards: np.ndarray,
            next_obs: np.ndarray, dones: np.ndarray, ends: np.ndarray | None = None) -> None:
        """Store a batch of transitions (leading axis = number of transitions; ``dones``:
        terminated, so not bootstrapped; ``ends``, where an episode ended for any reason,
        matters only to `NStepReplayBuffer`)."""
        self._store({'obs': obs, 'actions': actions, 'rewards': rewards, 'next_obs': next_obs,
                     'dones': dones})

    def _store(self, rows: dict[str, np.ndarray]) -> None:
        """Write rows (one array per column, the same length) at the ring's position."""
        m = len(rows['obs'])
        idx = (self.pos + np.arange(m)) % self.capacity
        for name, values in rows.items():
            getattr(self, name)[idx] = values
        self.pos = int((self.pos + m) % self.capacity)
        self.size = int(min(self.size + m, self.capacity))

    def sample(self, batch_size: int) -> Batch:
        """A minibatch drawn uniformly with replacement; the tensors are column views of
        one gathered block."""
        idx = self.rng.integers(0, self.size, size=batch_size)
        rows = torch.from_numpy(self.data.take(idx, axis=0))
        return Batch(*(rows[:, self._cols[name]] for name in self._cols))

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


class NStepReplayBuffer(ReplayBuffer):
    """A `ReplayBuffer` of n-step transitions (Sutton 1988; as in D4PG and DrQ-v2): each row
    holds the step's own ``obs``, ``actions``, ``next_obs`` and ``dones`` and, for the
    target, ``rewards`` = sum_k gamma^k r_{t+k} over the next n steps or to the episode's
    end, ``boot_obs`` the observation after the last of them and ``discounts`` gamma^k
    (0 once terminated). The critic then learns r_t + ... + gamma^n Q'(s_{t+n}, mu'(s_{t+n})),
    which carries a reward n times further per update. The returns are those of the
    behaviour policy (exploration included), so n > 1 is biased off-policy; a small n
    (3) with small exploration noise keeps that small.

    A step is stored once its window is complete: n steps later, or when its episode ends
    (``ends``: terminated or truncated; a truncation bootstraps from the true last
    observation). The steps still waiting are part of `state_dict`, so a resumed run
    continues exactly. The transitions of one `add` call are one per robot, the robots in
    the same order every call."""

    def __init__(self, capacity: int, obs_size: int, act_size: int, gamma: float,
                 n_step: int, seed: int = 0) -> None:
        if n_step < 1:
            raise ValueError(f'n_step must be >= 1, got {n_step}')
        super().__init__(capacity, obs_size, act_size, seed)
        self.gamma, self.n_step = float(gamma), int(n_step)
        self._powers = self.gamma ** np.arange(self.n_step + 1)
        self._window: dict[str, np.ndarray] | None = None  # (n, robots, ...) by step % n
        self._t = 0  # steps added
        self._start = np.zeros(0, dtype=np.int64)  # each robot's oldest waiting step

    def _layout(self) -> list[tuple[str, int]]:
        return super()._layout() + [('boot_obs', self.obs_size), ('discounts', 0)]

    def _open(self, robots: int) -> None:
        n, o, a = self.n_step, self.obs_size, self.act_size
        self._window = {'obs': np.zeros((n, robots, o), np.float32),
                        'actions': np.zeros((n, robots, a), np.float32),
                        'rewards': np.zeros((n, robots), np.float64),
                        'next_obs': np.zeros((n, robots, o), np.float32)}
        self._start = np.full(robots, self._t, dtype=np.int64)

    def add(self, obs: np.ndarray, actions: np.ndarray, rewards: np.ndarray,
            next_obs: np.ndarray, dones: np.ndarray, ends: np.ndarray | None = None) -> None:
        """One step of every robot; stores the steps whose windows it completes."""
        robots = len(obs)
        if self._window is None:
            self._open(robots)
        if robots != len(self._start):
            raise ValueError(f'an n-step buffer takes one step of each of its {len(self._start)} '
                             f'robots per call, got {robots} transitions')
        w, n, slot = self._window, self.n_step, self._t % self.n_step
        w['obs'][slot], w['actions'][slot], w['rewards'][slot] = obs, actions, rewards
        w['next_obs'][slot] = next_obs
        self._t += 1
        terminated = np.asarray(dones, dtype=bool)
        ended = terminated | (np.asarray(ends, dtype=bool) if ends is not None else False)
        waiting = self._t - self._start
        # the robots whose oldest step now has its n steps: one row each
        full = np.flatnonzero(~ended & (waiting == n))
        if full.size:
            first = self._start[full]
            slots = (first[None, :] + np.arange(n)[:, None]) % n  # (n, F), oldest first
            returns = (self._powers[:n, None] * w['rewards'][slots, full]).sum(0)
            s0 = first % n
            self._store({'obs': w['obs'][s0, full], 'actions': w['actions'][s0, full],
                         'rewards': returns, 'next_obs': w['next_obs'][s0, full],
                         'dones': np.zeros(full.size), 'boot_obs': next_obs[full],
                         'discounts': np.full(full.size, self._powers[n])})
            self._start[full] += 1
        # the robots whose episode ended: every waiting step, its returns to the end
        for e in np.flatnonzero(ended):
            k = int(waiting[e])
            slots = (self._start[e] + np.arange(k)) % n
            r = w['rewards'][slots, e]
            returns = np.empty(k)
            acc = 0.0
            for j in range(k - 1, -1, -1):
                acc = r[j] + self.gamma * acc
                returns[j] = acc
            last_done = np.zeros(k)
            last_done[-1] = float(terminated[e])
            self._store({'obs': w['obs'][slots, e], 'actions': w['actions'][slots, e],
                         'rewards': returns, 'next_obs': w['next_obs'][slots, e],
                         'dones': last_done, 'boot_obs': np.repeat(next_obs[e:e + 1], k, 0),
                         'discounts': (0.0 if terminated[e] else 1.0) * self._powers[k:0:-1]})
            self._start[e] = self._t

    def state_dict(self) -> dict:
        state = super().state_dict() | {'n_step': self.n_step, 'gamma': self.gamma,
                                        't': self._t,
                                        'start': torch.from_numpy(self._start.copy())}
        if self._window is not None:  # tensors: a checkpoint holds no numpy arrays
            state['window'] = {k: torch.from_numpy(v.copy()) for k, v in self._window.items()}
        return state

    def load_state_dict(self, state: dict) -> None:
        if int(state.get('n_step', 1)) != self.n_step or float(
                state.get('gamma', self.gamma)) != self.gamma:
            raise ValueError(f"the checkpoint's replay buffer has n_step "
                             f"{state.get('n_step', 1)}, gamma {state.get('gamma')}; this run "
                             f'{self.n_step}, {self.gamma}')
        super().load_state_dict(state)
        self._t, self._start = int(state['t']), state['start'].numpy().astype(np.int64)
        window = state.get('window')
        self._window = None if window is None else {k: v.numpy().copy()
                                                    for k, v in window.items()}


def bootstrap(batch: Batch | tuple) -> tuple[torch.Tensor, torch.Tensor | None]:
    """What a batch's critic target bootstraps from: ``boot_obs`` and ``discounts`` where it
    has them (n-step returns), else ``next_obs`` and None (the one-step target, gamma (1 -
    done)); a plain 5-tuple is a one-step batch."""
    boot_obs = batch[5] if len(batch) > 5 else None
    discounts = batch[6] if len(batch) > 6 else None
    return (batch[3] if boot_obs is None else boot_obs), discounts


def replay_buffer(capacity: int, obs_size: int, act_size: int, gamma: float, n_step: int = 1,
                  seed: int = 0) -> ReplayBuffer:
    """The replay buffer for ``n_step`` (1: one-step transitions, `ReplayBuffer`)."""
    if n_step == 1:
        return ReplayBuffer(capacity, obs_size, act_size, seed)
    return NStepReplayBuffer(capacity, obs_size, act_size, gamma, n_step, seed)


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


#: every parameter starts at a multiple of this many floats (64 bytes) in its flat tensor,
#: and the tensor's length is one too. MKL's products round a result by where it lies in
#: memory (an output not 16-byte aligned is summed in another order) and the elementwise
#: kernels take a scalar path for a tensor's last few values; aligned and padded, a
#: parameter rounds the same wherever it sits (in a lone learner's tensor or in K seeds'
#: stacked: `BatchedAgent` equals its lone learners bit for bit). The gaps stay zero.
ALIGN = 16


def _aligned(n: int) -> int:
    return -(-n // ALIGN) * ALIGN


class FlatParams:
    """The parameters of some modules moved into one flat float32 tensor, each module
    parameter becoming a view of it (at an `ALIGN`-ed offset), with a gradient tensor of
    the same layout.

    A module keeps working as before (``forward``, ``state_dict``, ``load_state_dict``
    write into the flat tensor), and whole-network operations (the optimiser step, the
    soft target update) become one call on ``flat``. `pack` and `unpack` convert a tensor
    of this layout to and from the parameters concatenated (the optimiser state's format).

    :param modules: the modules, in order; :param weight_decay: L2 factor on the weight
        matrices (the biases get none).
    """

    def __init__(self, modules: list[nn.Module], weight_decay: float = 0.0) -> None:
        named = [(n, p) for m in modules for n, p in m.named_parameters()]
        self.params = [p for _, p in named]
        self._slices, offset = [], 0
        for p in self.params:
            self._slices.append(slice(offset, offset + p.numel()))
            offset = _aligned(offset + p.numel())
        self.size = sum(p.numel() for p in self.params)
        self.flat = torch.zeros(offset)
        self.grad = torch.zeros_like(self.flat)
        self.decay = torch.zeros_like(self.flat) if weight_decay > 0.0 else None
        self.grads = []
        for (name, p), sl in zip(named, self._slices, strict=True):
            self.flat[sl] = p.detach().reshape(-1)
            p.data = self.flat[sl].view_as(p)
            p.requires_grad_(False)
            if self.decay is not None and name.endswith('weight'):
                self.decay[sl] = weight_decay
            self.grads.append(self.grad[sl].view_as(p))

    def layers(self, first: int, count: int) -> list[Layer]:
        """The `Layer` (weight, bias, their gradients) of ``count`` linear layers from
        parameter pair ``first`` on."""
        p, g = self.params, self.grads
        return [Layer(p[2 * i], p[2 * i + 1], g[2 * i], g[2 * i + 1], p[2 * i].t())
                for i in range(first, first + count)]

    def pack(self, tensor: torch.Tensor) -> torch.Tensor:
        """A tensor of ``flat``'s layout as the parameters' values concatenated."""
        return torch.cat([tensor[sl] for sl in self._slices])

    def unpack(self, tensor: torch.Tensor, values: torch.Tensor) -> None:
        """Write `pack`'s format ``values`` into ``tensor`` (of ``flat``'s layout)."""
        if values.shape != (self.size,):
            raise RuntimeError(f'a state of size {tuple(values.shape)} does not fit '
                               f'parameters of size {(self.size,)}')
        offset = 0
        for sl in self._slices:
            n = sl.stop - sl.start
            tensor[sl] = values[offset:offset + n]
            offset += n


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
        """The moments of the parameters (`FlatParams.pack`: not the gaps between them) and
        the step count."""
        return {'exp_avg': self.p.pack(self.exp_avg), 'exp_avg_sq': self.p.pack(self.exp_avg_sq),
                'steps': self.steps}

    def load_state_dict(self, state: dict) -> None:
        self.p.unpack(self.exp_avg, state['exp_avg'])
        self.p.unpack(self.exp_avg_sq, state['exp_avg_sq'])
        self.steps = int(state['steps'])


_relu_backward = kernels.relu_backward
_tanh_backward = kernels.tanh_backward


class Layer(NamedTuple):
    """A linear layer as the update runs it: weight ``(out, in)`` and bias, their gradients
    (None where only the forward pass runs), and the weight's transpose, a view made once
    so that the forward product does not make it on every call. With a leading seed axis
    (`StackedParams.layers`) each is K seeds' at once."""

    w: torch.Tensor
    b: torch.Tensor
    gw: torch.Tensor | None
    gb: torch.Tensor | None
    wt: torch.Tensor


def _batched_affine(b: torch.Tensor, x: torch.Tensor, wt: torch.Tensor) -> torch.Tensor:
    """``x w^T + b`` over a leading seed axis (x ``(K, B, in)``, w^T ``(K, in, out)``, b
    ``(K, 1, out)``): one batched product, which rounds as the K lone products do (checked
    at the learners' shapes; a one-output layer is K lone products)."""
    if wt.shape[2] == 1:  # a one-output layer: MKL's batched product rounds it otherwise
        return torch.stack([torch.addmm(b[k], x[k], wt[k]) for k in range(len(wt))])
    return torch.baddbmm(b, x, wt)


def _forward(layers: list[Layer], x: torch.Tensor, tanh: bool = False) -> list[torch.Tensor]:
    """An MLP's forward pass (ReLU between layers, ``tanh`` on the output if asked); returns
    the input and every layer's activated output, which the backward pass needs. With a
    leading seed axis (`StackedParams.layers`) it runs K networks at once."""
    acts = [x]
    last = len(layers) - 1
    lone = x.dim() == 2
    for i, (_, b, _, _, wt) in enumerate(layers):
        x = torch.addmm(b, x, wt) if lone else _batched_affine(b, x, wt)
        if i < last:
            x.relu_()
        elif tanh:
            x.tanh_()
        acts.append(x)
    return acts


def _backward(layers: list[Layer], acts: list[torch.Tensor],
              grad_out: torch.Tensor, params: bool = True,
              input_cols: slice | None = None) -> torch.Tensor | None:
    """Back-propagate ``grad_out`` (the loss gradient at the pre-activation output of the
    last layer) through an MLP run by `_forward`: writes the weight and bias gradients
    (if ``params``) and returns the gradient at the input columns ``input_cols`` (None if
    not asked)."""
    d = grad_out
    stacked = d.dim() == 3
    for i in range(len(layers) - 1, -1, -1):
        w, _, gw, gb, _ = layers[i]
        if params:
            if stacked:
                torch.bmm(d.transpose(1, 2), acts[i], out=gw)
                torch.sum(d, 1, keepdim=True, out=gb)
            else:
                torch.mm(d.t(), acts[i], out=gw)
                torch.sum(d, 0, out=gb)
        if i > 0:
            d = _relu_backward(torch.matmul(d, w), acts[i], 0.0)
        elif input_cols is not None:
            return torch.matmul(d, w[..., input_cols])
    return None


def _act(layers: list[Layer], obs: np.ndarray) -> np.ndarray:
    """An actor's deterministic actions ``(N, act)`` for observations ``(N, obs)``."""
    x = torch.as_tensor(obs, dtype=torch.float32)
    out = _forward(layers, x.reshape(-1, x.shape[-1]), tanh=True)[-1]
    return out.reshape(x.shape[:-1] + out.shape[-1:]).numpy()


class _Learner:
    """The update both learners run: `Agent` on one seed's networks (tensors ``(B, n)``),
    `BatchedAgent` on K seeds' stacked along a leading axis (``(K, B, n)``). A subclass
    sets the layer lists, the flat parameters and optimisers, ``config``, ``obs_size``,
    ``_act_cols`` and ``updates``, and says how noise is drawn (`_randn`), gradients
    clipped (`_clip`) and a statistic read (`_stat`)."""

    config: AgentConfig
    obs_size: int
    updates: int
    last_actor_loss: float | np.ndarray

    def _wire(self, n: int, n_critics: int) -> None:
        """The layer lists the update runs on (``n`` linear layers a network) and the flat
        tensors of the soft update, from the flat parameters."""
        self._actor = self.actor_params.layers(0, n)
        self._actor_t = self.actor_target_params.layers(0, n)
        self._qfs = [self.critic_params.layers(k * n, n) for k in range(n_critics)]
        self._qfs_t = [self.critic_target_params.layers(k * n, n) for k in range(n_critics)]
        self._targets = [self.actor_target_params.flat, self.critic_target_params.flat]
        self._sources = [self.actor_params.flat, self.critic_params.flat]

    def _randn(self, shape: torch.Size) -> torch.Tensor:
        raise NotImplementedError

    def _clip(self, params: FlatParams) -> None:
        raise NotImplementedError

    def _stat(self, t: torch.Tensor) -> float | np.ndarray:
        raise NotImplementedError

    def _clip_scales(self, norms: list[torch.Tensor]) -> list[torch.Tensor] | torch.Tensor:
        """Per tensor: each gradient's scale; global: one scale (per seed)."""
        c = self.config
        if c.grad_clip_method == 'global-l2norm':
            total = torch.linalg.vector_norm(torch.stack(norms), dim=0)
            return (c.grad_clip / (total + 1e-6)).clamp_(max=1.0)
        return [(c.grad_clip / (n + 1e-6)).clamp_(max=1.0) for n in norms]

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
        obs, actions, rewards, next_obs, dones = batch[:5]
        boot_obs, discounts = bootstrap(batch)  # n-step returns: their own discounts
        # the actor's columns (the critic also sees the privileged ones after them)
        na = self.obs_size
        obs_a, next_obs_a, boot_obs_a = (obs, next_obs, boot_obs) if not c.critic_extra else (
            obs[..., :na], next_obs[..., :na], boot_obs[..., :na])
        # target: r + gamma (1 - done) min_k Q'_k(s', mu'(s') [+ clipped noise])
        next_actions = _forward(self._actor_t, boot_obs_a, tanh=True)[-1]
        if c.algo == 'td3':
            noise = self._randn(next_actions.shape)
            noise.mul_(c.target_noise).clamp_(-c.target_noise_clip, c.target_noise_clip)
            next_actions = next_actions.add_(noise).clamp_(-1.0, 1.0)
        next_x = torch.cat([boot_obs, next_actions], dim=-1)
        target_q = _forward(self._qfs_t[0], next_x)[-1]
        for layers in self._qfs_t[1:]:
            target_q = torch.minimum(target_q, _forward(layers, next_x)[-1])
        not_done = torch.rsub(dones, 1.0).mul_(c.gamma) if discounts is None else discounts
        next_q_value = torch.addcmul(rewards, not_done, target_q[..., 0]).unsqueeze(-1)
        # critic(s): mean squared TD error, summed over the critics
        x = torch.cat([obs, actions], dim=-1)
        n = obs.shape[-2]
        scale = 2.0 / n
        qf_loss: float | np.ndarray = math.nan
        qf1_values: float | np.ndarray = math.nan
        for k, layers in enumerate(self._qfs):
            acts = _forward(layers, x)
            if stats and k == 0:
                qf1_values, qf_loss = self._stat(acts[-1].mean((-2, -1))), 0.0
            diff = acts[-1].sub_(next_q_value)
            if stats:
                qf_loss = qf_loss + self._stat(diff.square().sum((-2, -1))) / n
            _backward(layers, acts, diff.mul_(scale))
        self._clip(self.critic_params)
        self.critic_optimizer.step()
        self.updates += 1
        out = {'qf_loss': qf_loss, 'qf1_values': qf1_values}
        if self.updates > c.actor_warmup and self.updates % c.resolved_policy_delay == 0:
            # actor: maximise Q_1(s, mu(s)) with the critic just updated (and the CAPS
            # terms: one forward pass on the rows [s; s'; s~], one backward pass)
            caps = [w for w in (c.caps_temporal, c.caps_spatial) if w > 0.0]
            rows = [obs_a]
            if c.caps_temporal > 0.0:
                rows.append(next_obs_a)
            if c.caps_spatial > 0.0:
                noise = self._randn(obs_a.shape)
                rows.append(noise.mul_(c.caps_sigma).add_(obs_a))
            pi = _forward(self._actor, torch.cat(rows, dim=-2) if caps else obs_a, tanh=True)
            mu = pi[-1][..., :n, :] if caps else pi[-1]
            q_acts = _forward(self._qfs[0], torch.cat([obs, mu], dim=-1))
            if stats:
                self.last_actor_loss = -self._stat(q_acts[-1].mean((-2, -1)))
            grad_q = torch.full_like(q_acts[-1], -1.0 / n)
            grad_a = _backward(self._qfs[0], q_acts, grad_q, params=False,
                               input_cols=self._act_cols)
            if c.action_penalty > 0.0:  # d/d mu of w mean ||mu||^2 is 2 w mu / n
                if stats:
                    self.last_actor_loss = self.last_actor_loss + c.action_penalty * self._stat(
                        mu.square().sum((-2, -1))) / n
                grad_a = torch.add(grad_a, mu, alpha=2.0 * c.action_penalty / n)
            if caps:  # d/d mu of w mean ||mu - mu_k||^2 is 2 w (mu - mu_k) / n, -that for mu_k
                grad_pi = torch.empty_like(pi[-1])
                grad_pi[..., :n, :] = grad_a
                for k, w in enumerate(caps, start=1):
                    diff = torch.sub(mu, pi[-1][..., k * n:(k + 1) * n, :])
                    if stats:
                        self.last_actor_loss = self.last_actor_loss + w * self._stat(
                            diff.square().sum((-2, -1))) / n
                    diff.mul_(2.0 * w / n)
                    grad_pi[..., :n, :] += diff
                    torch.neg(diff, out=grad_pi[..., k * n:(k + 1) * n, :])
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


class Agent(_Learner):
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
        self.seed = seed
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
        self._wire(n, n_critics)
        self.obs_size, self.act_size = obs_size, act_size
        critic_in = obs_size + config.critic_extra
        self._act_cols = slice(critic_in, critic_in + act_size)
        self.generator = torch.Generator().manual_seed(seed + 1)
        self.updates = 0
        self.last_actor_loss = float('nan')

    @torch.no_grad()
    def act(self, obs: np.ndarray) -> np.ndarray:
        """Deterministic actions ``(N, act)`` for observations ``(N, obs)``."""
        return _act(self._actor, obs)

    def _randn(self, shape: torch.Size) -> torch.Tensor:
        return torch.randn(shape, generator=self.generator)

    def _stat(self, t: torch.Tensor) -> float:
        return float(t)

    def _clip(self, params: FlatParams) -> None:
        c = self.config
        if c.grad_clip <= 0.0 or c.grad_clip_method == 'none':
            return
        scales = self._clip_scales(kernels.foreach_norm(params.grads))
        if isinstance(scales, torch.Tensor):
            params.grad.mul_(scales)
        else:  # per tensor, as torch.nn.utils.clip_grad_norm_ on each tensor alone
            kernels.foreach_mul_(params.grads, scales)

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


class StackedParams:
    """K seeds' copies of the same networks in one flat float32 tensor: each parameter a
    block of K slots (seed-major, each slot `ALIGN`-ed), with a gradient tensor of the same
    layout: the batched twin of `FlatParams`.

    Every seed's module keeps working (its parameters become views of its slots), so a
    seed's actor exports and loads as a lone learner's does; the optimiser and the soft
    target update stay one call each on ``flat``, now for all K seeds, and `layers` gives
    the blocks as ``(K, out, in)`` weights and ``(K, 1, out)`` biases (strided views, the
    slot size apart) for batched matrix products.

    :param seeds_modules: per seed, its modules in order (the same architecture for all).
    :param weight_decay: L2 factor on the weight matrices (the biases get none).
    """

    def __init__(self, seeds_modules: list[list[nn.Module]], weight_decay: float = 0.0) -> None:
        per_seed = [[(n, p) for m in modules for n, p in m.named_parameters()]
                    for modules in seeds_modules]
        self.k = k = len(per_seed)
        names = [n for n, _ in per_seed[0]]
        self.shapes = [p.shape for _, p in per_seed[0]]
        self._starts, offset = [], 0
        for shape in self.shapes:
            self._starts.append((offset, _aligned(shape.numel())))
            offset += k * _aligned(shape.numel())
        self.size = k * sum(shape.numel() for shape in self.shapes)
        self.flat = torch.zeros(offset)
        self.grad = torch.zeros_like(self.flat)
        self.decay = torch.zeros_like(self.flat) if weight_decay > 0.0 else None
        self.blocks, self.grads = [], []
        for j, (name, shape) in enumerate(zip(names, self.shapes, strict=True)):
            for s, seed in enumerate(per_seed):
                p, sl = seed[j][1], self._slot(j, s)
                self.flat[sl] = p.detach().reshape(-1)
                p.data = self.flat[sl].view(shape)
                p.requires_grad_(False)
                if self.decay is not None and name.endswith('weight'):
                    self.decay[sl] = weight_decay
            self.blocks.append(self._block(self.flat, j))
            self.grads.append(self._block(self.grad, j))

    def _slot(self, j: int, seed: int) -> slice:
        start, stride = self._starts[j]
        return slice(start + seed * stride, start + seed * stride + self.shapes[j].numel())

    def _block(self, tensor: torch.Tensor, j: int) -> torch.Tensor:
        """Parameter ``j`` of every seed, ``(K, *shape)``, a view of ``tensor``."""
        start, stride = self._starts[j]
        shape = self.shapes[j]
        inner = [1] * len(shape)  # contiguous strides, from the shape
        for d in range(len(shape) - 2, -1, -1):
            inner[d] = inner[d + 1] * shape[d + 1]
        return tensor.as_strided((self.k, *shape), (stride, *inner), tensor.storage_offset()
                                 + start)

    def layers(self, first: int, count: int) -> list[Layer]:
        """The `Layer` of ``count`` linear layers from parameter pair ``first`` on, every
        seed at once: weights ``(K, out, in)``, biases ``(K, 1, out)``."""
        b, g = self.blocks, self.grads
        return [Layer(b[2 * i], b[2 * i + 1].unsqueeze(1), g[2 * i], g[2 * i + 1].unsqueeze(1),
                      b[2 * i].transpose(1, 2)) for i in range(first, first + count)]

    def seed_layers(self, seed: int, first: int, count: int) -> list[Layer]:
        """Seed ``seed``'s layers (weight and bias, no gradients), as `FlatParams.layers`
        gives a lone learner's."""
        b = self.blocks
        return [Layer(b[2 * i][seed], b[2 * i + 1][seed], None, None, b[2 * i][seed].t())
                for i in range(first, first + count)]

    def gather(self, tensor: torch.Tensor, seed: int) -> torch.Tensor:
        """Seed ``seed``'s part of a tensor of ``flat``'s layout (its optimiser state, say)
        in `FlatParams.pack`'s format: what a lone learner saves."""
        return torch.cat([tensor[self._slot(j, seed)] for j in range(len(self.shapes))])

    def scatter(self, tensor: torch.Tensor, seed: int, values: torch.Tensor) -> None:
        """Write `FlatParams.pack`-format ``values`` into seed ``seed``'s part of ``tensor``."""
        offset = 0
        for j, shape in enumerate(self.shapes):
            n = shape.numel()
            tensor[self._slot(j, seed)] = values[offset:offset + n]
            offset += n

    def pack(self, tensor: torch.Tensor) -> torch.Tensor:
        """Every seed's `gather`, one after another."""
        return torch.cat([self.gather(tensor, s) for s in range(self.k)])

    def unpack(self, tensor: torch.Tensor, values: torch.Tensor) -> None:
        n = self.size // self.k
        for s in range(self.k):
            self.scatter(tensor, s, values[s * n:(s + 1) * n])


class BatchedAgent(_Learner):
    """K seeds' DDPG or TD3 learners as one (``omni-train --seeds``): their actors,
    critics, targets and optimiser states stacked along a leading seed axis
    (`StackedParams`), one update step training all K with batched matrix products.

    Every seed keeps its own generator, and each takes a minibatch of its own
    (``(K, B, ...)``), so that seed k's run is the run its `Agent` would have alone: the
    elementwise steps (Adam, the soft update, clipping's scales) are the same arithmetic,
    and the batched products round as the lone ones do or within float32 rounding (the
    tests state the tolerance). `seed_view` gives each seed the interface of a lone
    `Agent` for its trainer (acting, exporting, checkpoints in the lone format).

    :param agents: the lone learners to stack (same sizes and settings; their current
        weights, optimiser states, generators and update counts are taken over, and their
        modules' parameters become views of the stacked ones: they act with the batch's
        weights, and train only through it)."""

    def __init__(self, agents: list[Agent]) -> None:
        if not agents:
            raise ValueError('a batched learner needs at least one seed')
        first = agents[0]
        for a in agents[1:]:
            if a.config != first.config or (a.obs_size, a.act_size) != (first.obs_size,
                                                                         first.act_size):
                raise ValueError('the seeds of a batched learner must share their settings '
                                 'and sizes')
        if len({a.updates for a in agents}) != 1:
            raise ValueError('the seeds of a batched learner must stand at the same update '
                             f'(they are at {[a.updates for a in agents]})')
        self.agents = agents
        self.config, self.obs_size, self.act_size = first.config, first.obs_size, first.act_size
        self._act_cols = first._act_cols
        self.updates = first.updates
        n_critics, n = len(first.qfs), len(first.config.hidden) + 1
        wd = self.config.weight_decay
        self.actor_params = StackedParams([[a.actor] for a in agents], wd)
        self.critic_params = StackedParams([list(a.qfs) for a in agents], wd)
        self.actor_target_params = StackedParams([[a.actor_target] for a in agents])
        self.critic_target_params = StackedParams([list(a.qf_targets) for a in agents])
        self.actor_optimizer = FlatAdam(self.actor_params, self.config.actor_lr)
        self.critic_optimizer = FlatAdam(self.critic_params, self.config.critic_lr)
        for opt, params, name in ((self.actor_optimizer, self.actor_params, 'actor_optimizer'),
                                  (self.critic_optimizer, self.critic_params,
                                   'critic_optimizer')):
            opt.steps = getattr(first, name).steps
            if any(getattr(a, name).steps != opt.steps for a in agents):
                raise ValueError('the seeds of a batched learner must stand at the same '
                                 'optimiser step')
            for k, a in enumerate(agents):
                lone = getattr(a, name)
                state = lone.state_dict()
                params.scatter(opt.exp_avg, k, state['exp_avg'])
                params.scatter(opt.exp_avg_sq, k, state['exp_avg_sq'])
            opt.lr = getattr(first, name).lr
        self._wire(n, n_critics)
        for k, a in enumerate(agents):  # a taken-over learner acts with its seed's slots
            a._actor = self.actor_params.seed_layers(k, 0, n)
        self.generators = [a.generator for a in agents]
        self.last_actor_loss = np.full(len(agents), np.nan)

    @property
    def seeds(self) -> int:
        return len(self.agents)

    def _randn(self, shape: torch.Size) -> torch.Tensor:
        return torch.stack([torch.randn(shape[1:], generator=g) for g in self.generators])

    def _stat(self, t: torch.Tensor) -> np.ndarray:
        return t.numpy().astype(np.float64)

    def _clip(self, params: FlatParams) -> None:
        c = self.config
        if c.grad_clip <= 0.0 or c.grad_clip_method == 'none':
            return
        k = self.seeds  # each seed's tensors' norms as a lone learner takes them
        each = kernels.foreach_norm([g[s] for g in params.grads for s in range(k)])
        norms = [torch.stack(each[i:i + k]) for i in range(0, len(each), k)]
        scales = self._clip_scales(norms)
        for i, g in enumerate(params.grads):
            s = scales if isinstance(scales, torch.Tensor) else scales[i]
            g.mul_(s.view(-1, *[1] * (g.dim() - 1)))

    def updates_per_seed(self, batch: Batch, stats: bool = True) -> list[dict[str, float]]:
        """`update` on a ``(K, B, ...)`` batch, its statistics split per seed."""
        out = self.update(batch, stats)
        return [{k: float(np.broadcast_to(v, (self.seeds,))[i]) for k, v in out.items()}
                for i in range(self.seeds)]

    def seed_view(self, k: int) -> SeedAgent:
        return SeedAgent(self, k)

    def split(self) -> list[Agent]:
        """The seeds as lone learners again, each as it stands now (a fresh `Agent` loaded
        with its seed's state): how a seed leaves the batch."""
        out = []
        for k, a in enumerate(self.agents):
            lone = Agent(self.obs_size, self.act_size, self.config, seed=a.seed)
            lone.load_state_dict(self.seed_view(k).state_dict())
            out.append(lone)
        return out


class SeedAgent:
    """Seed ``k`` of a `BatchedAgent` with a lone `Agent`'s interface (its trainer acts,
    exports and checkpoints through it; the update is the batch's): ``act``, the modules,
    ``config``, ``updates``, the optimisers (shared: their learning rate is every seed's)
    and ``state_dict`` in the lone learner's format, so that a seed's checkpoint resumes
    alone or batched."""

    def __init__(self, batch: BatchedAgent, k: int) -> None:
        self.batch, self.k = batch, k
        lone = batch.agents[k]
        self.actor, self.actor_target = lone.actor, lone.actor_target
        self.qfs, self.qf_targets = lone.qfs, lone.qf_targets
        self.config, self.obs_size, self.seed = batch.config, batch.obs_size, lone.seed
        self._actor = batch.actor_params.seed_layers(k, 0, len(batch.config.hidden) + 1)

    @property
    def updates(self) -> int:
        return self.batch.updates

    @property
    def actor_optimizer(self) -> FlatAdam:
        return self.batch.actor_optimizer

    @property
    def critic_optimizer(self) -> FlatAdam:
        return self.batch.critic_optimizer

    @property
    def last_actor_loss(self) -> float:
        return float(self.batch.last_actor_loss[self.k])

    @torch.no_grad()
    def act(self, obs: np.ndarray) -> np.ndarray:
        return _act(self._actor, obs)

    def _optimizer_state(self, opt: FlatAdam, params: StackedParams) -> dict:
        return {'exp_avg': params.gather(opt.exp_avg, self.k),
                'exp_avg_sq': params.gather(opt.exp_avg_sq, self.k), 'steps': opt.steps}

    def state_dict(self) -> dict:
        """This seed's state in `Agent.state_dict`'s format (copies, not views)."""
        b = self.batch

        def copied(module: nn.Module) -> dict:
            return {name: t.clone() for name, t in module.state_dict().items()}

        return {'actor': copied(self.actor), 'actor_target': copied(self.actor_target),
                'qfs': copied(self.qfs), 'qf_targets': copied(self.qf_targets),
                'actor_optimizer': self._optimizer_state(b.actor_optimizer, b.actor_params),
                'critic_optimizer': self._optimizer_state(b.critic_optimizer,
                                                          b.critic_params),
                'generator': b.generators[self.k].get_state(), 'updates': b.updates}


def stack_batches(batches: list[Batch]) -> Batch:
    """K seeds' minibatches as one ``(K, B, ...)`` batch for `BatchedAgent.update`."""
    return Batch(*(None if parts[0] is None else torch.stack(parts)
                   for parts in zip(*batches, strict=True)))
