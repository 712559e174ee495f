"""omni-export: the ONNX file of an exported actor, to run without torch.

    omni-export runs/circle/actor.pt                  # writes runs/circle/actor.onnx
    omni-export a.pt b.pt --out onnx/                 # onnx/a.onnx, onnx/b.onnx
    omni-export runs/circle/actor.pt --onnx circle.onnx

Each file is checked against the actor it comes from (`omni_ddpg_agent.actors.onnx_export`):
a file whose actions differ is removed and the command fails (exit status 2).
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

from omni_msgs_util.cli_help import HelpFormatter

from ..actors.record import ONNX_SUFFIX, PolicyFileError
from . import out_folder, pipe_safe


def build_parser() -> argparse.ArgumentParser:
    ap = argparse.ArgumentParser(prog='omni-export', description=__doc__.split('\n')[0],
                                 formatter_class=HelpFormatter,
                                 epilog='\n'.join(__doc__.split('\n')[2:]))
    ap.add_argument('actors', nargs='+', type=Path, help='actor files (.pt) of omni-train')
    ap.add_argument('--out', default=None, metavar='DIR',
                    help='the folder the .onnx files go into (default: beside each actor)')
    ap.add_argument('--onnx', type=Path, default=None, metavar='FILE',
                    help='the .onnx file to write (one actor only)')
    return ap


@pipe_safe
def main(argv: list[str] | None = None) -> int:
    ap = build_parser()
    args = ap.parse_args(sys.argv[1:] if argv is None else argv)
    if args.onnx is not None and (len(args.actors) != 1 or args.out is not None):
        ap.error('--onnx takes one actor file, and no --out')
    try:
        out = out_folder('--out', args.out)
    except ValueError as err:
        ap.error(str(err))
    from ..actors.onnx_export import convert  # torch and onnx: once the arguments parsed
    for src in args.actors:
        dst = args.onnx or (Path(out) / src.with_suffix(ONNX_SUFFIX).name if out else None)
        try:
            if out is not None:
                Path(out).mkdir(parents=True, exist_ok=True)
            print(f'wrote {convert(src, dst)}')
        except (PolicyFileError, OSError) as err:
            print(f'omni-export: error: {err}', file=sys.stderr)
            return 2
    return 0


if __name__ == '__main__':
    sys.exit(main())
