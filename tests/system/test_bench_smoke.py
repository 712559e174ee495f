"""Every benchmark runs in its quick form, so none of them rots (timings are not judged
here: `make bench` measures them). `make test` runs the cheapest (sim_throughput and
memory) and test_the_flop_count_sees_the_whole_update; `make test-slow` runs every one, the
longest in their whole quick form too, and sweep_overhead (two Ray sessions, about 30 s
whatever the trials' length)."""

from __future__ import annotations

import json
import os
import subprocess
import sys
from pathlib import Path

import pytest

BENCH = Path(__file__).resolve().parents[2] / 'bench'


def _case(name: str, keys: tuple[str, ...], *shorter: str, slow: bool = False):
    """One benchmark run: ``--quick`` and ``shorter`` (extra arguments), its JSON's keys."""
    return pytest.param(name, keys, list(shorter), id=name + ('-short' if shorter else ''),
                        marks=[pytest.mark.slow] if slow else [])


def _libraries_own(name: str) -> bool:
    """What the libraries themselves keep in the temp dir: onnxruntime (1.30) a ``.ses``
    record and an empty ``mat-debug-<pid>.log`` per process, torch its compile cache
    ``torchinductor_<user>`` (one per user, reused by the next run)."""
    return name == '.ses' or (name.startswith('mat-debug-') and name.endswith('.log')) \
        or name.startswith('torchinductor_')


@pytest.mark.parametrize('name, keys, shorter', [
    _case('sim_throughput', ('figures', 'targets')),
    _case('ros_loop', ('figures', 'target'), slow=True),
    _case('fixed_rate', ('jitter_ms', 'missed_ticks'), slow=True),
    _case('recorder_rate', ('runs', 'max_lossless_rate_hz'), slow=True),  # 16 s
    _case('update_throughput', ('figures', 'target'), slow=True),
    _case('update_flops', ('figures', 'peak_gflop_per_s'), slow=True),
    _case('denormals', ('figures', 'ratio_on_to_off'), slow=True),
    _case('memory', ('ratio_to_raw', 'target')),
    _case('inference_latency', ('actor', 'onnx_actor', 'pid_baseline', 'forward'),
          slow=True),  # 13 s
    _case('time_to_track', ('figures', 'target'), '--budget', '1', '--jobs', '3', slow=True),
    _case('time_to_track', ('figures', 'target'), slow=True),
    _case('time_to_track', ('figures', 'target'), '--task', 'random', '--budget', '1', '--jobs',
          '3', slow=True),
    _case('defaults_sweep', ('figures', 'variants'), slow=True),
    _case('seed_group', ('wall_s', 'same_actors_as_alone'), '--steps', '6000',
          slow=True),  # four trainings of three seeds: 80 s
    _case('sweep_overhead', ('figures', 'trials'), slow=True),  # Ray's start: 30 s
    _case('soak', ('missed_ticks', 'bag_complete'), '--minutes', '0.1', slow=True),
    _case('soak', ('missed_ticks', 'bag_complete'), slow=True),
])
def test_benchmark_quick_run_writes_its_json(name, keys, shorter, tmp_path):
    # a temp dir of its own, which it must leave empty (a bag of the soak is 150 MB; SB3's
    # default logger makes a folder there for every run); not for Ray (sweep_overhead),
    # whose socket paths under it would pass the 107-character limit of a Unix socket
    env = None if name == 'sweep_overhead' else dict(os.environ, TMPDIR=str(tmp_path))
    proc = subprocess.run([sys.executable, str(BENCH / f'{name}.py'), '--quick', *shorter],
                          capture_output=True, text=True, timeout=600, env=env)
    assert proc.returncode == 0, proc.stderr[-2000:]
    assert sorted(p.name for p in tmp_path.iterdir() if not _libraries_own(p.name)) == []
    stem = name + ('.random' if 'random' in shorter else '')  # time_to_track --task random
    result = json.loads((BENCH / 'results' / f'{stem}.quick.json').read_text())
    assert result['benchmark'] == stem and result['quick'] is True
    for key in keys:
        assert key in result


def test_the_flop_count_sees_the_whole_update():
    """update_flops counts FLOPs on the real update with torch's FlopCounterMode; the count
    must match the one from the layer shapes (a counter that missed the hand-written
    backward products would see about a third)."""
    sys.path.insert(0, str(BENCH))
    try:
        import update_flops
    finally:
        sys.path.remove(str(BENCH))
    for algo in ('ddpg', 'td3'):
        counted = update_flops.counted_flops(algo, (128, 128), updates=2)
        assert counted == pytest.approx(update_flops.analytic_flops(algo, (128, 128)),
                                        rel=0.02)
