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
            platform.machine(), 'cpus': os.cpu_count(),
            'load_avg_1m': os.getloadavg()[0] if hasattr(os, 'getloadavg') else None}


def summary(samples: list[float]) -> dict[str, object]:
    """Median and spread of repeated measurements."""
    s = sorted(samples)
    return {'median': statistics.median(s), 'min': s[0], 'max': s[-1],
            'spread_pct': 100.0 * (s[-1] - s[0]) / statistics.median(s) if s[0] else None,
            'repeats': len(s), 'samples': s}


def write(name: str, payload: dict, quick: bool) -> Path:
    """Write ``bench/results/<name>.json`` (``<name>.quick.json`` for smoke runs)."""
    RESULTS.mkdir(parents=True, exist_ok=True)
    payload = {'benchmark': name, 'quick': quick,
               'date': time.strftime('%Y-%m-%dT%H:%M:%SZ', time.gmtime()),
               'command': 'python ' + ' '.join([f'bench/{Path(sys.argv[0]).name}']
                                               + sys.argv[1:]),
               'machine': machine(), **payload}
    path = RESULTS / (f'{name}.quick.json' if quick else f'{name}.json')
    path.write_text(json.dumps(payload, indent=2) + '\n')
    print(json.dumps(payload, indent=2))
    return path
