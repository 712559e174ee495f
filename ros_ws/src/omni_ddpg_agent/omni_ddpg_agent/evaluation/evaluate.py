"""Evaluating a learned actor or a classical controller on a task (ROS-free; ``omni-eval``).

`evaluate` runs deterministic rollouts (`omni_ddpg_agent.evaluation.rollout`) of a policy
on the nominal plant and, with ``robust``, on perturbed plants whose mass, inertias and
friction are each scaled by a seeded factor in [1 - p, 1 + p] (p = ``perturb``, 0.2), with
odometry noise, the controllers keeping their nominal model. Metrics (after ``settle``
s): position RMSE, maximum and final error, heading RMSE, control effort and smoothness
(`omni_msgs_util.metrics.tracking_metrics`).

The actor's matrix products go through MKL, which picks its kernels by CPU, and the closed
loop carries their rounding into the third digit of the figures (0.5816 or 0.5757 cm for
the shipped circle actor). Started with ``MKL_CBWR=COMPATIBLE`` in the environment (read
by MKL at its first call, so it must be set before the process starts), MKL uses the same
kernels on every x86-64 CPU and the figures are the same everywhere; the shipped
``*.eval.json`` are made so. The result records the setting as ``mkl_cbwr`` (None: unset).

With ``plants`` (`omni_ddpg_agent.evaluation.realistic.PlantSpec`) it also runs on
realistic plants, fed by their estimator and scored on their ground truth (the
``realistic`` entry of the result).

With ``base_only`` a residual actor's base controller runs alone, with the gains its file
records and the actor's action taken as 0: the ablation that says what the learned part
adds to the classical controller it corrects.
"""

from __future__ import annotations

import dataclasses
import os
from collections.abc import Callable
from pathlib import Path
from typing import Any

import numpy as np

from omni_sim.params import PERTURBED, RobotParams, SimConfig, perturbed_params
from omni_sim.tracking import TaskConfig

from ..actors.loading import load_actor
from ..actors.record import PolicyFileError, is_onnx
from ..control.controllers import (
    CLASSICAL,
    controller_from_file,
    is_controller_file,
    make_classical,
)
from .realistic import PlantSpec, evaluate_plants
from .rollout import Plant, rollout


def make_controller(policy: str, task: TaskConfig,
                    base_only: bool = False) -> tuple[Any, str, TaskConfig]:
    """(controller, drive mode, task) for a policy name or an actor file (only a ``.pt``
    actor imports torch; a ``.onnx`` one runs on onnxruntime); with ``base_only``, a
    residual actor's base controller alone (`PolicyFileError` for any other policy)."""
    if policy in CLASSICAL or is_controller_file(policy):
        if base_only:
            raise PolicyFileError(f'--base-only needs a residual actor file, not {policy!r}')
        ctrl = controller_from_file(policy) if is_controller_file(policy) \
            else make_classical(policy)
        return ctrl, ctrl.drive_mode, task
    actor = load_actor(policy)
    task = dataclasses.replace(task, observation=actor.observation)
    if base_only:
        if actor.residual.kind == 'none':
            raise PolicyFileError(f'{policy}: --base-only needs a residual actor, but this '
                                  "one's action is the whole command (residual 'none')")
        return actor.residual.make_base(), actor.record.drive_mode, task
    return actor.controller(), actor.record.drive_mode, task


def evaluate(policy: str, task: TaskConfig, settle: float = 5.0, robust: bool = False,
             perturb: float = 0.2, odom_noise: float = 0.002, runs: int = 5,
             seed: int = 0, base_only: bool = False,
             wrap: Callable[[Any, TaskConfig], Any] | None = None,
             plants: PlantSpec | None = None) -> dict[str, Any]:
    """Deterministic rollouts of ``policy`` (nominal, and perturbed plants if ``robust``;
    with ``base_only`` of a residual actor's base controller alone). ``wrap``, given,
    maps (controller, task: with the observation its actor reads) to the controller that
    runs instead (a study's state estimator in front of it, ``studies/odom_filter_study.py``).

    The actor runs on one torch thread (an ONNX actor on one onnxruntime thread), as in
    omni-train's evaluations: with more, the matrix products may sum in another order,
    and a closed loop at millimetre errors carries that into the last digits of the
    figures, so they would depend on the machine's core count."""
    # no torch (onnxruntime runs on one thread)
    if policy in CLASSICAL or is_controller_file(policy) or is_onnx(policy):
        return _evaluate(policy, task, settle, robust, perturb, odom_noise, runs, seed,
                         base_only, wrap, plants)
    import torch
    threads = torch.get_num_threads()
    torch.set_num_threads(1)
    try:
        return _evaluate(policy, task, settle, robust, perturb, odom_noise, runs, seed,
                         base_only, wrap, plants)
    finally:
        torch.set_num_threads(threads)


def _evaluate(policy: str, task: TaskConfig, settle: float, robust: bool, perturb: float,
              odom_noise: float, runs: int, seed: int, base_only: bool,
              wrap: Callable[[Any, TaskConfig], Any] | None = None,
              plants: PlantSpec | None = None) -> dict[str, Any]:
    controller, drive_mode, task = make_controller(policy, task, base_only)
    if wrap is not None:
        controller = wrap(controller, task)
    sim_config = SimConfig(drive_mode=drive_mode)
    nominal = rollout(controller, task, Plant(sim_config=sim_config), settle)
    out: dict[str, Any] = {'policy': policy, 'task': task.task, 'drive_mode': drive_mode,
                           'settle_s': settle, 'mkl_cbwr': os.environ.get('MKL_CBWR'),
                           'nominal': nominal['metrics'],
                           '_trajectory': nominal}
    if base_only:  # recorded only when set, so the records of actors read as before
        out['base_only'] = True
    if robust:
        per_run = []
        for k in range(runs):
            params = perturbed_params(seed + k, perturb)
            plant = Plant(params=params, drive_params=RobotParams(), sim_config=sim_config,
                          odom_noise=odom_noise, seed=seed + k)
            m = rollout(controller, task, plant, settle)['metrics']
            m['factors'] = {n: getattr(params, n) / getattr(RobotParams(), n) for n in PERTURBED}
            per_run.append(m)
        keys = [k for k in per_run[0] if isinstance(per_run[0][k], float)]
        out['perturbed'] = {
            'runs': runs, 'perturb_fraction': perturb, 'odom_noise': odom_noise, 'seed': seed,
            'mean': {k: float(np.mean([m[k] for m in per_run])) for k in keys},
            'worst': {k: float(np.max([m[k] for m in per_run])) for k in keys},
            'per_run': per_run}
    if plants is not None:
        out['realistic'] = evaluate_plants(lambda: controller, task, drive_mode, plants,
                                           settle, seed)
    return out


def plot_trajectory(result: dict[str, Any], path: Path, title: str) -> None:
    import matplotlib
    matplotlib.use('Agg')
    import matplotlib.pyplot as plt
    tr = result['_trajectory']
    err = np.hypot(*(tr['ref_pose'][:, :2] - tr['pose'][:, :2]).T)
    fig, (a1, a2) = plt.subplots(1, 2, figsize=(10, 4.2))
    a1.plot(tr['ref_pose'][:, 0], tr['ref_pose'][:, 1], 'k--', lw=1, label='reference')
    a1.plot(tr['pose'][:, 0], tr['pose'][:, 1], lw=1.5, label='robot')
    a1.set_aspect('equal')
    a1.set_xlabel('x [m]')
    a1.set_ylabel('y [m]')
    a1.legend()
    a1.set_title(title)
    a2.semilogy(tr['t'], np.maximum(100 * err, 1e-4))
    a2.axvline(result['settle_s'], color='k', lw=0.8, ls=':')
    a2.set_xlabel('t [s]')
    a2.set_ylabel('position error [cm]')
    m = result['nominal']
    a2.set_title(f"RMSE after {result['settle_s']:g} s: {100 * m['rmse_m']:.2f} cm")
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)


def public(result: dict[str, Any]) -> dict[str, Any]:
    return {k: v for k, v in result.items() if not k.startswith('_')}
