"""How far the update is from the hardware: the FLOP rate of our DDPG and TD3 updates as a
fraction of this machine's one-core FP32 matrix-product peak, both measured in the same run
on one torch thread.

* FLOPs per update are counted on the real update (`omni_ddpg_agent.learning.ddpg.Agent.update`,
  batch 128, network 128-128 and 400-300, observation 14, action 3) by
  ``torch.utils.flop_counter.FlopCounterMode`` (the matrix products, forward and the
  hand-written backward, 2 FLOPs per multiply-add), and checked against the count from the
  layer shapes (`analytic_flops`).
* The peak is the best of repeated ``torch.mm`` on square FP32 matrices (512 to 2048) on
  one thread: what MKL reaches on this core when nothing but arithmetic matters. The same
  product at the update's own shapes (128 x 128 weights, batch 128) is reported beside it:
  small products cannot reach the peak, and that bound is the fair one for this update.
* The batched learner (`omni_ddpg_agent.learning.ddpg.BatchedAgent`, ``omni-train
  --seeds``): K seeds' updates as one, at 128-128 and batch 128, K = 3 (the shipped
  ensembles' seeds) and 8. Its rate is given in all (K seeds' FLOPs per batched update)
  and per seed, against the lone update timed in the same repeats (interleaved, so that a
  change of the machine's speed hits both alike).

    python bench/update_flops.py [--quick]
"""

from __future__ import annotations

import argparse
import os
import sys
import time
from pathlib import Path

import torch
from torch.utils.flop_counter import FlopCounterMode

sys.path.insert(0, str(Path(__file__).resolve().parent))
from _common import summary, versions, write  # noqa: E402
from update_throughput import ACT, BATCH, OBS, _config, _timed, fill  # noqa: E402

from omni_ddpg_agent.learning.ddpg import (  # noqa: E402
    Agent,
    BatchedAgent,
    ReplayBuffer,
    stack_batches,
)

SEEDS = (3, 8)
"""the batched learner's seed counts measured"""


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


def counted_flops(algo: str, hidden: tuple[int, ...], updates: int = 4) -> float:
    """FLOPs per update as FlopCounterMode counts them on ``updates`` real updates."""
    agent = Agent(OBS, ACT, _config(algo, hidden), seed=0)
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


def batched_figures(algo: str, n: int, repeats: int, peak: float) -> dict[str, dict]:
    """The lone update and the batched ones at 128-128, batch 128, timed in turn."""
    hidden = (128, 128)
    lone_flops = counted_flops(algo, hidden)
    rates: dict[str, list[float]] = {'lone': [], **{f'k{k}': [] for k in SEEDS}}
    for _ in range(repeats):
        rates['lone'].append(_timed(Agent(OBS, ACT, _config(algo, hidden), seed=0), n))
        for k in SEEDS:
            learner = BatchedAgent([Agent(OBS, ACT, _config(algo, hidden), seed=s)
                                    for s in range(k)])
            rates[f'k{k}'].append(timed_batched(learner, max(10, n // k)))
    lone = summary(rates['lone'])
    out = {}
    for k in SEEDS:
        flops = counted_batched_flops(algo, hidden, k)
        ups = summary(rates[f'k{k}'])
        achieved = flops * ups['median']
        out[f'{algo}_128x128_batched_{k}'] = {
            'seeds': k, 'batched_updates_per_s': ups,
            'seed_updates_per_s': k * ups['median'],
            'lone_updates_per_s_same_repeats': lone,
            'seed_updates_vs_lone': k * ups['median'] / lone['median'],
            'flops_per_batched_update': flops, 'flops_per_seed_update': flops / k,
            'lone_flops_per_update': lone_flops,
            'achieved_gflop_per_s_all_seeds': achieved / 1e9,
            'fraction_of_peak_all_seeds': achieved / peak,
            'lone_fraction_of_peak_same_repeats': lone_flops * lone['median'] / peak}
    return out


def mm_rate(m: int, k: int, n: int, seconds: float) -> float:
    """Best FLOP/s of ``torch.mm`` of (m, k) by (k, n) FP32 over repeats for ``seconds``."""
    a, b = torch.randn(m, k), torch.randn(k, n)
    out = torch.empty(m, n)
    reps = max(1, int(2e8 / (2 * m * k * n)))
    best, end = 0.0, time.perf_counter() + seconds
    while time.perf_counter() < end:
        t0 = time.perf_counter()
        for _ in range(reps):
            torch.mm(a, b, out=out)
        best = max(best, reps * 2 * m * k * n / (time.perf_counter() - t0))
    return best


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split('\n')[0])
    ap.add_argument('--quick', action='store_true')
    args = ap.parse_args()
    torch.set_num_threads(1)
    n, repeats, mm_s = (50, 1, 0.2) if args.quick else (600, 5, 2.0)
    peaks = {f'{s}x{s}': mm_rate(s, s, s, mm_s) for s in (512, 1024, 2048)}
    peak = max(peaks.values())
    figures = {}
    for hidden in ((128, 128), (400, 300)):
        small = mm_rate(BATCH, hidden[0], hidden[1], mm_s)
        for algo in ('ddpg', 'td3'):
            flops = counted_flops(algo, hidden)
            rates = [_timed(Agent(OBS, ACT, _config(algo, hidden), seed=0), n)
                     for _ in range(repeats)]
            ups = summary(rates)
            achieved = flops * ups['median']
            figures[f'{algo}_{hidden[0]}x{hidden[1]}'] = {
                'updates_per_s': ups, 'flops_per_update': flops,
                'flops_per_update_analytic': analytic_flops(algo, hidden),
                'achieved_gflop_per_s': achieved / 1e9,
                'fraction_of_peak': achieved / peak,
                'mm_at_update_shape_gflop_per_s': small / 1e9,
                'fraction_of_mm_at_update_shape': achieved / small}
    for algo in ('ddpg', 'td3'):
        figures.update(batched_figures(algo, n, repeats, peak))
    write('update_flops', {
        'description': 'FLOP rate of the update against the one-core FP32 matmul peak, '
                       'batch 128, 1 torch thread, CPU',
        'versions': versions('torch', 'numpy'), 'updates_per_repeat': n,
        'peak_gflop_per_s': peak / 1e9,
        'peak_by_size_gflop_per_s': {k: v / 1e9 for k, v in peaks.items()},
        'mkl_cbwr': os.environ.get('MKL_CBWR', ''),
        'figures': figures,
    }, args.quick)


if __name__ == '__main__':
    main()
