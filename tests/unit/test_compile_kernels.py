"""`python -m omni_sim.compile_kernels` (run by make when it installs .venv) puts every
numba kernel the simulator calls into numba's cache, with the signatures the simulator
calls it with: after it, a process that evaluates controllers on the ideal and on a
realistic plant compiles nothing."""

from __future__ import annotations

import json
import subprocess
import sys

# each in a process of its own: numba's per-process statistics say what a process compiled
_WARM = 'from omni_sim.compile_kernels import main; raise SystemExit(main())'
_USE = """
import json, numba
from omni_ddpg_agent.control.controllers import ComputedTorque, WorldPID
from omni_ddpg_agent.evaluation.rollout import Plant, rollout
from omni_sim import dynamics
from omni_sim.realistic import estimator, kernel
from omni_sim.realistic.effects import draw_plant
from omni_sim.realistic.plant import realistic_config
from omni_sim.tracking import TaskConfig
task = TaskConfig(task='circle', episode_length=1.0)
rollout(WorldPID(), task)
for mode, controller in (('velocity', WorldPID()), ('voltage', ComputedTorque())):
    rollout(controller, task, Plant(realistic=draw_plant(3, 'plausible'),
                                    sim_config=realistic_config(drive_mode=mode)))
out = {}
for module in (dynamics, kernel, estimator):
    for name, obj in vars(module).items():
        if isinstance(obj, numba.core.registry.CPUDispatcher):
            out[f'{module.__name__}.{name}'] = {
                'hits': sum(obj.stats.cache_hits.values()),
                'misses': sum(obj.stats.cache_misses.values())}
print(json.dumps(out))
"""


def test_after_the_warm_up_a_run_on_either_plant_compiles_no_kernel():
    warm = subprocess.run([sys.executable, '-c', _WARM], capture_output=True, text=True,
                          timeout=300)
    assert warm.returncode == 0, warm.stderr[-2000:]
    assert 'realistic voltage' in warm.stderr
    use = subprocess.run([sys.executable, '-c', _USE], capture_output=True, text=True,
                         timeout=300)
    assert use.returncode == 0, use.stderr[-2000:]
    stats = json.loads(use.stdout)
    entry = ['omni_sim.dynamics._step_kernel', 'omni_sim.realistic.kernel.step_kernel',
             'omni_sim.realistic.estimator._predict_kernel',
             'omni_sim.realistic.estimator._update_kernel']
    assert all(stats[name]['hits'] >= 1 for name in entry), stats  # loaded, not compiled
    missed = {name: s for name, s in stats.items() if s['misses']}
    assert not missed, missed
