"""Check an `omni-eval --suite --robust` record against the general controller's bars.

The bars (nominal and perturbed plants of the evaluation suite, RMSE after settling):

* nominal: suite median RMSE <= 1.0 cm, and on every entry RMSE <= max(PID's, 0.5 cm);
* perturbed: on every entry, mean RMSE <= the better of PID's and computed torque's;
* the paper's tasks: circle RMSE <= 1 cm, point final error <= 1 cm;
* smoothness: suite median command total variation <= 1.5x PID's.

    python tools/suite_acceptance.py RECORD/suite.json [--pid P/suite.json] [--ct C/suite.json]
        [--unseen N]

prints one line per bar (PASS/FAIL, the figures and the entries that miss it) and a JSON
summary; exits 0 whether or not the bars are met (2 on a bad record). ``--unseen N`` also
evaluates the record's policy on N random references of the training distribution's kind
with seeds never trained on (`UNSEEN_SEED_START` up, in the suite's reserved range) and
checks that each lands within 1.5x of the suite's nominal median RMSE.
"""

from __future__ import annotations

import argparse
import json
import statistics
import sys
from pathlib import Path
from typing import Any

SUITE = Path(__file__).resolve().parents[1] / 'ros_ws' / 'src' / 'omni_ddpg_agent' / \
    'policies' / 'suite'
#: The first seed of the unseen references (the suite's own random entries are 900001-3).
UNSEEN_SEED_START = 900100


def _entries(path: Path) -> dict[str, dict[str, Any]]:
    record = json.loads(path.read_text())
    out = {e['name']: e for e in record['entries'] if e.get('status') == 'ok'}
    if not out:
        raise ValueError(f'{path}: no evaluated entries')
    return out


def check(learned: dict, pid: dict, ct: dict) -> list[dict[str, Any]]:
    """The bars, each ``{'bar', 'passed', 'value', 'bound', 'misses'}`` (lengths in m)."""
    names = [n for n in learned if n in pid]
    nom = {n: learned[n]['nominal'] for n in names}
    bars = []
    median = statistics.median(m['rmse_m'] for m in nom.values())
    bars.append({'bar': 'nominal median RMSE <= 1.0 cm', 'value': median, 'bound': 0.01,
                 'passed': median <= 0.01, 'misses': []})
    misses = [n for n in names
              if nom[n]['rmse_m'] > max(pid[n]['nominal']['rmse_m'], 0.005)]
    bars.append({'bar': 'nominal RMSE <= max(PID, 0.5 cm) on every entry',
                 'passed': not misses, 'misses': misses})
    if all(learned[n].get('perturbed') and pid[n].get('perturbed') for n in names):
        def best(n: str) -> float:
            ref = [pid[n]['perturbed']['mean']['rmse_m']]
            if n in ct and ct[n].get('perturbed'):
                ref.append(ct[n]['perturbed']['mean']['rmse_m'])
            return min(ref)
        misses = [n for n in names if learned[n]['perturbed']['mean']['rmse_m'] > best(n)]
        bars.append({'bar': 'perturbed mean RMSE <= better of PID and computed torque on '
                            'every entry', 'passed': not misses, 'misses': misses})
    if 'circle' in nom:
        v = nom['circle']['rmse_m']
        bars.append({'bar': 'paper circle RMSE <= 1 cm', 'value': v, 'bound': 0.01,
                     'passed': v <= 0.01, 'misses': []})
    if 'point' in nom:
        v = nom['point']['final_error_m']
        bars.append({'bar': 'paper point final error <= 1 cm', 'value': v, 'bound': 0.01,
                     'passed': v <= 0.01, 'misses': []})
    tv = statistics.median(m['command_tv_per_s'] for m in nom.values())
    tv_pid = statistics.median(pid[n]['nominal']['command_tv_per_s'] for n in names)
    bars.append({'bar': 'median command TV <= 1.5x PID', 'value': tv, 'bound': 1.5 * tv_pid,
                 'passed': tv <= 1.5 * tv_pid, 'misses': []})
    return bars


def unseen(policy: str, median: float, n: int, base_only: bool = False) -> dict[str, Any]:
    """``policy`` (with ``base_only``, its base controller alone) on ``n`` unseen random
    references: each RMSE, and how many are within 1.5x of ``median`` (the suite's nominal
    median RMSE, m)."""
    from omni_ddpg_agent import suite
    chosen = [suite.random_entry(UNSEEN_SEED_START + i) for i in range(n)]
    result = suite.run_suite(policy, chosen, base_only=base_only)
    rmse = {e['name']: e['nominal']['rmse_m'] for e in result['entries'] if e['status'] == 'ok'}
    within = [k for k, v in rmse.items() if v <= 1.5 * median]
    return {'bar': 'unseen random references within 1.5x of the suite median',
            'passed': len(within) == n, 'value': len(within), 'bound': n,
            'misses': sorted(set(rmse) - set(within)), 'rmse_m': rmse,
            'suite_median_m': median}


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split('\n')[0])
    ap.add_argument('record', type=Path)
    ap.add_argument('--pid', type=Path, default=SUITE / 'pid' / 'suite.json')
    ap.add_argument('--ct', type=Path, default=SUITE / 'computed-torque' / 'suite.json')
    ap.add_argument('--unseen', type=int, default=0, metavar='N',
                    help='also N unseen random references against 1.5x the suite median')
    args = ap.parse_args(argv)
    try:
        learned = _entries(args.record)
        bars = check(learned, _entries(args.pid), _entries(args.ct))
        if args.unseen > 0:
            record = json.loads(args.record.read_text())
            median = statistics.median(e['nominal']['rmse_m'] for e in learned.values())
            extra = unseen(record['policy'], median, args.unseen,
                           record.get('base_only', False))
    except (OSError, ValueError, KeyError) as err:
        print(f'suite_acceptance: error: {err}', file=sys.stderr)
        return 2
    if args.unseen > 0:
        worst = max(extra['rmse_m'].values())
        print(f"{'PASS' if extra['passed'] else 'FAIL'}  {extra['bar']}: {extra['value']}/"
              f"{extra['bound']} (worst {100 * worst:.3g} cm, bound "
              f"{150 * extra['suite_median_m']:.3g} cm)"
              + (f"; misses: {', '.join(extra['misses'])}" if extra['misses'] else ''))
        print(json.dumps({k: v for k, v in extra.items() if k != 'bar'}))
    for b in bars:
        fig = ''
        if 'value' in b:
            unit = ' cm' if 'TV' not in b['bar'] else ''
            k = 100.0 if unit else 1.0
            fig = f": {k * b['value']:.3g}{unit} (bound {k * b['bound']:.3g}{unit})"
        miss = f"; misses: {', '.join(b['misses'])}" if b['misses'] else ''
        print(f"{'PASS' if b['passed'] else 'FAIL'}  {b['bar']}{fig}{miss}")
    print(json.dumps({'passed': sum(b['passed'] for b in bars), 'bars': len(bars)}))
    return 0


if __name__ == '__main__':
    sys.exit(main())
