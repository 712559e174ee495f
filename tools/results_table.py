"""Evaluate the classical controllers and rebuild the README's results table.

Reads the shipped policies' ``*.eval.json`` (written by policies/reproduce.sh), runs
``omni-eval --robust`` for the PID and computed-torque controllers (their JSON goes to
policies/classical/), and writes the table between the README's results markers. Every
figure is made under ``MKL_CBWR=COMPATIBLE`` (MKL's kernels for every x86-64 CPU; see
omni_ddpg_agent/evaluate.py), so the table is the same on any CPU; a policy record made
otherwise is refused (``reproduce.sh --eval-only NAME`` re-evaluates it).

    python tools/results_table.py
"""

from __future__ import annotations

import json
import os
import re
import subprocess
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
POLICIES = ROOT / 'ros_ws' / 'src' / 'omni_ddpg_agent' / 'policies'
README = ROOT / 'README.md'
BEGIN, END = '<!-- results:begin -->', '<!-- results:end -->'
LEARNED = [  # (row label, {task: policy file suffix})
    ('DDPG, default preset', {'circle': 'ddpg_batch128', 'point': 'ddpg'}),
    ('DDPG, default preset, batch 256 (shipped)', {'circle': 'ddpg'}),
    ('DDPG, paper preset', {'circle': 'ddpg_paper', 'point': 'ddpg_paper'}),
    ('TD3, default preset', {'circle': 'td3', 'point': 'td3'})]
CLASSICAL = [('PID (world frame, feedforward)', 'pid'),
             ('computed torque (nominal model)', 'computed-torque')]
MKL_CBWR = 'COMPATIBLE'


def classical(policy: str, task: str) -> dict:
    out = POLICIES / 'classical' / f'{policy}_{task}.eval.json'
    out.parent.mkdir(exist_ok=True)
    subprocess.run([sys.executable, '-m', 'omni_ddpg_agent.evaluate', '--policy', policy,
                    '--task', task, '--robust', '--json', '--out', str(out),
                    '--png', str(out.with_suffix('').with_suffix('.png'))],
                   check=True, stdout=subprocess.DEVNULL,
                   env={**os.environ, 'MKL_CBWR': MKL_CBWR})
    return json.loads(out.read_text())


def learned(path: Path) -> dict:
    record = json.loads(path.read_text())
    if record.get('mkl_cbwr') != MKL_CBWR:
        sys.exit(f'{path.name}: evaluated with MKL_CBWR={record.get("mkl_cbwr")}, not '
                 f'{MKL_CBWR}; run policies/reproduce.sh --eval-only {path.name[:-10]}')
    return record


def row(name: str, task: str, r: dict, source: str) -> str:
    n, p = r['nominal'], r['perturbed']
    return (f"| {name} | {task} | {100 * n['rmse_m']:.2f} | {100 * n['final_error_m']:.2f} | "
            f"{n['heading_rmse_rad'] * 57.2958:.2f} | {100 * p['mean']['rmse_m']:.2f} | "
            f"{100 * p['worst']['rmse_m']:.2f} | {100 * p['mean']['final_error_m']:.2f} | "
            f'{source} |')


def main() -> None:
    rows = ['| controller | task | RMSE [cm] | final [cm] | heading RMSE [deg] | '
            'perturbed RMSE, mean [cm] | perturbed RMSE, worst [cm] | perturbed final, mean '
            '[cm] | file |', '|---|---|---|---|---|---|---|---|---|']
    for task in ('circle', 'point'):
        for name, suffixes in LEARNED:
            f = POLICIES / f'{task}_{suffixes.get(task, "-")}.eval.json'
            if task in suffixes and f.exists():
                rows.append(row(name, task, learned(f), f'`policies/{f.name}`'))
        for name, policy in CLASSICAL:
            rows.append(row(name, task, classical(policy, task),
                            f'`policies/classical/{policy}_{task}.eval.json`'))
    table = '\n'.join(rows)
    text = README.read_text()
    README.write_text(re.sub(re.escape(BEGIN) + '.*?' + re.escape(END),
                             lambda _: f'{BEGIN}\n{table}\n{END}', text, flags=re.S))
    print(table)


if __name__ == '__main__':
    main()
