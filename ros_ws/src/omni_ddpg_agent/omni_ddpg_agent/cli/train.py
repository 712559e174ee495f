"""omni-train: DDPG or TD3 on the vectorized tracking task, no ROS in the loop.

    omni-train --task circle --algo ddpg --seed 0 --out runs/circle
    omni-train --resume runs/circle [--steps N]
    omni-train --task random --seeds 0 1 2 --out runs/general   # runs/general-s0, -s1, -s2
    omni-train --resume runs/general-s0 runs/general-s1 runs/general-s2

Every `omni_ddpg_agent.training.settings.TrainSettings` field is a flag (``--help`` lists
them in two groups, with their defaults); ``--preset paper`` takes the paper's MATLAB
settings first. The run folder (``--out DIR``, default ``runs/<task>-<algo>-<preset>-s<seed>``)
gets ``settings.json`` and what the trainer writes (`omni_ddpg_agent.training.trainer`):
logs, checkpoints, the best actor ``actor.pt`` with ``actor.onnx``, the learning curve
and ``summary.json``. ``--seeds`` trains several seeds of the recipe in one process as
one batched learner (`omni_ddpg_agent.training.seed_group`: each seed's run the same as
alone, in its own folder ``OUT-sSEED``). Exit status 2 for bad settings, 3 when training
diverged, 4 when the run cannot be written.
"""

from __future__ import annotations

import json
import sys
from pathlib import Path

from ..actors.record import PolicyFileError
from ..training.settings import build_parser, settings_from_args
from . import out_folder, pipe_safe

# The trainer's modules (torch, about 2 s of imports) come in the functions that run it,
# once the arguments have parsed: --help and a bad flag answer without them.


def _start(args):
    """The trainer (`omni_ddpg_agent.training.trainer.Trainer`) or, with --seeds or several
    --resume folders, the seed group (`omni_ddpg_agent.training.seed_group.SeedGroup`)
    the arguments ask for, resumed or new."""
    from ..training.seed_group import SeedGroup, seed_folder
    from ..training.trainer import Trainer, configure_torch
    if args.resume:
        outs = [Path(r) for r in args.resume]
        if args.seeds is not None:
            raise ValueError('--resume continues the seeds its folders hold; drop --seeds')
        if len(outs) > 1:
            group = SeedGroup.resume(outs, steps=args.steps)
            configure_torch(group.trainers[0].s)
            print(f'resuming {len(outs)} seeds at steps '
                  f'{[t.global_step for t in group.trainers]}', file=sys.stderr)
            return group
        trainer = Trainer.resume(outs[0], steps=args.steps)
        configure_torch(trainer.s)  # (the state it resumes is the checkpoint's)
        print(f'resuming {outs[0]} at step {trainer.global_step}', file=sys.stderr)
        return trainer
    s = settings_from_args(args)
    if args.seeds is not None:
        if args.seed is not None:
            raise ValueError('give --seed or --seeds, not both')
        base = out_folder('--out', s.out) or f'runs/{s.task}-{s.algo}-{s.preset}'
        for seed in args.seeds:
            _fresh(seed_folder(base, seed))
        configure_torch(s)
        group = SeedGroup.create(s, args.seeds, base)
        for t in group.trainers:
            (t.out / 'settings.json').write_text(json.dumps(t.s.to_dict(), indent=2))
        return group
    out = Path(out_folder('--out', s.out) or f'runs/{s.task}-{s.algo}-{s.preset}-s{s.seed}')
    s.out = str(out)
    _fresh(out)
    configure_torch(s)
    trainer = Trainer(s, out)
    (out / 'settings.json').write_text(json.dumps(s.to_dict(), indent=2))
    return trainer


def _fresh(out: Path) -> None:
    from ..training import checkpoint as ckpt
    if (out / ckpt.FILE).exists():
        raise ValueError(f'{out} already holds a run; use --resume {out} or another --out')


@pipe_safe
def main(argv: list[str] | None = None) -> int:
    ap = build_parser('omni-train', __doc__.split('\n')[0])
    args = ap.parse_args(argv)
    from ..training.seed_group import SeedGroup
    from ..training.trainer import TrainingDiverged, report_on_sigusr1
    try:
        run = _start(args)
        with report_on_sigusr1(run):
            summaries = run.run()
    except (ValueError, PolicyFileError) as err:
        print(f'omni-train: error: {err}', file=sys.stderr)
        return 2
    except TrainingDiverged as err:
        print(f'omni-train: training diverged: {err}', file=sys.stderr)
        return 3
    except OSError as err:
        print(f'omni-train: cannot write the run: {err}', file=sys.stderr)
        return 4
    trainers = run.trainers if isinstance(run, SeedGroup) else [run]
    for trainer, summary in zip(trainers, summaries if isinstance(run, SeedGroup)
                                else [summaries], strict=True):
        best = summary['best_eval']
        print(json.dumps({k: summary[k] for k in ('task', 'algo', 'preset', 'seed', 'steps',
                                                  'wall_time_s', 'stop_reason')}))
        if best:
            print(f"best evaluation: RMSE {100 * best['rmse_m']:.2f} cm, final error "
                  f"{100 * best['final_error_m']:.2f} cm at step {best['step']}; "
                  f'actor in {trainer.out / "actor.pt"}')
    return 0


if __name__ == '__main__':
    sys.exit(main())
