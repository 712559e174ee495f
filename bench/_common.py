"""Shared pieces of the benchmarks: machine facts, statistics, JSON results."""

from __future__ import annotations

import json
import os
import platform
import statistics
import sys
import time
from importlib import metadata
from pathlib import Path

from omni_ddpg_agent.training.run_log import cpu_identity

RESULTS = Path(__file__).resolve().parent / 'results'

os.environ.setdefault('ROS_AUTOMATIC_DISCOVERY_RANGE', 'LOCALHOST')


def versions(*dists: str) -> dict[str, str]:
    out = {'python': platform.python_version()}
    for d in dists:
        try:
            out[d] = metadata.version(d)
        except metadata.PackageNotFoundError:
            out[d] = 'not installed'
    return out


def machine() -> dict[str, object]:
    return {'platform': platform.platform(), 'processor': platform.processor() or
            platform.machine(), 'cpus': os.cpu_count(), 'cpu': cpu_identity(),
            'load_avg_1m': os.getloadavg()[0] if hasattr(os, 'getloadavg') else None}


def mm_rate(m: int, k: int, n: int, seconds: float) -> float:
    """Best FLOP/s of ``torch.mm`` of (m, k) by (k, n) FP32 over repeats for ``seconds``
    (the calling thread's torch settings: one thread in the benchmarks)."""
    import torch
    gen = torch.Generator().manual_seed(0)  # not the global stream a run seeded
    a, b = torch.randn(m, k, generator=gen), torch.randn(k, n, generator=gen)
    out = torch.empty(m, n)
    reps = max(1, int(2e8 / (2 * m * k * n)))
    best, end = 0.0, time.perf_counter() + seconds
    while time.perf_counter() < end:
        t0 = time.perf_counter()
        for _ in range(reps):
            torch.mm(a, b, out=out)
        best = max(best, reps * 2 * m * k * n / (time.perf_counter() - t0))
    return best


def summary(samples: list[float]) -> dict[str, object]:
    """Median and spread of repeated measurements."""
    s = sorted(samples)
    return {'median': statistics.median(s), 'min': s[0], 'max': s[-1],
            'spread_pct': 100.0 * (s[-1] - s[0]) / statistics.median(s) if s[0] else None,
            'repeats': len(s), 'samples': s}


def utc_now() -> str:
    """The time now, UTC, as the results files stamp it (ISO 8601, seconds)."""
    return time.strftime('%Y-%m-%dT%H:%M:%SZ', time.gmtime())


def write(name: str, payload: dict, quick: bool) -> Path:
    """Write ``bench/results/<name>.json`` (``<name>.quick.json`` for smoke runs)."""
    RESULTS.mkdir(parents=True, exist_ok=True)
    payload = {'benchmark': name, 'quick': quick,
               'date': utc_now(),
               'command': 'python ' + ' '.join([f'bench/{Path(sys.argv[0]).name}']
                                               + sys.argv[1:]),
               'machine': machine(), **payload}
    path = RESULTS / (f'{name}.quick.json' if quick else f'{name}.json')
    path.write_text(json.dumps(payload, indent=2) + '\n')
    print(json.dumps(payload, indent=2))
    return path
