"""What the evaluation-only studies of ``studies/`` share: their progress lines and the two
files each writes, the record (``.json``, with the command that made it) and its table
(``.md``)."""

from __future__ import annotations

import json
import sys
from collections.abc import Callable
from pathlib import Path
from typing import Any


def progress(message: str) -> None:
    """A study's progress line, on stderr."""
    print(message, file=sys.stderr, flush=True)


def write_study(out: Path, stem: str, script: str, argv: list[str] | None,
                result: dict[str, Any], markdown: Callable[[dict[str, Any], str], str]) -> None:
    """``out/<stem>.json`` (``result`` and the command) and ``out/<stem>.md``
    (``markdown(result, command)``), for the run of ``python -m studies.<script>`` with ``argv``
    (None: this process's arguments)."""
    command = f'python -m studies.{script} ' + ' '.join(argv if argv is not None
                                                      else sys.argv[1:])
    out.mkdir(parents=True, exist_ok=True)
    (out / f'{stem}.json').write_text(json.dumps({**result, 'command': command}, indent=1)
                                      + '\n')
    (out / f'{stem}.md').write_text(markdown(result, command))
    print(f'wrote {out / f"{stem}.json"}, {out / f"{stem}.md"}')


def read_jsonl(path: Path) -> list[dict[str, Any]]:
    """The rows of a log a study appends to as results come (``.jsonl``), without a line
    cut short by a crash; none if the file is not there."""
    rows = []
    if path.exists():
        for line in path.read_text().splitlines():
            try:
                rows.append(json.loads(line))
            except ValueError:
                continue
    return rows

