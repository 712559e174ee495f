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
    ('TD3, default preset', {'circle': 'td3', 'point': 'td3'}),
    ('DDPG, default preset, voltage drive', {'circle': 'ddpg_voltage', 'point': 'ddpg_voltage'}),
    ('DDPG, paper preset, voltage drive', {'circle': 'ddpg_voltage_paper',
                                           'point': 'ddpg_voltage_paper'}),
    ("DDPG, default preset, voltage drive, the paper's observation",
     {'circle': 'ddpg_voltage_paper_obs', 'point': 'ddpg_voltage_paper_obs'}),
    ("DDPG, default preset, voltage drive, the paper's R2 (circle) and R1 (point)",
     {'circle': 'ddpg_voltage_paper_reward', 'point': 'ddpg_voltage_paper_reward'}),
    ("DDPG, default preset, voltage drive, the paper's observation and R2/R1",
     {'circle': 'ddpg_voltage_paper_obs_reward', 'point': 'ddpg_voltage_paper_obs_reward'}),
    ("DDPG, the paper's whole setting (voltage, its observation, R2/R1, paper preset)",
     {'circle': 'ddpg_voltage_paper_full', 'point': 'ddpg_voltage_paper_full'})]
SETTINGS_BEGIN, SETTINGS_END = '<!-- settings:begin -->', '<!-- settings:end -->'
#: the paper's setting vs ours: (policy file suffix of both tasks, or circle's and point's)
SETTINGS = [('ddpg', 'ddpg'), ('ddpg_paper', 'ddpg_paper'), ('ddpg_voltage', 'ddpg_voltage'),
            ('ddpg_voltage_paper', 'ddpg_voltage_paper'),
            ('ddpg_voltage_paper_obs', 'ddpg_voltage_paper_obs'),
            ('ddpg_voltage_paper_reward', 'ddpg_voltage_paper_reward'),
            ('ddpg_voltage_paper_obs_reward', 'ddpg_voltage_paper_obs_reward'),
            ('ddpg_voltage_paper_full', 'ddpg_voltage_paper_full')]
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


def settings_rows() -> list[str]:
    """The table of what each training choice (drive, observation, reward, preset) gives:
    the circle RMSE and the point final error of the shipped actors (their eval.json) and
    their training times (train.json: to the first evaluation <= 2 cm, and the whole run;
    for the point task the whole run)."""
    rows = ['| drive | observation | reward | preset | circle RMSE [cm] | circle training: '
            'to 2 cm / whole run [s] | point final error [cm] | point training [s] | '
            'files |', '|---|---|---|---|---|---|---|---|---|']
    for circle, point in SETTINGS:
        c, p = POLICIES / f'circle_{circle}', POLICIES / f'point_{point}'
        if not all(f.with_suffix(x).exists() for f in (c, p) for x in ('.train.json',
                                                                        '.eval.json')):
            continue
        ct, pt = (json.loads(f.with_suffix('.train.json').read_text()) for f in (c, p))
        ce, pe = (learned(f.with_suffix('.eval.json')) for f in (c, p))
        s = ct['settings']
        reward = s['reward'] if s['reward'] == pt['settings']['reward'] else \
            f"{s['reward']} (circle), {pt['settings']['reward']} (point)"
        hit = ct['summary']['first_eval_below_m']['0.02']
        to2 = '-' if hit is None else f"{hit['wall_time_s']:.0f}"
        rows.append(
            f"| {s.get('drive', 'velocity')} | {s['observation']} | {reward} | "
            f"{s['preset']} | {100 * ce['nominal']['rmse_m']:.2f} | "
            f"{to2} / "
            f"{ct['summary']['wall_time_s']:.0f} | {100 * pe['nominal']['final_error_m']:.2f} | "
            f"{pt['summary']['wall_time_s']:.0f} | `policies/circle_{circle}.*`, "
            f'`policies/point_{point}.*` |')
    return rows


def replace(text: str, begin: str, end: str, table: str) -> str:
    return re.sub(re.escape(begin) + '.*?' + re.escape(end), lambda _: f'{begin}\n{table}\n{end}',
                  text, flags=re.S)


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
    settings = '\n'.join(settings_rows())
    text = replace(README.read_text(), BEGIN, END, table)
    README.write_text(replace(text, SETTINGS_BEGIN, SETTINGS_END, settings))
    print(table)
    print(settings)


if __name__ == '__main__':
    main()
