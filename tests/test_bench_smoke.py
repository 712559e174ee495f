"""Every benchmark runs in its quick form, so none of them rots (timings are not judged
here: `make bench` measures them)."""

from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path

import pytest

BENCH = Path(__file__).resolve().parents[1] / 'bench'


@pytest.mark.parametrize('name, keys', [
    ('sim_throughput', ('figures', 'targets')),
    ('ros_loop', ('figures', 'target')),
    ('fixed_rate', ('jitter_ms', 'missed_ticks')),
    ('recorder_rate', ('runs', 'max_lossless_rate_hz')),
    ('update_throughput', ('figures', 'target')),
    ('denormals', ('figures', 'ratio_on_to_off')),
    ('memory', ('ratio_to_raw', 'target')),
    ('inference_latency', ('actor', 'pid_baseline')),
    ('time_to_track', ('figures', 'target')),
    ('defaults_sweep', ('figures', 'variants')),
    ('soak', ('missed_ticks', 'bag_complete')),
])
def test_benchmark_quick_run_writes_its_json(name, keys):
    proc = subprocess.run([sys.executable, str(BENCH / f'{name}.py'), '--quick'],
                          capture_output=True, text=True, timeout=300)
    assert proc.returncode == 0, proc.stderr[-2000:]
    result = json.loads((BENCH / 'results' / f'{name}.quick.json').read_text())
    assert result['benchmark'] == name and result['quick'] is True
    for key in keys:
        assert key in result
