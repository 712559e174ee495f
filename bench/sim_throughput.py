"""Simulator throughput in robot-steps/s (one step = one 20 ms control period, 4 RK4
substeps), for N = 1, 64 and 4096 robots, against a plain numpy RK4 of the same
equations (`omni_sim.dynamics.plain_numpy_step`) in the same run.

    python bench/sim_throughput.py [--quick]
"""

from __future__ import annotations

import argparse
import sys
import time
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent))
from _common import summary, versions, write  # noqa: E402

from omni_sim.dynamics import OmniSim, plain_numpy_step  # noqa: E402
from omni_sim.params import RobotParams, SimConfig  # noqa: E402


def rate_ours(n: int, mode: str, seconds: float) -> float:
    sim = OmniSim(RobotParams(), SimConfig(drive_mode=mode), num_robots=None if n == 1 else n)
    cmd = np.full((3,) if n == 1 else (n, 3), 2.0)
    sim.step(cmd)  # compiled already (cache), warm the path
    steps, t0 = 0, time.perf_counter()
    while True:
        for _ in range(50):
            sim.step(cmd)
        steps += 50
        dt = time.perf_counter() - t0
        if dt >= seconds:
            return n * steps / dt


def rate_plain(n: int, seconds: float) -> float:
    p, cfg = RobotParams(), SimConfig(drive_mode='voltage')
    state, u = np.zeros((n, 6)), np.full((n, 3), 2.0)
    steps, t0 = 0, time.perf_counter()
    while True:
        for _ in range(10):
            state = plain_numpy_step(state, u, p, cfg.physics_dt, cfg.substeps)
        steps += 10
        dt = time.perf_counter() - t0
        if dt >= seconds:
            return n * steps / dt


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split('\n')[0])
    ap.add_argument('--quick', action='store_true', help='short smoke run')
    args = ap.parse_args()
    seconds, repeats = (0.05, 1) if args.quick else (0.5, 5)
    figures = {}
    for n in (1, 64, 4096):
        runs: dict[str, list[float]] = {'voltage': [], 'velocity': [], 'plain_numpy': []}
        for _ in range(repeats):
            runs['voltage'].append(rate_ours(n, 'voltage', seconds))
            runs['velocity'].append(rate_ours(n, 'velocity', seconds))
            runs['plain_numpy'].append(rate_plain(n, seconds))
        s = {k: summary(v) for k, v in runs.items()}
        figures[f'N={n}'] = {
            'robot_steps_per_s': s,
            'ratio_voltage_to_plain': s['voltage']['median'] / s['plain_numpy']['median'],
            'ratio_velocity_to_plain': s['velocity']['median'] / s['plain_numpy']['median'],
        }
    single = figures['N=1']['robot_steps_per_s']['velocity']['median']
    batched_ok = all(figures[k]['ratio_voltage_to_plain'] >= 1.0 for k in figures)
    write('sim_throughput', {
        'description': 'robot-steps/s of OmniSim (numba kernel) vs plain numpy RK4',
        'versions': versions('numpy', 'numba'), 'seconds_per_repeat': seconds,
        'figures': figures,
        'targets': {
            'single_robot_steps_per_s_min': 20000, 'single_robot_measured': single,
            'single_met': bool(single >= 20000),
            'batched_at_least_plain': batched_ok,
        },
    }, args.quick)


if __name__ == '__main__':
    main()
