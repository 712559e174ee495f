"""Compile the simulator's numba kernels into numba's cache now.

    python -m omni_sim.compile_kernels

The ideal plant's step, the realistic plant's (contacts, slip, motors) and its estimator's
predict and update are numba functions cached beside their sources (``__pycache__``). The
first process to use them after an install or a change of their source compiles them:
about 25 s on one core, paid by the first simulator node, training run or test that
touches a realistic plant. ``make`` runs this once when it installs the packages into
``.venv`` (and the Docker image when it builds), so none of those pays it; any later
change to a kernel's source is compiled again where it is first used, as before.

It runs each kernel through the code that uses it (a few steps of `TrackingVecEnv` on the
ideal and on a realistic plant, in both drive modes), so the cached signatures are the
ones the simulator calls.
"""

from __future__ import annotations

import sys
import time

import numpy as np

from .params import SimConfig
from .realistic.effects import typical_plant
from .realistic.plant import realistic_config
from .tracking import TaskConfig, TrackingVecEnv


def compile_kernels() -> dict[str, float]:
    """Step the ideal and the realistic plant (and its sensors and estimator) in both
    drive modes; the seconds each took (compiling, or loading from numba's cache)."""
    task = TaskConfig(task='circle', episode_length=1.0)
    took = {}
    for realistic in (False, True):
        for mode in ('velocity', 'voltage'):
            t0 = time.perf_counter()
            if realistic:
                env = TrackingVecEnv(1, task, None, realistic_config(drive_mode=mode), None,
                                     seed=0, plant=typical_plant('paper'))
            else:
                env = TrackingVecEnv(1, task, None, SimConfig(drive_mode=mode), None, seed=0)
            env.reset()
            for _ in range(3):
                env.step(np.zeros((1, 3)))
            took[f"{'realistic' if realistic else 'ideal'} {mode}"] = time.perf_counter() - t0
    return took


def main() -> int:
    t0 = time.perf_counter()
    took = compile_kernels()
    print(f'numba kernels compiled or loaded from the cache in {time.perf_counter() - t0:.1f} s '
          f"({', '.join(f'{k} {v:.1f} s' for k, v in took.items())})", file=sys.stderr)
    return 0


if __name__ == '__main__':
    raise SystemExit(main())
