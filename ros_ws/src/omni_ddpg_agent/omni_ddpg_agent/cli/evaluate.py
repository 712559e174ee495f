"""omni-eval: evaluate a learned actor or a classical controller on a reference.

    omni-eval --policy runs/circle/actor.pt --task circle [--json] [--out DIR]
    omni-eval --policy runs/circle/actor.onnx --task circle   (onnxruntime, no torch)
    omni-eval --policy pid --task point
    omni-eval --policy general --task lissajous --trajectory '{"a": 1.0, "b": 0.6}'
    omni-eval --policy computed-torque --task circle --robust
    omni-eval --suite --policy pid --robust --out runs/suite-pid [--entries circle,figure8]
    omni-eval --suite --policy general --base-only --robust   (the residual's base alone)
    omni-eval --policy pid --task circle --plant realistic --plant-base plausible
    omni-eval --suite --policy general --plant mujoco --plant-draws 5
    omni-eval --protocol --policy policies/baselines/mpc.json --out runs/protocol-mpc

``--task`` takes any trajectory kind (``omni-train --task`` takes the same) with its
parameters in ``--trajectory`` (JSON or YAML); the robot starts at rest at the origin, as
the paper's tasks and omni-train's evaluations do, or on the reference (``--start
reference``). Metrics are after ``--settle`` s (`omni_ddpg_agent.evaluation.evaluate`);
``--robust`` adds ``--robust-runs`` perturbed plants with odometry noise. ``--plant
realistic`` (or ``mujoco``) adds held-out draws of the realistic plant around
``--plant-base`` (or the plant of ``--plant-file``), on which the controller is fed by the
estimator and scored on the ground truth (`omni_ddpg_agent.evaluation.realistic`).
``--suite`` runs the evaluation suite (`omni_ddpg_agent.evaluation.suite`) instead of one
reference; ``--protocol`` runs the fixed evaluation protocol of the realistic robot
(`omni_ddpg_agent.evaluation.protocol`, docs/protocol.md: held-out draws of both bases and
MuJoCo, the suite and unseen references, two noise seeds) into ``--out DIR``, going on
where an interrupted run stopped; ``--protocol-size quick`` is its cut-down version.
``--policy`` also takes a controller file (``.json``: a classical controller and its
gains, as ``python -m studies.tune_baselines`` writes them).

It prints a table (``--json``: the JSON record) and writes files only where asked:
``--out DIR`` gets ``eval.json`` and ``eval.png`` (with ``--suite``: ``suite.md``,
``suite.json``, ``suite.png``); ``--record FILE`` and ``--png FILE`` name the record and
the plot of one reference.
"""

from __future__ import annotations

import argparse
import json
import os
import sys
from pathlib import Path

import numpy as np

from omni_msgs_util.cli_help import HelpFormatter
from omni_msgs_util.metrics import format_table
from omni_sim.params import DRIVE_MODES
from omni_sim.realistic.effects import PLANT_BASES, PLANT_EVAL_SEED_MIN
from omni_sim.references import kinds
from omni_sim.tracking import TaskConfig

from ..actors.loading import check_drive
from ..actors.record import PolicyFileError
from ..actors.shipped import resolve
from ..control.controllers import CLASSICAL, is_controller_file
from ..evaluation import protocol, suite
from ..evaluation.evaluate import evaluate, plot_trajectory, public
from ..evaluation.realistic import PLANT_KINDS, PlantSpec, format_ci
from ..training.settings import parse_mapping
from . import out_folder, pipe_safe

POLICY_HELP = ("an exported actor file (.pt, or .onnx: run without torch), 'general' (the "
               "shipped general tracker; 'general.onnx' its ONNX file), 'pid' or "
               "'computed-torque'")


def build_parser() -> argparse.ArgumentParser:
    ap = argparse.ArgumentParser(
        prog='omni-eval', description=__doc__.split('\n')[0],
        formatter_class=HelpFormatter)
    ap.add_argument('--policy', required=True, help=POLICY_HELP)
    ap.add_argument('--task', choices=kinds(), default='circle', metavar='KIND',
                    help=f"the reference's kind, one of {', '.join(kinds())}")
    ap.add_argument('--trajectory', default='',
                    help="the kind's parameters, a JSON or YAML mapping, e.g. "
                         "'{\"radius\": 0.5}' (empty: the kind's defaults)")
    ap.add_argument('--start', choices=('origin', 'reference'), default='origin',
                    help='where the robot starts, at rest: at the origin (as the paper) or '
                         "on the reference's first pose")
    ap.add_argument('--episode-length', type=float, default=None,
                    help="s (default: the kind's, one pass plus 5 s)")
    ap.add_argument('--settle', type=float, default=5.0, help='s left out of the RMSE')
    ap.add_argument('--drive', choices=DRIVE_MODES, default=None,
                    help="the simulator's drive: 'velocity' (wheel speeds) or 'voltage' "
                         "(u); default: the policy's own; an actor trained for the other "
                         'drive is refused')
    ap.add_argument('--robust', action='store_true', help='also on perturbed plants')
    ap.add_argument('--perturb', type=float, default=0.2,
                    help="the plants' parameter spread, a fraction in [0, 1)")
    ap.add_argument('--odom-noise', type=float, default=0.002,
                    help='std of the noise on the odometry: m, rad, m/s, rad/s')
    ap.add_argument('--robust-runs', type=int, default=5, help='perturbed plants')
    ap.add_argument('--seed', type=int, default=0, help='seeds the perturbations')
    ap.add_argument('--plant', choices=PLANT_KINDS, default='ideal',
                    help="also run on realistic plants: 'realistic' (the analytic plant) or "
                         "'mujoco', fed by the estimator, scored on the ground truth")
    ap.add_argument('--plant-base', choices=sorted(PLANT_BASES), default='paper',
                    help="the parameter base the plants are drawn around: the paper's Table 1 "
                         'or a physically plausible robot of its size')
    ap.add_argument('--plant-draws', type=int, default=20,
                    help="held-out plant draws (0: the base's typical plant)")
    ap.add_argument('--plant-seed-start', type=int, default=PLANT_EVAL_SEED_MIN,
                    help="the first draw's seed (evaluation seeds start at "
                         f'{PLANT_EVAL_SEED_MIN})')
    ap.add_argument('--plant-file', default=None, metavar='FILE',
                    help='a plant YAML (as omni-sysid writes) instead of the draws')
    ap.add_argument('--suite', action='store_true',
                    help='run the evaluation suite instead of --task')
    ap.add_argument('--protocol', action='store_true',
                    help='run the fixed evaluation protocol (docs/protocol.md) into --out')
    ap.add_argument('--protocol-size', choices=('full', 'quick'), default='full',
                    help="with --protocol: the protocol, or its cut-down version ('quick')")
    ap.add_argument('--entries', default=None,
                    help='with --suite: comma-separated entry names (default: all)')
    ap.add_argument('--base-only', action='store_true',
                    help="a residual actor's base controller alone (the actor's action 0), "
                         'with the gains its file records')
    ap.add_argument('--json', action='store_true', help='print the JSON record, not a table')
    ap.add_argument('--out', default=None, metavar='DIR',
                    help='write eval.json and eval.png (with --suite: suite.md, suite.json, '
                         'suite.png) into this folder')
    ap.add_argument('--record', type=Path, default=None, metavar='FILE',
                    help='write the JSON record to this file (one reference)')
    ap.add_argument('--png', type=Path, default=None, metavar='FILE',
                    help='write the trajectory plot to this file (one reference)')
    return ap


@pipe_safe
def main(argv: list[str] | None = None) -> int:
    argv = sys.argv[1:] if argv is None else argv
    ap = build_parser()
    args = ap.parse_args(argv)
    if not 0 <= args.perturb < 1:
        ap.error('--perturb must be in [0, 1)')
    if args.entries is not None and not args.suite:
        ap.error('--entries needs --suite')
    if args.suite and (args.record or args.png):
        ap.error('--record and --png are for one reference; --suite writes into --out DIR')
    if args.protocol and (args.suite or args.out is None):
        ap.error('--protocol writes into --out DIR and runs its own references (no --suite)')
    if args.plant_file is not None and args.plant == 'ideal':
        ap.error('--plant-file needs --plant realistic or mujoco')
    try:
        args.plants = None if args.plant == 'ideal' else PlantSpec(
            args.plant, args.plant_base, args.plant_draws, args.plant_seed_start,
            args.plant_file)
        if args.plants is not None:
            args.plants.plants()  # a bad plant file is refused before anything runs
        out = out_folder('--out', args.out)
        task = None if args.suite else TaskConfig(
            task=args.task, trajectory=parse_mapping('--trajectory', args.trajectory),
            start=args.start, episode_length=args.episode_length)
        args.policy = resolve(args.policy)
        check_drive(args.policy, args.drive)
    except (ValueError, FileNotFoundError) as err:  # PolicyFileError is a ValueError
        print(f'omni-eval: error: {err}', file=sys.stderr)
        return 2
    if args.protocol:
        return _main_protocol(args, out)
    if args.suite:
        return _main_suite(args, argv, out)
    try:
        result = evaluate(args.policy, task, args.settle, args.robust, args.perturb,
                          args.odom_noise, args.robust_runs, args.seed, args.base_only,
                          plants=args.plants)
    except _file_errors(args) as err:
        print(f'omni-eval: error: {err}', file=sys.stderr)
        return 2
    name = _name(args)
    result['command'] = ' '.join(['omni-eval', *argv])
    pngs = [p for p in (args.png, out and Path(out) / 'eval.png') if p]
    records = [p for p in (args.record, out and Path(out) / 'eval.json') if p]
    for path in pngs + records:
        path.parent.mkdir(parents=True, exist_ok=True)
    for png in pngs:
        plot_trajectory(result, png, f'{name} on {args.task}')
    for record in records:
        record.write_text(json.dumps(public(result), indent=2) + '\n')
    if args.json:
        print(json.dumps(public(result), indent=2))
    else:
        rows = {f'{name} / {args.task} / nominal': result['nominal']}
        if args.robust:
            rows[f'{name} / {args.task} / perturbed mean'] = result['perturbed']['mean']
            rows[f'{name} / {args.task} / perturbed worst'] = result['perturbed']['worst']
        if args.plants is not None:
            per = result['realistic']['per_plant']
            for label, q in (('median', 50), ('p90', 90)):
                rows[f'{name} / {args.task} / {args.plant} {label}'] = {
                    k: float(np.percentile([m[k] for m in per], q)) for k in per[0]
                    if isinstance(per[0][k], float)}
        print(format_table(rows))
        if args.plants is not None:
            r = result['realistic']['rmse_m_summary']
            print(f"{result['realistic']['description']}: RMSE median "
                  f"{format_ci(r, 'median')} cm, p90 {format_ci(r, 'p90')} cm (bootstrap 95 %)")
    if pngs or records:
        print('wrote ' + ', '.join(map(str, records + pngs)),
              file=sys.stderr if args.json else sys.stdout)
    return 0


def _main_suite(args: argparse.Namespace, argv: list[str], out: str | None) -> int:
    names = [n for n in args.entries.split(',') if n] if args.entries else None
    try:
        suite.entries(names)
    except ValueError as err:
        print(f'omni-eval: error: {err}', file=sys.stderr)
        return 2
    try:
        result = suite.run_suite(args.policy, names, args.settle, args.robust, args.perturb,
                                 args.odom_noise, args.robust_runs, args.seed,
                                 progress=lambda msg: print(msg, file=sys.stderr, flush=True),
                                 base_only=args.base_only, plants=args.plants)
    except _file_errors(args) as err:
        print(f'omni-eval: error: {err}', file=sys.stderr)
        return 2
    result['mkl_cbwr'] = os.environ.get('MKL_CBWR')
    skipped = [e['name'] for e in result['entries'] if e['status'] != 'ok']
    if skipped:
        print(f'omni-eval: not run (see the table): {", ".join(skipped)}', file=sys.stderr)
    if args.json:
        print(json.dumps(suite.public(result), indent=2))
    else:
        print(suite.markdown(result), end='')
    if out is not None:
        files = suite.write_outputs(result, Path(out), ' '.join(['omni-eval', *argv]))
        print('wrote ' + ', '.join(map(str, files)), file=sys.stderr if args.json else sys.stdout)
    return 0


def _main_protocol(args: argparse.Namespace, out: str) -> int:
    size = protocol.PROTOCOL if args.protocol_size == 'full' else protocol.QUICK
    print(f'omni-eval: the protocol: {size.as_dict()["episodes"]} episodes in '
          f'{len(size.jobs())} jobs, into {out}', file=sys.stderr)
    try:
        record = protocol.run_protocol(
            args.policy, Path(out), size, args.base_only, args.settle,
            progress=lambda msg: print(msg, file=sys.stderr, flush=True), label=_name(args))
    except _file_errors(args) as err:
        print(f'omni-eval: error: {err}', file=sys.stderr)
        return 2
    if record['not_run']:
        print(f'omni-eval: not run: {", ".join(record["not_run"])}', file=sys.stderr)
    print(protocol.markdown({record['label']: record}), end='')
    print(f'wrote {out}/protocol.json, protocol.md, protocol.png')
    return 0


def _file_errors(args: argparse.Namespace) -> tuple[type[Exception], ...]:
    """The errors reported as a bad policy (exit 2): none for a classical controller,
    which reads no file, unless ``--base-only`` refuses it."""
    if is_controller_file(args.policy):
        return (ValueError, FileNotFoundError)
    return (PolicyFileError,) if args.policy not in CLASSICAL or args.base_only else ()


def _name(args: argparse.Namespace) -> str:
    """The policy's short name in tables and plots (a base alone: ``<name>-base``)."""
    name = Path(args.policy).stem if args.policy not in CLASSICAL else args.policy
    return f'{name}-base' if args.base_only else name


if __name__ == '__main__':
    sys.exit(main())
