"""omni-sweep: seeds and hyperparameter searches of omni-train runs, on Ray Tune.

    omni-sweep sweep.yaml [--out sweeps/NAME] [--address HOST:PORT] [--cpus N]

The sweep file's format is `omni_ddpg_agent.sweep.spec`'s; each trial is an ordinary
omni-train run in ``OUT/runs/<trial id>/`` (`omni_ddpg_agent.sweep.trials`). Without
``--address`` a local Ray is started on this machine (loopback only; ``--cpus``, default
all; one CPU and one torch thread per trial); with it, the trials run on that existing Ray
cluster (``OUT`` must then be on a filesystem that every node sees). Killed and run again
with the same command, the sweep continues.

Writes into ``OUT``: ``results.md`` and ``results.csv`` (per trial: status, the varied
settings, seed, best metric, steps, training time), ``curves.png``, ``best/`` (the best
trial's actor, settings and summary), ``sweep.json`` and ``tune/`` (Tune's experiment).
Exit status: 0 when a trial gave a best actor, 1 when none did, 2 for a sweep file that
cannot be run or a folder that holds another sweep.
"""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path

from omni_msgs_util.cli_help import HelpFormatter

from ..sweep.results import metric_name
from ..sweep.spec import SweepError, load_sweep
from . import out_folder, pipe_safe


def build_parser() -> argparse.ArgumentParser:
    ap = argparse.ArgumentParser(prog='omni-sweep', description=__doc__.split('\n')[0],
                                 formatter_class=HelpFormatter,
                                 epilog='\n'.join(__doc__.split('\n')[2:]))
    ap.add_argument('sweep', type=Path, help='the sweep file (YAML)')
    ap.add_argument('--out', default=None, metavar='DIR',
                    help='sweep folder (default: sweeps/<name>); rerun with the same to continue')
    ap.add_argument('--address', default=None,
                    help="an existing Ray cluster's address (HOST:PORT or 'auto'); default: a "
                         'local Ray on this machine')
    ap.add_argument('--cpus', type=int, default=None,
                    help='CPUs of the local Ray (default: all of this machine)')
    return ap


@pipe_safe
def main(argv: list[str] | None = None) -> int:
    ap = build_parser()
    args = ap.parse_args(argv)
    if args.cpus is not None and args.cpus < 1:
        ap.error('--cpus must be positive')
    from ..sweep.trials import run_sweep  # the trainer, torch and ray: once the arguments parsed
    try:
        sweep = load_sweep(args.sweep)
        out = Path(out_folder('--out', args.out) or Path('sweeps') / sweep['name'])
        result = run_sweep(sweep, out, args.address, args.cpus)
    except (SweepError, ValueError) as err:
        print(f'omni-sweep: error: {err}', file=sys.stderr)
        return 2
    rows, best = result['rows'], result['best']
    print((out / 'results.md').read_text())
    print(json.dumps({'trials': len(rows),
                      'done': sum(r['status'] == 'done' for r in rows),
                      'stopped': sum(r['status'] == 'stopped' for r in rows),
                      'failed': sum(r['status'] == 'failed' for r in rows),
                      'best': best and {'trial': best['trial'],
                                        metric_name(sweep): best['metric']},
                      'out': str(out)}))
    return 0 if best else 1


if __name__ == '__main__':
    sys.exit(main())
