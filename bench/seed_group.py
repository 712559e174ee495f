"""Three seeds of the general tracker's recipe: one process per seed side by side (how
``reproduce.sh`` ran them) against one process that trains them as one batched learner
(``omni-train --seeds``, one and two torch threads), the same steps, on this machine, in
one run.

Each way trains the same three seeds for ``--steps`` steps (the shipped recipe's settings
but its length, evaluation every ``--steps``: one evaluation each) and is timed from the
start of its commands to the end of the last. Alone and batched give the same actors (the
tests check it bit for bit; this run checks the last actors too); here the wall time is
measured.

    python bench/seed_group.py [--quick] [--steps N]
"""

from __future__ import annotations

import argparse
import json
import os
import shutil
import subprocess
import sys
import tempfile
import time
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent))
from _common import versions, write  # noqa: E402

RECIPE = ['--task', 'random', '--trajectory', '{"max_yaw_rate":2.5}', '--domain-randomization',
          '--residual', 'pd', '--residual-scale', '0.05', '--caps-temporal', '0.1',
          '--caps-spatial', '0.5', '--caps-sigma', '0.01',
          '--reward-weights', '{"w_heading":0.5,"w_heading_log":0.125}', '--algo', 'ddpg']
"""the general tracker's recipe (policies/reproduce.sh, general_ddpg) without its length"""
SEEDS = ('0', '1', '2')


def _train(extra: list[str]) -> list[str]:
    return [sys.executable, '-m', 'omni_ddpg_agent.cli.train', *RECIPE, '--no-progress',
            *extra]


def side_by_side(steps: int, out: Path) -> float:
    """Wall time of one omni-train process per seed, all started at once."""
    t0 = time.perf_counter()
    procs = [subprocess.Popen(_train(['--steps', str(steps), '--eval-every', str(steps),
                                      '--seed', s, '--out', str(out / f'alone-s{s}')]),
                              stdout=subprocess.DEVNULL)
             for s in SEEDS]
    if any(p.wait() for p in procs):
        raise RuntimeError('a training process failed')
    return time.perf_counter() - t0


def batched(steps: int, out: Path, threads: int) -> float:
    """Wall time of one omni-train --seeds process."""
    t0 = time.perf_counter()
    subprocess.run(_train(['--steps', str(steps), '--eval-every', str(steps), '--threads',
                           str(threads), '--seeds', *SEEDS,
                           '--out', str(out / f'batched{threads}')]),
                   check=True, stdout=subprocess.DEVNULL)
    return time.perf_counter() - t0


def same_actors(out: Path, threads: int) -> bool:
    """Whether the batched run's last actors equal the lone runs' (they should, bit for bit,
    on one thread; two threads may split a product differently)."""
    import torch

    for s in SEEDS:
        a = torch.load(out / f'alone-s{s}' / 'actor_last.pt', weights_only=False)
        b = torch.load(out / f'batched{threads}-s{s}' / 'actor_last.pt', weights_only=False)
        sa, sb = a['state_dict'], b['state_dict']
        if sa.keys() != sb.keys() or not all(torch.equal(sa[k], sb[k]) for k in sa):
            return False
    return True


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split('\n')[0])
    ap.add_argument('--quick', action='store_true')
    ap.add_argument('--steps', type=int, default=None,
                    help='steps per seed (default 60000; --quick 8000)')
    args = ap.parse_args()
    steps = args.steps or (8000 if args.quick else 60_000)
    out = Path(tempfile.mkdtemp(prefix='seed_group_'))
    try:
        walls = {'side_by_side_processes': side_by_side(steps, out),
                 'batched_1_thread': batched(steps, out, 1),
                 'batched_2_threads': batched(steps, out, 2)}
        equal = {'batched_1_thread': same_actors(out, 1),
                 'batched_2_threads': same_actors(out, 2)}
    finally:
        shutil.rmtree(out, ignore_errors=True)
    base = walls['side_by_side_processes']
    write('seed_group', {
        'description': 'three seeds of the general recipe: a process each side by side, or '
                       'one batched process (omni-train --seeds), wall time on this machine',
        'versions': versions('torch', 'numpy'), 'cpus': os.cpu_count(),
        'steps_per_seed': steps, 'seeds': list(SEEDS),
        'wall_s': walls, 'speedup_vs_side_by_side': {k: base / v for k, v in walls.items()},
        'same_actors_as_alone': equal,
    }, args.quick)
    print(json.dumps({'wall_s': walls}))


if __name__ == '__main__':
    main()
