"""From a bag of a robot to a fine-tuned policy: the chain of docs/sysid.md, measured.

    python -m studies.fine_tune_chain --start runs/policies/NAME-s0/actor.pt [--seed 900005]

The "robot" is held-out draw ``--seed`` of the realistic plant (``--base``, default
plausible); the chain sees it only through its sensors, as a user sees a robot:

1. ``omni-sysid record``: the excitation on the robot, recorded in the voltage drive;
2. ``omni-sysid BAG``: the model fitted to the bag (``fit/plant.yaml``);
3. ``omni-train --init-actor START --plant-file fit/plant.yaml``: the start actor (one
   seed's, trained on the plant family) fine-tuned on the fitted model, with the actor's
   own settings and the fine-tuning settings below; its best actor is chosen on the fitted
   model, never on the robot;
4. ``omni-eval --suite`` on the robot itself for the start actor, the fine-tuned actor and
   the start actor's base alone (``--base-only``).

The fine-tuning settings are fixed here and were not chosen by looking at the robot's
figures. Writes ``studies/results/fine_tune_chain/chain.json`` (each command, the fit's
headline numbers, each controller's per-entry RMSE and median with its interval) and
``chain.md``; the bag, fit and runs go to ``--work`` (default ``runs/fine_tune_chain``).
"""

from __future__ import annotations

import argparse
import json
import subprocess
import sys
import time
from pathlib import Path
from typing import Any

from studies.study_output import progress, write_study

OUT = Path('studies/results/fine_tune_chain')
FINE_TUNE = ['--actor-warmup', '2000', '--actor-lr', '1e-4', '--steps', '30000',
             '--eval-every', '10000', '--checkpoint-every', '10000', '--seed', '0']


def _bin(name: str) -> str:
    return str(Path(sys.executable).parent / name)


def _run(cmd: list[str], log: Path) -> float:
    """Run ``cmd`` with its output to ``log``; its wall time (s). A failure stops the study
    with the log's tail."""
    progress('$ ' + ' '.join(cmd))
    start = time.perf_counter()
    with log.open('w') as f:
        rc = subprocess.run(cmd, stdout=f, stderr=subprocess.STDOUT, check=False).returncode
    if rc != 0:
        tail = log.read_text()[-2000:]
        raise SystemExit(f'{cmd[0]} failed (exit {rc}); {log}:\n{tail}')
    return time.perf_counter() - start


def _suite(policy: str, extra: list[str], base: str, seed: int, path: Path) -> dict[str, Any]:
    cmd = [_bin('omni-eval'), '--policy', policy, *extra, '--suite', '--plant', 'realistic',
           '--plant-base', base, '--plant-draws', '1', '--plant-seed-start', str(seed), '--json']
    progress('$ ' + ' '.join(cmd))
    out = subprocess.run(cmd, capture_output=True, text=True, check=False)
    if out.returncode != 0:
        raise SystemExit(f'omni-eval failed: {out.stderr[-2000:]}')
    path.write_text(out.stdout)
    rec = json.loads(out.stdout)
    summary = rec['realistic']['rmse_m_summary']
    return {'command': ' '.join(cmd[1:]), 'median_m': summary['median'],
            'median_ci_m': summary['median_ci'], 'p90_m': summary['p90'],
            'per_entry_m': {e['name']: e['realistic']['per_plant'][0]['rmse_m']
                            for e in rec['entries']}}


def markdown(r: dict[str, Any], command: str) -> str:
    lines = [f'# From a bag to a fine-tuned policy: {r["base"]} draw {r["seed"]}', '',
             f'    {command}', '', f'Start actor: `{r["start"]}`. The fit: {r["fit"]}.', '',
             '| controller | suite median RMSE, cm [95 % CI] | p90, cm |', '|---|---|---|']
    for name, e in r['controllers'].items():
        lo, hi = e['median_ci_m']
        lines.append(f'| {name} | {100 * e["median_m"]:.3f} [{100 * lo:.3f}, {100 * hi:.3f}] '
                     f'| {100 * e["p90_m"]:.3f} |')
    lines += ['', f'Wall time of each step (s): {r["wall_s"]}', '']
    return '\n'.join(lines)


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split('\n')[0])
    ap.add_argument('--start', type=Path, required=True,
                    help="one seed's actor to fine-tune (runs/policies/NAME-sSEED/actor.pt)")
    ap.add_argument('--seed', type=int, default=900005, help='the robot: a held-out draw')
    ap.add_argument('--base', choices=('paper', 'plausible'), default='plausible')
    ap.add_argument('--work', type=Path, default=Path('runs/fine_tune_chain'))
    ap.add_argument('--out', type=Path, default=OUT)
    args = ap.parse_args(argv)
    if not args.start.exists():
        raise SystemExit(f'{args.start}: no such actor; train one first (bash '
                         'ros_ws/src/omni_ddpg_agent/policies/reproduce.sh NAME writes '
                         'runs/policies/NAME-s0/actor.pt)')
    w = args.work
    w.mkdir(parents=True, exist_ok=True)
    bag, fit, tuned = w / 'bag.mcap', w / 'fit', w / 'tuned'
    wall = {}
    wall['record'] = _run([_bin('omni-sysid'), 'record', '--plant', 'realistic',
                           '--plant-seed', str(args.seed), '--plant-base', args.base,
                           '--drive-mode', 'voltage', '--out', str(bag)], w / 'record.log')
    wall['fit'] = _run([_bin('omni-sysid'), str(bag), '--base', args.base, '--out', str(fit)],
                       w / 'fit.log')
    wall['fine_tune'] = _run([_bin('omni-train'), '--init-actor', str(args.start),
                              '--plant-file', str(fit / 'plant.yaml'), *FINE_TUNE,
                              '--out', str(tuned), '--no-progress'], w / 'train.log')
    fitted = json.loads((fit / 'sysid.json').read_text())
    evals = [json.loads(line) for line in (tuned / 'eval.jsonl').read_text().splitlines()]
    controllers = {
        'base alone (--base-only)': _suite(str(args.start), ['--base-only'], args.base,
                                           args.seed, w / 'eval-base.json'),
        'start actor': _suite(str(args.start), [], args.base, args.seed,
                              w / 'eval-start.json'),
        'fine-tuned actor': _suite(str(tuned / 'actor.pt'), [], args.base, args.seed,
                                   w / 'eval-tuned.json'),
    }
    result = {'start': str(args.start), 'base': args.base, 'seed': args.seed,
              'fine_tune_settings': ' '.join(FINE_TUNE),
              'fit': f'latency {fitted.get("latency_periods")} periods, '
                     f'{len(fitted.get("warnings", []))} warnings',
              'fine_tune_evals_on_fitted_model': [
                  {'step': e['step'], 'rmse_m': e['rmse_m']} for e in evals],
              'controllers': controllers, 'wall_s': {k: round(v, 1) for k, v in wall.items()}}
    for name, e in controllers.items():
        progress(f'{name}: median {100 * e["median_m"]:.3f} cm')
    write_study(args.out, 'chain', 'fine_tune_chain', argv, result, markdown)
    return 0


if __name__ == '__main__':
    sys.exit(main())
