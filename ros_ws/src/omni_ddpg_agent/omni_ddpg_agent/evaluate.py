"""omni-eval: evaluate a learned actor or a classical controller on the tracking task.

    omni-eval --policy runs/circle/actor.pt --task circle [--json] [--png traj.png]
    omni-eval --policy runs/circle/actor.onnx --task circle   (onnxruntime, no torch)
    omni-eval --policy pid --task point
    omni-eval --policy computed-torque --task circle --robust
    omni-eval --policy circle_ddpg_voltage.pt --drive voltage   (refused for another drive)
    omni-eval --suite --policy pid --robust --out runs/suite-pid [--entries circle,figure8]
    omni-eval --suite --policy general --base-only --robust   (the residual's base alone)

Metrics (after ``--settle`` s): position RMSE, maximum and final error, heading RMSE,
control effort (RMS and maximum command, in the drive's units: rad/s for wheel speeds,
u for computed torque). ``--robust`` repeats the evaluation on ``--robust-runs`` plants
whose mass, inertias and friction are each scaled by a seeded factor in
[1 - p, 1 + p] (p = ``--perturb``, 0.2), with odometry noise (``--odom-noise``), the
controllers keeping their nominal model.

The actor's matrix products go through MKL, which picks its kernels by CPU, and the closed
loop carries their rounding into the third digit of the figures (0.5816 or 0.5757 cm for
the shipped circle actor). Started with ``MKL_CBWR=COMPATIBLE`` in the environment (read
by MKL at its first call, so it must be set before the process starts), MKL uses the same
kernels on every x86-64 CPU and the figures are the same everywhere; the shipped
``*.eval.json`` are made so. The JSON records the setting as ``mkl_cbwr`` (null: unset).

``--suite`` runs the evaluation suite (`omni_ddpg_agent.suite`: the paper's two tasks and
the references a user tests a tracker on) instead of one task, and writes ``suite.md``,
``suite.json`` and ``suite.png`` into ``--out`` (a folder there).

``--base-only`` evaluates a residual actor's base controller alone, with the gains its file
records and the actor's action taken as 0: the ablation that says what the learned part
adds to the classical controller it corrects.
"""

from __future__ import annotations

import argparse
import dataclasses
import json
import os
import sys
from collections.abc import Callable
from pathlib import Path
from typing import Any

import numpy as np

from omni_msgs_util.metrics import format_table
from omni_sim.params import DRIVE_MODES, PERTURBED, RobotParams, SimConfig, perturbed_params
from omni_sim.tracking import TaskConfig

from .actor_file import PolicyFileError, is_onnx, load_actor
from .controllers import CLASSICAL, make_classical
from .rollout import Plant, rollout
from .shipped import resolve


def make_controller(policy: str, task: TaskConfig,
                    base_only: bool = False) -> tuple[Any, str, TaskConfig]:
    """(controller, drive mode, task) for a policy name or an actor file (only a ``.pt``
    actor imports torch; a ``.onnx`` one runs on onnxruntime); with ``base_only``, a
    residual actor's base controller alone (`PolicyFileError` for any other policy)."""
    if policy in CLASSICAL:
        if base_only:
            raise PolicyFileError(f'--base-only needs a residual actor file, not {policy!r}')
        ctrl = make_classical(policy)
        return ctrl, ctrl.drive_mode, task
    actor = load_actor(policy)
    task = dataclasses.replace(task, observation=actor.observation)
    if base_only:
        if actor.residual.kind == 'none':
            raise PolicyFileError(f'{policy}: --base-only needs a residual actor, but this '
                                  "one's action is the whole command (residual 'none')")
        return actor.residual.make_base(), actor.meta.get('drive_mode', 'velocity'), task
    return actor.controller(), actor.meta.get('drive_mode', 'velocity'), task


def recorded_drive(policy: str) -> str:
    """The drive ``policy`` commands: a classical controller's own, an actor file's record
    (``drive_mode``; 'velocity' for a file from before the record had it)."""
    if policy in CLASSICAL:
        return CLASSICAL[policy].drive_mode
    return str(load_actor(policy).meta.get('drive_mode', 'velocity'))


def check_drive(policy: str, drive: str | None) -> str:
    """The drive to evaluate ``policy`` on: its own (`recorded_drive`); `PolicyFileError`
    when ``drive`` (None: any) asks for the other one."""
    own = recorded_drive(policy)
    if drive is not None and drive != own:
        raise PolicyFileError(
            f"{policy} commands the '{own}' drive (the simulator's drive_mode), but --drive "
            f"{drive} was asked for; evaluate it with --drive {own} (or without --drive), or "
            f'train an actor for the {drive} drive (omni-train --drive {drive})')
    return own


def evaluate(policy: str, task: TaskConfig, settle: float = 5.0, robust: bool = False,
             perturb: float = 0.2, odom_noise: float = 0.002, runs: int = 5,
             seed: int = 0, base_only: bool = False,
             wrap: Callable[[Any, TaskConfig], Any] | None = None) -> dict[str, Any]:
    """Deterministic rollouts of ``policy`` (nominal, and perturbed plants if ``robust``;
    with ``base_only`` of a residual actor's base controller alone). ``wrap``, given,
    maps (controller, task: with the observation its actor reads) to the controller that
    runs instead (a study's state estimator in front of it, ``tools/odom_filter_study.py``).

    The actor runs on one torch thread (an ONNX actor on one onnxruntime thread), as in
    omni-train's evaluations: with more, the matrix products may sum in another order,
    and a closed loop at millimetre errors carries that into the last digits of the
    figures, so they would depend on the machine's core count."""
    if policy in CLASSICAL or is_onnx(policy):  # no torch (onnxruntime runs on one thread)
        return _evaluate(policy, task, settle, robust, perturb, odom_noise, runs, seed,
                         base_only, wrap)
    import torch
    threads = torch.get_num_threads()
    torch.set_num_threads(1)
    try:
        return _evaluate(policy, task, settle, robust, perturb, odom_noise, runs, seed,
                         base_only, wrap)
    finally:
        torch.set_num_threads(threads)


def _evaluate(policy: str, task: TaskConfig, settle: float, robust: bool, perturb: float,
              odom_noise: float, runs: int, seed: int, base_only: bool,
              wrap: Callable[[Any, TaskConfig], Any] | None = None) -> dict[str, Any]:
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


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(prog='omni-eval', description=__doc__.split('\n')[0])
    ap.add_argument('--policy', required=True,
                    help="an exported actor file, 'general' (the shipped general tracker), "
                         "'pid' or 'computed-torque'")
    ap.add_argument('--task', choices=('circle', 'point'), default='circle')
    ap.add_argument('--settle', type=float, default=5.0, help='s left out of the RMSE')
    ap.add_argument('--drive', choices=DRIVE_MODES, default=None,
                    help="the simulator's drive: 'velocity' (wheel speeds) or 'voltage' "
                         "(u); default: the policy's own; an actor trained for the other "
                         'drive is refused')
    ap.add_argument('--json', action='store_true', help='print a JSON object')
    ap.add_argument('--out', type=Path, default=None,
                    help='also write the JSON here (with --suite: the output folder, '
                         'default suite-<policy>)')
    ap.add_argument('--png', type=Path, default=None,
                    help='trajectory plot (default: eval-<policy>-<task>.png)')
    ap.add_argument('--robust', action='store_true', help='also on perturbed plants')
    ap.add_argument('--perturb', type=float, default=0.2, help='parameter spread, fraction')
    ap.add_argument('--odom-noise', type=float, default=0.002, help='std, m / rad / (m/s)')
    ap.add_argument('--robust-runs', type=int, default=5)
    ap.add_argument('--seed', type=int, default=0, help='seeds the perturbations')
    ap.add_argument('--suite', action='store_true',
                    help='run the evaluation suite instead of --task (omni_ddpg_agent.suite)')
    ap.add_argument('--entries', default=None,
                    help='with --suite: comma-separated entry names (default: all)')
    ap.add_argument('--base-only', action='store_true',
                    help="a residual actor's base controller alone (the actor's action 0), "
                         'with the gains its file records')
    args = ap.parse_args(sys.argv[1:] if argv is None else argv)
    if not 0 <= args.perturb < 1:
        ap.error('--perturb must be in [0, 1)')
    if args.entries is not None and not args.suite:
        ap.error('--entries needs --suite')
    try:
        args.policy = resolve(args.policy)
    except FileNotFoundError as err:
        print(f'omni-eval: error: {err}', file=sys.stderr)
        return 2
    try:
        check_drive(args.policy, args.drive)
    except PolicyFileError as err:
        print(f'omni-eval: error: {err}', file=sys.stderr)
        return 2
    if args.suite:
        return _main_suite(args, sys.argv[1:] if argv is None else argv)
    file_errors = _file_errors(args)
    try:
        result = evaluate(args.policy, TaskConfig(task=args.task), args.settle, args.robust,
                          args.perturb, args.odom_noise, args.robust_runs, args.seed,
                          args.base_only)
    except file_errors as err:
        print(f'omni-eval: error: {err}', file=sys.stderr)
        return 2
    name = _name(args)
    png = args.png or Path(f'eval-{name}-{args.task}.png')
    plot_trajectory(result, png, f'{name} on {args.task}')
    if args.out:
        args.out.write_text(json.dumps(public(result), indent=2) + '\n')
    if args.json:
        print(json.dumps(public(result), indent=2))
    else:
        rows = {f'{name} / {args.task} / nominal': result['nominal']}
        if args.robust:
            rows[f'{name} / {args.task} / perturbed mean'] = result['perturbed']['mean']
            rows[f'{name} / {args.task} / perturbed worst'] = result['perturbed']['worst']
        print(format_table(rows))
        print(f'trajectory plot: {png}')
    return 0


def _main_suite(args: argparse.Namespace, argv: list[str]) -> int:
    from . import suite
    names = [n for n in args.entries.split(',') if n] if args.entries else None
    try:
        suite.entries(names)
    except ValueError as err:
        print(f'omni-eval: error: {err}', file=sys.stderr)
        return 2
    file_errors = _file_errors(args)
    try:
        result = suite.run_suite(args.policy, names, args.settle, args.robust, args.perturb,
                                 args.odom_noise, args.robust_runs, args.seed,
                                 progress=lambda msg: print(msg, file=sys.stderr, flush=True),
                                 base_only=args.base_only)
    except file_errors as err:
        print(f'omni-eval: error: {err}', file=sys.stderr)
        return 2
    result['mkl_cbwr'] = os.environ.get('MKL_CBWR')
    name = _name(args)
    out = args.out or Path(f'suite-{name}')
    files = suite.write_outputs(result, out, ' '.join(['omni-eval', *argv]))
    skipped = [e['name'] for e in result['entries'] if e['status'] != 'ok']
    if skipped:
        print(f'omni-eval: not run (see suite.md): {", ".join(skipped)}', file=sys.stderr)
    if args.json:
        print(json.dumps(suite.public(result), indent=2))
    else:
        print(suite.markdown(result), end='')
    print('wrote ' + ', '.join(map(str, files)), file=sys.stderr if args.json else sys.stdout)
    return 0


def _file_errors(args: argparse.Namespace) -> tuple[type[Exception], ...]:
    """The errors reported as a bad policy (exit 2): none for a classical controller,
    which reads no file, unless ``--base-only`` refuses it."""
    return (PolicyFileError,) if args.policy not in CLASSICAL or args.base_only else ()


def _name(args: argparse.Namespace) -> str:
    """The policy's short name in file names and tables (a base alone: ``<name>-base``)."""
    name = Path(args.policy).stem if args.policy not in CLASSICAL else args.policy
    return f'{name}-base' if args.base_only else name


if __name__ == '__main__':
    sys.exit(main())
