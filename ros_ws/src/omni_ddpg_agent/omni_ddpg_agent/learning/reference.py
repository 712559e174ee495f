"""The textbook DDPG/TD3 update: autograd and ``torch.optim.Adam`` on ordinary modules.

`ReferenceLearner` is CleanRL's update (``ddpg_continuous_action.py``, ``td3_continuous_
action.py``) on the networks of `omni_ddpg_agent.learning.ddpg` (`Actor`, `QNetwork`) with the
same `AgentConfig`: the weight decay, gradient clipping and TD3 settings mean what they
mean for `Agent`, the CAPS smoothness terms too. Built with the same seed, it starts
from the same weights as `Agent` and draws the same TD3 target noise and CAPS
perturbations, so after the same minibatches the two hold the same networks to
rounding: the test of `Agent.update` runs both in float64, and
``bench/update_throughput.py`` times this one as the plain PyTorch loop.
"""

from __future__ import annotations

import torch
from torch import nn

from .ddpg import AgentConfig, Batch, bootstrap, make_networks


def _adam(module: nn.Module, lr: float, weight_decay: float) -> torch.optim.Adam:
    """Adam with L2 weight decay on the weight matrices only (as `Agent`'s)."""
    named = list(module.named_parameters())
    return torch.optim.Adam(
        [{'params': [p for n, p in named if n.endswith('weight')],
          'weight_decay': weight_decay},
         {'params': [p for n, p in named if not n.endswith('weight')]}], lr=lr)


class ReferenceLearner:
    """DDPG or TD3 written the textbook way (autograd graph, ``torch.optim.Adam``,
    ``clip_grad_norm_``, a soft update per parameter).

    :param obs_size: observation length. :param act_size: action length.
    :param config: the settings (those of `Agent`). :param seed: seeds the networks'
        initialisation and the TD3 target noise as `Agent`'s seed does.
    """

    def __init__(self, obs_size: int, act_size: int, config: AgentConfig,
                 seed: int = 0) -> None:
        self.config = config
        # the networks of Agent(seed): the same initial weights
        self.actor, self.actor_target, self.qfs, self.qf_targets = make_networks(
            obs_size, act_size, config, seed)
        self.actor_optimizer = _adam(self.actor, config.actor_lr, config.weight_decay)
        self.critic_optimizer = _adam(self.qfs, config.critic_lr, config.weight_decay)
        self.generator = torch.Generator().manual_seed(seed + 1)
        self.updates = 0

    def _step(self, optimizer: torch.optim.Optimizer, params: list[nn.Parameter]) -> None:
        c = self.config
        if c.grad_clip > 0.0 and c.grad_clip_method != 'none':
            if c.grad_clip_method == 'global-l2norm':
                nn.utils.clip_grad_norm_(params, c.grad_clip)
            else:  # MATLAB's l2norm: each tensor on its own
                for p in params:
                    nn.utils.clip_grad_norm_([p], c.grad_clip)
        optimizer.step()

    def update(self, batch: Batch) -> dict[str, float]:
        """One critic step, and every ``policy_delay`` critic steps one actor step (with
        the CAPS smoothness terms and the action penalty where their weights are set) and
        the soft target update; returns the critic loss (summed over the critics) and, on
        an actor step, the actor loss."""
        c = self.config
        obs, actions, rewards, next_obs, dones = batch[:5]
        boot_obs, discounts = bootstrap(batch)  # n-step returns: their own discounts
        rewards, dones = rewards.reshape(-1), dones.reshape(-1)
        discounts = (1 - dones) * c.gamma if discounts is None else discounts.reshape(-1)
        n = obs.shape[1] - c.critic_extra  # the actor's columns; the critic sees them all
        with torch.no_grad():
            next_actions = self.actor_target(boot_obs[:, :n])
            if c.algo == 'td3':
                noise = torch.randn(next_actions.shape, generator=self.generator)
                noise = (noise * c.target_noise).clamp(-c.target_noise_clip,
                                                       c.target_noise_clip)
                next_actions = (next_actions + noise).clamp(-1.0, 1.0)
            target_q = torch.stack([q(boot_obs, next_actions) for q in self.qf_targets])
            next_q_value = rewards + discounts * target_q.min(0).values.view(-1)
        qf_loss = sum(nn.functional.mse_loss(q(obs, actions).view(-1), next_q_value)
                      for q in self.qfs)
        self.critic_optimizer.zero_grad()
        qf_loss.backward()
        self._step(self.critic_optimizer, list(self.qfs.parameters()))
        self.updates += 1
        out = {'qf_loss': float(qf_loss.detach())}
        if self.updates > c.actor_warmup and self.updates % c.resolved_policy_delay == 0:
            mu = self.actor(obs[:, :n])
            actor_loss = -self.qfs[0](obs, mu).mean()
            # CAPS (Mysore et al. 2021): temporal and spatial smoothness of the policy
            if c.caps_temporal > 0.0:
                actor_loss = actor_loss + c.caps_temporal * (
                    (mu - self.actor(next_obs[:, :n])) ** 2).sum(1).mean()
            if c.caps_spatial > 0.0:
                noise = torch.randn(obs[:, :n].shape, generator=self.generator)
                perturbed = obs[:, :n] + c.caps_sigma * noise
                actor_loss = actor_loss + c.caps_spatial * (
                    (mu - self.actor(perturbed)) ** 2).sum(1).mean()
            if c.action_penalty > 0.0:
                actor_loss = actor_loss + c.action_penalty * (mu ** 2).sum(1).mean()
            self.actor_optimizer.zero_grad()
            actor_loss.backward()
            self._step(self.actor_optimizer, list(self.actor.parameters()))
            with torch.no_grad():
                for net, target in ((self.actor, self.actor_target),
                                    (self.qfs, self.qf_targets)):
                    for p, tp in zip(net.parameters(), target.parameters()):
                        tp.mul_(1.0 - c.tau).add_(c.tau * p)
            out['actor_loss'] = float(actor_loss.detach())
        return out
