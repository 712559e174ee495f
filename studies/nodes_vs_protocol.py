"""A controller through the ROS nodes against its protocol figures, on the same plant draws.

    python -m studies.nodes_vs_protocol --name realistic_tracker [--draws 10]

For each parameter base and each of the protocol's first ``--draws`` held-out draws
(seeds 900000 on), ``run_policy`` runs the controller's policy on the draw through the
nodes: sim_node on the realistic plant in lockstep, estimator_node fusing its sensors,
reference_node, agent_node acting on ``odometry/filtered``, the recorder. ``omni-bag``'s
analysis scores the bag on ``/ground_truth/odom`` as the protocol scores its rollouts
(after the same 5 s), and each episode is set beside the protocol's episode of the same
plant, reference and the first noise seed in ``studies/results/protocol/NAME/episodes.jsonl``.

The reference is the suite's ``circle``, the paper's circle from rest at the origin: the
nodes start every episode at the origin, and the protocol's other entries start on their
reference's first pose, which sim_node has no parameter for. The sensors' noise is
sim_node's own stream (its ``noise_seed``), where the protocol's batch draws one stream
for all the plants of a job: the figures are the same process, not the same numbers.

The issue's bar: the nodes' median over the episodes within 10 % of the protocol's on the
same episodes. Writes ``studies/results/nodes_vs_protocol/NAME.json`` (every episode, both
figures, the medians and their ratio).
"""

from __future__ import annotations

import argparse
import json
import os
import sys
import tempfile
import time
from pathlib import Path
from typing import Any

from studies.protocol_table import CONTROLLERS, DEFAULT_OUT, _slug
from studies.study_output import progress

OUT = Path('studies/results/nodes_vs_protocol')
ENTRY = 'circle'
EPISODE_S = 15.0  # the suite's circle: omni-eval's 15 s from rest at the origin
BASES = ('paper', 'plausible')


def protocol_rows(name: str) -> dict[tuple[str, int], dict[str, Any]]:
    """The protocol's circle episodes of ``name`` on the analytic plant, first noise seed:
    (base, plant seed) -> row."""
    from omni_ddpg_agent.evaluation.protocol import PROTOCOL, read_episodes
    path = DEFAULT_OUT / _slug(name) / 'episodes.jsonl'
    if not path.exists():
        raise SystemExit(f'{path}: no protocol run of {name!r}; run python -m '
                         f'studies.protocol_table --run --only {name!r} first')
    out = {}
    for row in read_episodes(path):
        plants = row['plants']
        if plants.startswith('realistic ') and row['entry'] == ENTRY \
                and row['noise_seed'] == PROTOCOL.noise_seeds[0]:
            out[plants.split(' ', 1)[1], int(row['plant_seed'])] = row
    return out


def node_episode(policy: str, base: str, seed: int, bag_path: Path) -> dict[str, Any]:
    """One episode of ``policy`` through the nodes on draw ``seed`` of ``base``: the bag's
    figures on the ground truth."""
    from omni_ddpg_agent.ros.runner import Runner
    from omni_msgs_util.analysis import analyze
    with Runner('run_policy', {'policy': policy, 'lockstep': 'true', 'plant': 'realistic',
                               'plant_base': base, 'plant_seed': str(seed),
                               'task': ENTRY, 'bag': str(bag_path)}) as r:
        agent = r.node('agent_node')
        if not r.spin_until(lambda: agent.commands >= int(EPISODE_S / 0.02) + 5, 300.0):
            raise RuntimeError(f'{base} draw {seed}: the loop stalled at {agent.counts()}')
    run = analyze(bag_path, until=EPISODE_S - 0.02)
    if run['scored_on'] != '/ground_truth/odom':
        raise RuntimeError(f'{bag_path}: scored on {run["scored_on"]}, not the ground truth')
    return {'rmse_m': run['metrics']['rmse_m'],
            'odometry_error_rmse_m': run.get('odometry_error_rmse_m')}


def main(argv: list[str] | None = None) -> int:
    import numpy as np
    ap = argparse.ArgumentParser(description=__doc__.split('\n')[0])
    ap.add_argument('--name', required=True, choices=list(CONTROLLERS),
                    help="the controller (studies.protocol_table's name)")
    ap.add_argument('--draws', type=int, default=10, help='draws per base (seeds 900000 on)')
    ap.add_argument('--out', type=Path, default=OUT)
    args = ap.parse_args(argv)
    os.environ.setdefault('ROS_AUTOMATIC_DISCOVERY_RANGE', 'LOCALHOST')
    policy, base_only, _ = CONTROLLERS[args.name]
    if base_only:
        raise SystemExit(f'{args.name}: a base alone has no node parameter; run its base')
    rows = protocol_rows(args.name)
    episodes = []
    start = time.perf_counter()
    with tempfile.TemporaryDirectory() as tmp:
        for base in BASES:
            for seed in range(900000, 900000 + args.draws):
                if (base, seed) not in rows:
                    raise SystemExit(f'the protocol of {args.name} has no {ENTRY} episode on '
                                     f'{base} draw {seed}')
                nodes = node_episode(policy, base, seed, Path(tmp) / f'{base}-{seed}.mcap')
                proto = rows[base, seed]['rmse_m']
                episodes.append({'base': base, 'plant_seed': seed, 'nodes_rmse_m': nodes['rmse_m'],
                                 'protocol_rmse_m': proto,
                                 'ratio': nodes['rmse_m'] / proto})
                progress(f'{base} draw {seed}: nodes {100 * nodes["rmse_m"]:.3f} cm, protocol '
                         f'{100 * proto:.3f} cm ({time.perf_counter() - start:.0f} s so far)')
    result: dict[str, Any] = {
        'command': 'python -m studies.nodes_vs_protocol ' + ' '.join(argv or sys.argv[1:]),
        'controller': args.name, 'policy': policy, 'entry': ENTRY, 'episodes': episodes,
        'wall_s': time.perf_counter() - start}
    for base in (*BASES, 'all'):
        mine = [e for e in episodes if base in ('all', e['base'])]
        n = float(np.median([e['nodes_rmse_m'] for e in mine]))
        p = float(np.median([e['protocol_rmse_m'] for e in mine]))
        result[base] = {'nodes_median_m': n, 'protocol_median_m': p, 'ratio': n / p,
                        'within_10_percent': abs(n - p) <= 0.1 * p,
                        'episode_ratio_range': [min(e['ratio'] for e in mine),
                                                max(e['ratio'] for e in mine)]}
        progress(f'{base}: nodes {100 * n:.3f} cm, protocol {100 * p:.3f} cm, ratio {n / p:.3f}')
    args.out.mkdir(parents=True, exist_ok=True)
    path = args.out / f'{_slug(args.name)}.json'
    path.write_text(json.dumps(result, indent=1) + '\n')
    print(f'wrote {path}')
    return 0


if __name__ == '__main__':
    sys.exit(main())
