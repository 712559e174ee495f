"""How far the update is from the hardware: the FLOP rate of our DDPG and TD3 updates as a
fraction of this machine's one-core FP32 matrix-product peak, both measured in the same run
on one torch thread.

* FLOPs per update are counted on the real update (`omni_ddpg_agent.learning.ddpg.Agent.update`,
  batch 128, network 128-128 and 400-300, observation 14, action 3) by
  ``torch.utils.flop_counter.FlopCounterMode`` (the matrix products, forward and the
  hand-written backward, 2 FLOPs per multiply-add), and checked against the count from the
  layer shapes (`analytic_flops`).
* The peak is the best of repeated ``torch.mm`` on square FP32 matrices (512 to 2048) on
  one thread: what MKL reaches on this core when nothing but arithmetic matters. It is
  measured at the start and again (512 x 512) before every timed repeat, and the fraction
  is taken against the best rate seen anywhere in the run (``peak_gflop_per_s``), the
  strictest bound; the median over repeats of each repeat's rate against the peak measured
  just before it (``fraction_of_peak_same_repeat``) is given beside it, as the figure a
  drift of the machine's speed during the run does not move. The same product at the
  update's own shapes (128 x 128 weights, batch 128) is reported too: small products
  cannot reach the peak, and that bound is the fair one for this update.
* The shipped update (``shipped_128x128``): the general tracker's learner as its recipe
  trains it (`policies/general_ddpg.train.json`: DDPG at 128-128 and batch 128 with the
  CAPS smoothness terms), its losses computed on one update in every step's
  ``envs * updates_per_step`` as the trainer asks for them (`Trainer.learn`).
* The batched learner (`omni_ddpg_agent.learning.ddpg.BatchedAgent`, ``omni-train
  --seeds``): K seeds' updates as one, at 128-128 and batch 128, K = 3 (the shipped
  ensembles' seeds) and 8. Its rate is given in all (K seeds' FLOPs per batched update)
  and per seed, against the lone update timed in the same repeats (interleaved, so that a
  change of the machine's speed hits both alike).

    python bench/update_flops.py [--quick]
"""

from __future__ import annotations

import argparse
import json
import os
import sys
import time
from pathlib import Path

import torch
from torch.utils.flop_counter import FlopCounterMode

sys.path.insert(0, str(Path(__file__).resolve().parent))
from _common import mm_rate, summary, versions, write  # noqa: E402
from update_throughput import ACT, BATCH, OBS, _config, _timed, fill  # noqa: E402

from omni_ddpg_agent.actors.torch_actor import safe_load  # noqa: E402
from omni_ddpg_agent.learning.config import AgentConfig  # noqa: E402
from omni_ddpg_agent.learning.ddpg import (  # noqa: E402
    Agent,
    BatchedAgent,
    ReplayBuffer,
    stack_batches,
)

SEEDS = (3, 8)
"""the batched learner's seed counts measured"""

SHIPPED = Path(__file__).resolve().parents[1] / 'ros_ws/src/omni_ddpg_agent/policies/general_ddpg'
"""the shipped tracker whose training update `shipped_learner` rebuilds"""


def shipped_learner() -> tuple[AgentConfig, int, int]:
    """The shipped general tracker's learner settings, its observation length and the
    updates per step of its robots (one of them with its losses)."""
    from omni_ddpg_agent.training.settings import TrainSettings
    record = json.loads(SHIPPED.with_suffix('.train.json').read_text())
    settings = TrainSettings.from_dict(record['settings'])
    per_step = settings.envs * settings.updates_per_step
    if per_step != int(per_step) or per_step < 1:
        raise ValueError(f'{per_step} updates per step: not a whole number')
    return settings.agent_config(), int(safe_load(SHIPPED.with_suffix('.pt'))['obs_size']), \
        int(per_step)


def mlp_flops(sizes: list[int]) -> int:
    """Forward FLOPs per sample of an MLP with layer widths ``sizes`` (2 per multiply-add)."""
    return sum(2 * a * b for a, b in zip(sizes[:-1], sizes[1:], strict=True))


def analytic_flops(algo: str, hidden: tuple[int, ...], batch: int = BATCH) -> float:
    """Matrix-product FLOPs of one update (averaged over the actor's period) from the
    shapes: target actor and critic(s) forward; each critic forward and backward (weight
    and input gradients except the input layer's input gradient); every ``policy_delay``
    updates the actor forward, the first critic forward and its input gradient, and the
    actor backward."""
    cfg = _config(algo, hidden)
    critics = 2 if algo == 'td3' else 1
    actor = [OBS, *hidden, ACT]
    critic = [OBS + ACT, *hidden, 1]
    fa, fc = mlp_flops(actor), mlp_flops(critic)
    first_in_c, first_in_a = 2 * critic[0] * critic[1], 2 * actor[0] * actor[1]
    target = fa + critics * fc
    critic_step = critics * (fc + 2 * fc - first_in_c)  # forward, weight and input grads
    actor_step = fa + fc + fc + (2 * fa - first_in_a)  # critic input grads, actor backward
    return batch * (target + critic_step + actor_step / cfg.resolved_policy_delay)


def counted_flops(algo: str, hidden: tuple[int, ...], updates: int = 4,
                  config: AgentConfig | None = None) -> float:
    """FLOPs per update as FlopCounterMode counts them on ``updates`` real updates (of
    ``config`` where given: its actor updates every time, so the mean is per update)."""
    agent = Agent(OBS, ACT, config or _config(algo, hidden), seed=0)
    buf = ReplayBuffer(20_000, OBS, ACT)
    fill(buf.add)
    batches = [buf.sample(BATCH) for _ in range(updates)]
    agent.update(batches[0], stats=False)  # first-use allocations outside the count
    with FlopCounterMode(display=False) as counter:
        for b in batches:
            agent.update(b, stats=False)
    return counter.get_total_flops() / updates


def counted_batched_flops(algo: str, hidden: tuple[int, ...], k: int,
                          updates: int = 4) -> float:
    """FLOPs per batched update of ``k`` seeds, as FlopCounterMode counts them."""
    learner = BatchedAgent([Agent(OBS, ACT, _config(algo, hidden), seed=s) for s in range(k)])
    buffers = _buffers(k)
    learner.update(stack_batches([b.sample(BATCH) for b in buffers]), stats=False)
    batches = [stack_batches([b.sample(BATCH) for b in buffers]) for _ in range(updates)]
    with FlopCounterMode(display=False) as counter:
        for b in batches:
            learner.update(b, stats=False)
    return counter.get_total_flops() / updates


def _buffers(k: int) -> list[ReplayBuffer]:
    out = []
    for s in range(k):
        buf = ReplayBuffer(20_000, OBS, ACT, seed=s)
        fill(buf.add)
        out.append(buf)
    return out


def timed_batched(learner: BatchedAgent, n: int) -> float:
    """Batched updates per second of ``learner``, each on a minibatch of every seed's own
    replay buffer (sampled and stacked inside the timing, as the lone rate samples its
    minibatch)."""
    buffers = _buffers(learner.seeds)
    for _ in range(20):
        learner.update(stack_batches([b.sample(BATCH) for b in buffers]))
    t0 = time.perf_counter()
    for _ in range(n):
        learner.update(stack_batches([b.sample(BATCH) for b in buffers]))
    return n / (time.perf_counter() - t0)


def timed_repeats(rate, flops: float, repeats: int, peaks: Peaks) -> tuple[list, list]:
    """``rate()`` (updates/s) over ``repeats``, each after a fresh peak measurement, and
    each repeat's FLOP rate against that peak."""
    rates, same = [], []
    for _ in range(repeats):
        peak = peaks.now()
        rates.append(rate())
        same.append(flops * rates[-1] / peak)
    return rates, same


def shipped_figures(n: int, repeats: int, peaks: Peaks) -> dict:
    """The shipped tracker's training update, as `lone_figures` times the plain one."""
    config, obs, per_step = shipped_learner()
    if obs != OBS or config.hidden != (128, 128) or config.policy_delay > 1:
        raise ValueError(f'the shipped learner ({obs} observations, {config.hidden}) is not '
                         'the shape this benchmark fills its buffer for')
    flops = counted_flops(config.algo, config.hidden, config=config)
    rates, same = timed_repeats(lambda: _timed(Agent(OBS, ACT, config, seed=0), n,
                                               losses_every=per_step), flops, repeats, peaks)
    return {'settings': {'caps_temporal': config.caps_temporal,
                         'caps_spatial': config.caps_spatial, 'algo': config.algo,
                         'hidden': list(config.hidden), 'losses_every': per_step},
            'updates_per_s': summary(rates), 'flops_per_update': flops,
            'fraction_of_peak_same_repeat': summary(same)}


class Peaks:
    """The one-core matrix-product peak, measured at the start (several sizes) and again
    before every timed repeat: `now` measures it, `best` is the highest rate seen."""

    def __init__(self, seconds: float, repeat_seconds: float) -> None:
        self.by_size = {f'{s}x{s}': mm_rate(s, s, s, seconds) for s in (512, 1024, 2048)}
        self.repeat_seconds = repeat_seconds
        self.seen = list(self.by_size.values())

    def now(self) -> float:
        rate = mm_rate(512, 512, 512, self.repeat_seconds)
        self.seen.append(rate)
        return rate

    @property
    def best(self) -> float:
        return max(self.seen)


def lone_figures(algo: str, hidden: tuple[int, ...], n: int, repeats: int,
                 peaks: Peaks) -> dict:
    """The lone update's rate over ``repeats``, each after a fresh peak measurement (the
    fractions are finished by `finish`, once the run's best peak is known)."""
    flops = counted_flops(algo, hidden)
    rates, same = timed_repeats(lambda: _timed(Agent(OBS, ACT, _config(algo, hidden), seed=0),
                                               n), flops, repeats, peaks)
    return {'updates_per_s': summary(rates), 'flops_per_update': flops,
            'flops_per_update_analytic': analytic_flops(algo, hidden),
            'fraction_of_peak_same_repeat': summary(same)}


def batched_figures(algo: str, n: int, repeats: int, peaks: Peaks) -> dict[str, dict]:
    """The lone update and the batched ones at 128-128, batch 128, timed in turn after a
    fresh peak measurement in every repeat."""
    hidden = (128, 128)
    lone_flops = counted_flops(algo, hidden)
    flops = {k: counted_batched_flops(algo, hidden, k) for k in SEEDS}
    rates: dict[str, list[float]] = {'lone': [], **{f'k{k}': [] for k in SEEDS}}
    same: dict[str, list[float]] = {f'k{k}': [] for k in SEEDS}
    for _ in range(repeats):
        peak = peaks.now()
        rates['lone'].append(_timed(Agent(OBS, ACT, _config(algo, hidden), seed=0), n))
        for k in SEEDS:
            learner = BatchedAgent([Agent(OBS, ACT, _config(algo, hidden), seed=s)
                                    for s in range(k)])
            rates[f'k{k}'].append(timed_batched(learner, max(10, n // k)))
            same[f'k{k}'].append(flops[k] * rates[f'k{k}'][-1] / peak)
    lone = summary(rates['lone'])
    out = {}
    for k in SEEDS:
        ups = summary(rates[f'k{k}'])
        out[f'{algo}_128x128_batched_{k}'] = {
            'seeds': k, 'batched_updates_per_s': ups,
            'seed_updates_per_s': k * ups['median'],
            'lone_updates_per_s_same_repeats': lone,
            'seed_updates_vs_lone': k * ups['median'] / lone['median'],
            'flops_per_batched_update': flops[k], 'flops_per_seed_update': flops[k] / k,
            'lone_flops_per_update': lone_flops,
            'achieved_gflop_per_s_all_seeds': flops[k] * ups['median'] / 1e9,
            'fraction_of_peak_all_seeds_same_repeat': summary(same[f'k{k}'])}
    return out


def finish(figures: dict[str, dict], peak: float, small: dict[tuple[int, ...], float]) -> None:
    """The fractions against the run's best peak (and the lone figures' against the
    product at the update's shapes), now that the whole run has been measured."""
    for key, f in figures.items():
        if 'seeds' in f:
            f['fraction_of_peak_all_seeds'] = f['achieved_gflop_per_s_all_seeds'] * 1e9 / peak
            f['lone_fraction_of_peak_same_repeats'] = (
                f['lone_flops_per_update'] * f['lone_updates_per_s_same_repeats']['median']
                / peak)
            continue
        achieved = f['flops_per_update'] * f['updates_per_s']['median']
        shape = small[(128, 128) if key.endswith('128x128') else (400, 300)]
        f.update({'achieved_gflop_per_s': achieved / 1e9, 'fraction_of_peak': achieved / peak,
                  'mm_at_update_shape_gflop_per_s': shape / 1e9,
                  'fraction_of_mm_at_update_shape': achieved / shape})


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split('\n')[0])
    ap.add_argument('--quick', action='store_true')
    args = ap.parse_args()
    torch.set_num_threads(1)
    n, repeats, mm_s, repeat_s = (50, 1, 0.2, 0.1) if args.quick else (600, 5, 2.0, 0.5)
    peaks = Peaks(mm_s, repeat_s)
    figures, small = {}, {}
    for hidden in ((128, 128), (400, 300)):
        small[hidden] = mm_rate(BATCH, hidden[0], hidden[1], mm_s)
        for algo in ('ddpg', 'td3'):
            figures[f'{algo}_{hidden[0]}x{hidden[1]}'] = lone_figures(algo, hidden, n, repeats,
                                                                     peaks)
    figures['shipped_128x128'] = shipped_figures(n, repeats, peaks)
    for algo in ('ddpg', 'td3'):
        figures.update(batched_figures(algo, n, repeats, peaks))
    finish(figures, peaks.best, small)
    write('update_flops', {
        'description': 'FLOP rate of the update against the one-core FP32 matmul peak, '
                       'batch 128, 1 torch thread, CPU',
        'versions': versions('torch', 'numpy'), 'updates_per_repeat': n,
        'peak_gflop_per_s': peaks.best / 1e9,
        'peak_by_size_gflop_per_s': {k: v / 1e9 for k, v in peaks.by_size.items()},
        'peak_before_each_repeat_gflop_per_s': summary([v / 1e9 for v in peaks.seen[3:]]),
        'mkl_cbwr': os.environ.get('MKL_CBWR', ''),
        'figures': figures,
    }, args.quick)


if __name__ == '__main__':
    main()
