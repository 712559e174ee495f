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
from dataclasses import replace
from pathlib import Path

from omni_ddpg_agent.actor_file import check_record
from omni_ddpg_agent.policy import atomic_save, safe_load


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split('\n')[0])
    ap.add_argument('actor', type=Path, help='a residual actor, .pt')
    ap.add_argument('out', type=Path, help='the copy, .pt')
    ap.add_argument('--residual', choices=('pid', 'pd'), required=True,
                    help="the new base ('pd': the integral gains are 0)")
    ap.add_argument('--kp', type=float, help='position gain, 1/s (default: unchanged)')
    ap.add_argument('--kp-phi', type=float, help='heading gain, 1/s (default: unchanged)')
    ap.add_argument('--ki', type=float, help="integral gain of 'pid', 1/s^2 (default: "
                    'unchanged)')
    ap.add_argument('--ki-body', type=float, help="robot-frame integral gain of 'pid', "
                    '1/s^2 (default: unchanged)')
    ap.add_argument('--integral-zone', type=float, help='m (default: unchanged)')
    ap.add_argument('--standstill-after', type=float, help='s the reference stands still '
                    'before the standstill gains apply, 0: never (default: unchanged)')
    ap.add_argument('--standstill-gain', type=float, help="the feedback gains' factor at "
                    'standstill (default: unchanged)')
    args = ap.parse_args(argv)
    try:
        record = safe_load(args.actor)
        residual = check_record(args.actor, record)
        if residual.kind == 'none':
            raise ValueError(f'{args.actor}: not a residual actor')
        base = dict(residual.base)
        for key, value in (('kp', args.kp), ('kp_phi', args.kp_phi), ('ki', args.ki),
                           ('ki_body', args.ki_body),
                           ('integral_zone', args.integral_zone),
                           ('standstill_after', args.standstill_after),
                           ('standstill_gain', args.standstill_gain)):
            if value is not None:
                base[key] = value
        if args.residual == 'pd':
            base['ki'] = base['ki_body'] = 0.0
        # Residual checks the new combination; its meta() is what an actor file records
        out = {**record, **replace(residual, kind=args.residual, base=base).meta()}
    except (OSError, ValueError) as e:  # PolicyFileError is a ValueError
        print(f'swap_residual_base: {e}', file=sys.stderr)
        return 2
    args.out.parent.mkdir(parents=True, exist_ok=True)
    atomic_save(out, args.out)
    print(f'wrote {args.out}: residual {args.residual}, base {base}')
    return 0


if __name__ == '__main__':
    sys.exit(main())
