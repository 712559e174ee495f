"""One actor file from several actors of one recipe (their seeds): the ensemble's action is
the mean of the members' actions, each after its own tanh (`omni_ddpg_agent.ensemble`),
written as an ordinary actor file that every deployment path runs:

    python tools/ensemble_actors.py runs/ens.pt runs/s0/actor.pt runs/s1/actor.pt \\
        runs/s2/actor.pt

The members must deploy alike (network sizes, observation, action scale, drive, control
period, residual base); the file's ``ensemble`` entry lists each member's file, seed, step
and evaluation.
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

from omni_ddpg_agent.ensemble import fold_files
from omni_ddpg_agent.policy import atomic_save


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split('\n')[0])
    ap.add_argument('out', type=Path, help='the ensemble, .pt')
    ap.add_argument('actors', type=Path, nargs='+', help='two or more actors, .pt')
    args = ap.parse_args(argv)
    try:
        record = fold_files(args.actors)
    except (OSError, ValueError) as e:  # PolicyFileError is a ValueError
        print(f'ensemble_actors: {e}', file=sys.stderr)
        return 2
    args.out.parent.mkdir(parents=True, exist_ok=True)
    atomic_save(record, args.out)
    print(f"wrote {args.out}: {len(args.actors)} members, hidden {record['hidden']}")
    return 0


if __name__ == '__main__':
    sys.exit(main())
