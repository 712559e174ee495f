"""A training run's logs (ROS-free): scalars as CSV and TensorBoard events, the progress
bar, the evaluation record and the learning-curve plot.

In the run folder: ``scalars.csv`` (``step, wall_time_s, tag, value``; appended to on
resume), ``tb/`` (TensorBoard events of the same scalars), ``eval.jsonl`` (one JSON row
per evaluation) and ``learning_curve.png`` (drawn from the two at the end).
"""

from __future__ import annotations

import csv
import json
import os
import platform
import sys
from pathlib import Path
from typing import Any

SCALARS = 'scalars.csv'
"""file name of the scalars in the run folder."""
EVALS = 'eval.jsonl'
"""file name of the evaluation rows in the run folder."""
CURVE = 'learning_curve.png'
"""file name of the learning-curve plot."""


def cpu_identity(cpuinfo: str | None = None) -> dict[str, object] | None:
    """Which processor this is, from ``/proc/cpuinfo`` (None where there is none): its
    name, vendor, family and model numbers and the widest vector instructions it offers.
    Hosts of one machine kind can differ in all of these (an "AMD EPYC" of family 25 or
    26), and a training step or an update can gain more from a newer core than the matrix
    products' peak does, so a wall time or a rate is compared with one measured on the same
    identity."""
    if cpuinfo is None:
        try:
            cpuinfo = Path('/proc/cpuinfo').read_text()
        except OSError:
            return None
    fields: dict[str, str] = {}
    for line in cpuinfo.splitlines():
        if not line.strip():
            break  # the first processor's block
        key, _, value = line.partition(':')
        fields.setdefault(key.strip(), value.strip())
    if not fields:
        return None
    flags = set(fields.get('flags', '').split())
    widest = next((f for f in ('avx512f', 'avx2', 'avx', 'sse2') if f in flags), None)
    return {'model_name': fields.get('model name'), 'vendor': fields.get('vendor_id'),
            'family': fields.get('cpu family'), 'model': fields.get('model'),
            'widest_vector': widest}


def host() -> dict[str, Any]:
    """The machine a run's wall times were measured on: its CPU count, processor
    (`cpu_identity`) and platform."""
    return {'cpus': os.cpu_count(), 'cpu': cpu_identity(), 'platform': platform.platform()}


class RunLog:
    """The open logs of one training session: ``scalars.csv`` and the TensorBoard writer
    (the same scalars), and a progress bar.

    :param out: the run folder. :param progress: show a progress bar (on stderr).
    :param total: the bar's end, environment steps. :param initial: the bar's start.
    """

    def __init__(self, out: Path, progress: bool = False, total: int = 0,
                 initial: int = 0) -> None:
        from torch.utils.tensorboard import SummaryWriter
        self._writer = SummaryWriter(str(out / 'tb'))
        csv_new = not (out / SCALARS).exists()
        self._file = open(out / SCALARS, 'a', newline='')
        self._csv = csv.writer(self._file)
        if csv_new:
            self._csv.writerow(['step', 'wall_time_s', 'tag', 'value'])
        self._bar = None
        if progress:
            from tqdm import tqdm
            self._bar = tqdm(total=total, initial=initial, unit='step', dynamic_ncols=True,
                             file=sys.stderr, mininterval=1.0)

    @property
    def closed(self) -> bool:
        return self._file.closed

    def scalar(self, step: int, wall_time: float, tag: str, value: float) -> None:
        """One scalar (``tag`` like ``losses/qf_loss``) at environment step ``step`` and
        ``wall_time`` s of training."""
        self._writer.add_scalar(tag, value, step)
        self._csv.writerow([step, f'{wall_time:.3f}', tag, f'{value:.6g}'])

    def advance(self, steps: int) -> None:
        """Move the progress bar on by ``steps`` environment steps."""
        if self._bar is not None:
            self._bar.update(steps)

    def status(self, text: str) -> None:
        """The text beside the progress bar."""
        if self._bar is not None:
            self._bar.set_postfix_str(text)

    def flush(self) -> None:
        self._file.flush()
        self._writer.flush()

    def close(self) -> None:
        if self._bar is not None:
            self._bar.close()
        self._writer.close()
        self._file.close()


def append_eval(out: Path, row: dict[str, Any]) -> None:
    """Append one evaluation row to the run's ``eval.jsonl``."""
    with open(out / EVALS, 'a') as f:
        f.write(json.dumps(row) + '\n')


def read_evals(out: Path) -> list[dict[str, Any]]:
    """The run folder's evaluation rows (``eval.jsonl``; none before its first)."""
    path = out / EVALS
    if not path.exists():
        return []
    return [json.loads(line) for line in path.read_text().splitlines() if line.strip()]


def plot_learning_curve(out: Path) -> None:
    """``learning_curve.png``: training and evaluation returns, and the evaluation RMSE,
    against environment steps."""
    import matplotlib
    matplotlib.use('Agg')
    import matplotlib.pyplot as plt
    rows = [json.loads(line) for line in (out / EVALS).read_text().splitlines() if line]
    returns = []
    with open(out / SCALARS) as f:
        for r in csv.DictReader(f):
            if r['tag'] == 'charts/episodic_return':
                returns.append((int(r['step']), float(r['value'])))
    fig, (a1, a2) = plt.subplots(2, 1, figsize=(8, 6), sharex=True)
    if returns:
        st, rv = zip(*returns)
        a1.plot(st, rv, '.', ms=2, alpha=0.4, label='training episodes')
    a1.plot([r['step'] for r in rows], [r['episode_return'] for r in rows], '-o', ms=3,
            label='evaluation')
    a1.set_ylabel('episode return')
    a1.legend()
    a2.semilogy([r['step'] for r in rows], [100 * r['rmse_m'] for r in rows], '-o', ms=3)
    a2.axhline(2.0, color='k', ls='--', lw=0.8, label='2 cm')
    a2.set_ylabel('evaluation RMSE [cm]')
    a2.set_xlabel('environment steps')
    a2.legend()
    # fixed margins for the fixed size: tight_layout measured every label again, 0.1 s of
    # each run's 0.3 s figure
    fig.subplots_adjust(left=0.12, right=0.98, top=0.98, bottom=0.09, hspace=0.06)
    fig.savefig(out / CURVE, dpi=110)
    plt.close(fig)
