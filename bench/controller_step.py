"""Cost of one control step of each model-based baseline on one core: the MPC at every
horizon of its tuning range, on the nominal model, against the tuned PID and computed
torque in the same process (the baseline: what a step costs a controller with no
optimisation). Each controller runs a closed loop on one realistic plant draw (the true
state fed to it, so that every controller sees the same kind of states), and every
``act`` call is timed: p50, p99 and max in ms. The MPC must stay well inside the 20 ms
control period: its p99 is checked against 20 ms (the issue's bar) and reported.

    python bench/controller_step.py [--quick] [--seconds 25]
"""

from __future__ import annotations

import argparse
import os
import sys
import time
from pathlib import Path

os.environ.setdefault('OMP_NUM_THREADS', '1')  # one core: numpy's BLAS on one thread
os.environ.setdefault('MKL_NUM_THREADS', '1')
os.environ.setdefault('OPENBLAS_NUM_THREADS', '1')

import numpy as np  # noqa: E402

sys.path.insert(0, str(Path(__file__).resolve().parent))
from _common import versions, write  # noqa: E402

from omni_ddpg_agent.control.controllers import controller_from_file, make_classical  # noqa: E402
from omni_sim.realistic.effects import draw_plant  # noqa: E402
from omni_sim.realistic.plant import RealisticSim, realistic_config  # noqa: E402
from omni_sim.tracking import TaskConfig  # noqa: E402

BASELINES = (Path(__file__).resolve().parents[1] / 'ros_ws' / 'src' / 'omni_ddpg_agent'
             / 'policies' / 'baselines')
HORIZONS = (5, 8, 12, 16)
BAR_MS = 20.0


def step_times(controller, seconds: float, plant_seed: int = 900000) -> np.ndarray:
    """The wall time of each ``act`` call (s) in a closed loop of ``seconds`` on one draw."""
    task = TaskConfig(task='random', trajectory={'seed': 900100}, start='reference',
                      episode_length=seconds)
    traj = task.make_trajectory()
    drive = controller.drive_mode
    plant = draw_plant(plant_seed)
    if hasattr(controller, 'for_plant'):
        controller = controller.for_plant(plant)
    sim = RealisticSim(plant, realistic_config(drive_mode=drive))
    start = traj.sample(0.0)
    sim.reset(np.asarray(start.pose, dtype=float))
    controller.reset()
    if hasattr(controller, 'set_trajectory'):
        controller.set_trajectory(traj, 0.0)
    n = round(seconds / sim.config.control_dt)
    times = np.zeros(n)
    state = sim.state.copy()
    for k in range(n):
        ref = traj.sample(k * sim.config.control_dt)
        t0 = time.perf_counter()
        cmd = controller.act(None, state, ref)
        times[k] = time.perf_counter() - t0
        state = sim.step(np.asarray(cmd, dtype=float)).copy()
    return times


def stats_ms(t: np.ndarray) -> dict[str, float]:
    return {'p50_ms': 1e3 * float(np.percentile(t, 50)),
            'p99_ms': 1e3 * float(np.percentile(t, 99)), 'max_ms': 1e3 * float(t.max()),
            'steps': int(t.size)}


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.split('\n')[0])
    ap.add_argument('--quick', action='store_true', help='a 5 s loop each (a smoke run)')
    ap.add_argument('--seconds', type=float, default=25.0)
    args = ap.parse_args()
    seconds = 5.0 if args.quick else args.seconds
    def tuned(name: str):
        path = BASELINES / f'{name}.json'
        return controller_from_file(str(path)) if path.exists() else make_classical(name)
    results: dict[str, dict] = {}
    for name in ('pid', 'computed-torque'):
        results[name] = stats_ms(step_times(tuned(name), seconds))
    mpc = tuned('mpc')
    for horizon in HORIZONS:
        mpc.horizon = horizon
        mpc.__post_init__()
        results[f'mpc horizon {horizon}'] = stats_ms(step_times(mpc, seconds))
    results['mpc tuned'] = stats_ms(step_times(tuned('mpc'), seconds))
    worst = max(v['p99_ms'] for k, v in results.items() if k.startswith('mpc'))
    write('controller_step', {
        'versions': versions('numpy'), 'seconds': seconds, 'bar_p99_ms': BAR_MS,
        'results': results, 'mpc_worst_p99_ms': worst, 'mpc_within_bar': worst < BAR_MS,
        'mpc_tuned_vs_pid_p50': results['mpc tuned']['p50_ms'] / results['pid']['p50_ms']},
        args.quick)
    return 0


if __name__ == '__main__':
    sys.exit(main())
