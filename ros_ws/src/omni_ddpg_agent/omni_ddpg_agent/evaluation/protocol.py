"""The fixed evaluation protocol of the realistic robot (ROS-free; ``omni-eval --protocol``).

Written down before any recipe or gain was searched (docs/protocol.md), and the same for
every controller:

* **plants**: held-out draws of the analytic realistic plant around each parameter base
  (`PROTOCOL.draws` per base, seeds from `omni_sim.realistic.effects.PLANT_EVAL_SEED_MIN`),
  and, as a transfer test no recipe is tuned or trained on, `PROTOCOL.mujoco_draws` of the
  same draws on the MuJoCo plant;
* **references**: the evaluation suite's entries (`omni_ddpg_agent.evaluation.suite.SUITE`)
  and `PROTOCOL.unseen` random smooth references of reserved seeds
  (`UNSEEN_SEED_START` on, at or above the suite's `EVAL_SEED_MIN`, none of them the
  suite's);
* **noise**: every (plant, reference) pair with each of `PROTOCOL.noise_seeds` seeding
  the sensors (the MuJoCo pairs with the first);
* **figures**: the position RMSE on the ground truth after the settling time, per episode;
  per plant set its median and 90th percentile over every episode with percentile-
  bootstrap 95 % confidence intervals (`omni_ddpg_agent.evaluation.realistic.summary`).
  Two controllers tie when their difference is under `TIE_M` (1 mm) or inside either's
  interval.

Each (plant set, reference, noise seed) is one job: the controller on all the set's
plants at once (`evaluate_plants`). Its episodes are appended to ``episodes.jsonl`` as
it finishes, so an interrupted run goes on where it stopped; ``protocol.json``,
``protocol.md`` and ``protocol.png`` are written at the end. `QUICK` is the same protocol
cut down for the tests.
"""

from __future__ import annotations

import json
import time
from collections.abc import Callable
from dataclasses import asdict, dataclass, replace
from pathlib import Path
from typing import Any

import numpy as np

from omni_sim.realistic.effects import PLANT_EVAL_SEED_MIN

from ..actors.loading import commanded_drive
from ..actors.record import is_onnx
from ..control.controllers import CLASSICAL, is_controller_file
from .evaluate import make_controller
from .realistic import PlantSpec, evaluate_plants, format_ci, summary
from .suite import EVAL_SEED_MIN, SUITE, SuiteEntry, check_entry, random_entry

#: the first seed of the protocol's unseen references (the suite's are 900001-900003)
UNSEEN_SEED_START = EVAL_SEED_MIN + 100
#: a difference of medians below this (m) is a tie
TIE_M = 0.001
BASES = ('paper', 'plausible')


@dataclass(frozen=True)
class ProtocolSize:
    """How large the protocol is.

    :param draws: held-out realistic draws per base.
    :param unseen: unseen random references (seeds `UNSEEN_SEED_START` on).
    :param noise_seeds: the sensors' noise seeds of each (plant, reference) pair.
    :param mujoco_draws: draws per base on MuJoCo (0: none).
    :param suite: run the suite's entries (their names; None: all of them).
    :param episode_length: s, overrides every reference's length (None: each its own).
    """

    draws: int = 10
    unseen: int = 20
    noise_seeds: tuple[int, ...] = (PLANT_EVAL_SEED_MIN, PLANT_EVAL_SEED_MIN + 1)
    mujoco_draws: int = 3
    suite: tuple[str, ...] | None = None
    episode_length: float | None = None

    def references(self) -> list[SuiteEntry]:
        chosen = [e for e in SUITE if self.suite is None or e.name in self.suite]
        unseen = [random_entry(UNSEEN_SEED_START + i) for i in range(self.unseen)]
        if self.episode_length is not None:
            chosen = [replace(e, episode_length=self.episode_length, start='reference')
                      for e in chosen]
            unseen = [replace(e, episode_length=self.episode_length) for e in unseen]
        return chosen + unseen

    def plant_sets(self) -> dict[str, PlantSpec]:
        sets = {f'realistic {b}': PlantSpec('realistic', b, self.draws) for b in BASES}
        if self.mujoco_draws:
            sets.update({f'mujoco {b}': PlantSpec('mujoco', b, self.mujoco_draws)
                         for b in BASES})
        return sets

    def jobs(self) -> list[tuple[str, SuiteEntry, int]]:
        out = []
        for name in self.plant_sets():
            seeds = self.noise_seeds[:1] if name.startswith('mujoco') else self.noise_seeds
            out += [(name, ref, seed) for ref in self.references() for seed in seeds]
        return out

    def as_dict(self) -> dict[str, Any]:
        d = asdict(self)
        d['noise_seeds'] = list(self.noise_seeds)
        d['episodes'] = sum(self.plant_sets()[name].draws for name, _, _ in self.jobs())
        return d


#: the protocol (docs/protocol.md)
PROTOCOL = ProtocolSize()
#: the protocol cut down for the tests: two draws, the paper's circle and one unseen
#: reference of 10 s, one noise seed, no MuJoCo
QUICK = ProtocolSize(draws=2, unseen=1, noise_seeds=(PLANT_EVAL_SEED_MIN,), mujoco_draws=0,
                     suite=('circle',), episode_length=10.0)


def _key(plants: str, entry: str, seed: int) -> str:
    return f'{plants}|{entry}|{seed}'


def read_episodes(path: Path) -> list[dict[str, Any]]:
    """The episodes of ``episodes.jsonl``, one per (job, plant): a line cut short by a
    crash is left out, and a job run again replaces its earlier lines."""
    if not path.exists():
        return []
    rows: dict[tuple, dict[str, Any]] = {}
    for line in path.read_text().splitlines():
        try:
            row = json.loads(line)
            rows[(_key(row['plants'], row['entry'], row['noise_seed']), row['plant_seed'])] = row
        except (ValueError, KeyError, TypeError):
            continue
    return list(rows.values())


def _append(path: Path, lines: list[str]) -> None:
    """Append ``lines`` to ``path`` in one write, after a newline where a crash left the
    file's last line unfinished."""
    head = ''
    if path.exists() and path.stat().st_size:
        with path.open('rb') as f:
            f.seek(-1, 2)
            head = '' if f.read(1) == b'\n' else '\n'
    with path.open('a') as f:
        f.write(head + ''.join(line + '\n' for line in lines))
        f.flush()


def run_protocol(policy: str, out: Path, size: ProtocolSize = PROTOCOL, base_only: bool = False,
                 settle: float = 5.0, progress: Callable[[str], None] | None = None,
                 label: str | None = None) -> dict[str, Any]:
    """Run the protocol for ``policy`` (as ``omni-eval --policy`` takes it) into ``out``;
    the record (also written as ``protocol.json``, ``protocol.md``, ``protocol.png``)."""
    if not (policy in CLASSICAL or is_controller_file(policy) or is_onnx(policy)):
        import torch
        torch.set_num_threads(1)  # as omni-eval: the figures do not depend on the cores
    out.mkdir(parents=True, exist_ok=True)
    path = out / 'episodes.jsonl'
    jobs = size.jobs()
    sets = size.plant_sets()
    counts: dict[str, int] = {}
    for r in read_episodes(path):
        k = _key(r['plants'], r['entry'], r['noise_seed'])
        counts[k] = counts.get(k, 0) + 1
    # a job is done when every plant of its set has its line
    done = {k for k, n in counts.items() if n == sets[k.split('|')[0]].draws}
    skipped: dict[str, str] = {}
    start = time.perf_counter()
    for i, (plants, entry, seed) in enumerate(jobs, 1):
        if _key(plants, entry.name, seed) in done or entry.name in skipped:
            continue
        t0 = time.perf_counter()
        try:
            task = check_entry(entry, commanded_drive(policy))
        except ValueError as err:  # an infeasible reference: recorded, not run
            skipped[entry.name] = str(err)
            continue
        controller, drive, task = make_controller(policy, task, base_only)
        result = evaluate_plants(lambda c=controller: c, task, drive, sets[plants], settle,
                                 seed)
        _append(path, [json.dumps({'plants': plants, 'entry': entry.name, 'noise_seed': seed,
                                   **{k: v for k, v in m.items()
                                      if isinstance(v, (int, float, str))}})
                       for m in result['per_plant']])
        if progress:
            med = np.median([m['rmse_m'] for m in result['per_plant']])
            elapsed = time.perf_counter() - start
            progress(f'[{i}/{len(jobs)}] {plants} / {entry.name} / noise {seed}: median RMSE '
                     f'{100 * med:.2f} cm ({time.perf_counter() - t0:.1f} s; {elapsed:.0f} s '
                     'so far)')
    record = summarise(read_episodes(path), size)
    record.update(policy=policy, label=label or policy, base_only=base_only,
                  not_run=skipped, size=size.as_dict(), settle_s=settle)
    (out / 'protocol.json').write_text(json.dumps(record, indent=1) + '\n')
    (out / 'protocol.md').write_text(markdown({record['label']: record}))
    plot_protocol({record['label']: record}, out / 'protocol.png')
    return record


def summarise(rows: list[dict[str, Any]], size: ProtocolSize) -> dict[str, Any]:
    """Per plant set the summary of the RMSE (and of the estimator's error) over its
    episodes, and the per-episode RMSE (m) in the order of the jobs."""
    per_set: dict[str, Any] = {}
    for name in size.plant_sets():
        mine = [r for r in rows if r['plants'] == name]
        if not mine:
            continue
        per_set[name] = {
            'rmse_m_summary': summary([r['rmse_m'] for r in mine]),
            'estimate_rmse_m_summary': summary([r['estimate_rmse_m'] for r in mine]),
            'episodes': len(mine),
            'rmse_m': [r['rmse_m'] for r in mine],
        }
    return {'plant_sets': per_set}


def verdict(a: dict[str, float], b: dict[str, float], key: str = 'median') -> str:
    """``'better'``, ``'worse'`` or ``'tie'`` for summary ``a`` against ``b``: a tie when
    the difference is under `TIE_M` or inside either's confidence interval."""
    diff = a[key] - b[key]
    inside = (b[f'{key}_ci'][0] <= a[key] <= b[f'{key}_ci'][1]
              or a[f'{key}_ci'][0] <= b[key] <= a[f'{key}_ci'][1])
    if abs(diff) < TIE_M or inside:
        return 'tie'
    return 'better' if diff < 0 else 'worse'


def markdown(records: dict[str, dict[str, Any]]) -> str:
    """The table of the records (label: record): per plant set the RMSE's median and
    90th percentile in cm with their 95 % intervals."""
    names = []
    for r in records.values():
        names += [n for n in r['plant_sets'] if n not in names]
    lines = ['| controller | ' + ' | '.join(f'{n}: median / p90 [cm]' for n in names) + ' |',
             '|---|' + '---|' * len(names)]
    for label, r in records.items():
        cells = []
        for n in names:
            s = r['plant_sets'].get(n, {}).get('rmse_m_summary')
            cells.append('-' if not s else f"{format_ci(s, 'median')} / {format_ci(s, 'p90')}")
        lines.append(f'| {label} | ' + ' | '.join(cells) + ' |')
    return '\n'.join(lines) + '\n'


def plot_protocol(records: dict[str, dict[str, Any]], path: Path) -> None:
    """Per plant set, the distribution of the episodes' RMSE of each record (box plots,
    log scale)."""
    import matplotlib
    matplotlib.use('Agg')
    import matplotlib.pyplot as plt
    names = []
    for r in records.values():
        names += [n for n in r['plant_sets'] if n not in names]
    fig, axes = plt.subplots(1, len(names), figsize=(4.2 * len(names), 4.2), squeeze=False)
    for ax, name in zip(axes[0], names, strict=True):
        labels, data = [], []
        for label, r in records.items():
            values = r['plant_sets'].get(name, {}).get('rmse_m')
            if values:
                labels.append(label)
                data.append(100 * np.maximum(np.asarray(values), 1e-5))
        ax.boxplot(data, whis=(10, 90), showfliers=True)
        ax.set_xticks(range(1, len(labels) + 1), labels, rotation=30, ha='right', fontsize=8)
        ax.set_yscale('log')
        ax.set_title(name)
        ax.set_ylabel('RMSE on the ground truth [cm]')
        ax.grid(True, which='both', axis='y', alpha=0.3)
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)
