"""A copy of a residual actor (``.pt``) with another base controller: an evaluation-only
experiment (the actor is not retrained for it), e.g. an integral added to a ``pd`` actor:

    python tools/swap_residual_base.py runs/exp-k-pd-heading-light/actor.pt \\
        runs/exp-k-eval-integral/ki1.pt --residual pid --ki 1 --integral-zone 0.05

The copy's record says what it is (``residual``, ``residual_base``) and is checked like
any actor file when loaded; everything else, the weights too, is the original's.
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

from omni_ddpg_agent.actor_file import check_record
from omni_ddpg_agent.policy import atomic_save, safe_load
from omni_ddpg_agent.residual import RESIDUALS


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split('\n')[0])
    ap.add_argument('actor', type=Path, help='a residual actor, .pt')
    ap.add_argument('out', type=Path, help='the copy, .pt')
    ap.add_argument('--residual', choices=[r for r in RESIDUALS if r != 'none'],
                    required=True)
    ap.add_argument('--ki', type=float, help='integral gain, 1/s^2 (default: unchanged)')
    ap.add_argument('--integral-zone', type=float, help='m (default: unchanged)')
    args = ap.parse_args(argv)
    record = safe_load(args.actor)
    check_record(args.actor, record)
    if record.get('residual', 'none') == 'none':
        print(f'{args.actor}: not a residual actor', file=sys.stderr)
        return 2
    base = dict(record['residual_base'])
    for key, value in (('ki', args.ki), ('integral_zone', args.integral_zone)):
        if value is not None:
            base[key] = value
    out = {**record, 'residual': args.residual, 'residual_base': base}
    check_record(args.out, out)  # the new combination is a valid one
    args.out.parent.mkdir(parents=True, exist_ok=True)
    atomic_save(out, args.out)
    print(f'wrote {args.out}: residual {args.residual}, base {base}')
    return 0


if __name__ == '__main__':
    sys.exit(main())
