"""Print pip requirement files without the pins that a constraints file overrides.

    python3 docker/drop_pins.py docker/constraints-jazzy.txt requirements.txt > req.txt

Reads each FILE (following its `-r FILE` includes, relative to the including file) and prints
its requirement lines, one a line, leaving out comments, blank lines and every requirement on
a package that OVERRIDES pins. pip then gets OVERRIDES as a constraint (`-c`), so the
overridden packages are pinned once, by it: `numpy==2.4.6` in requirements.txt and
`numpy==1.26.4` in the overrides would otherwise be two pins that no install satisfies.
Uses only the standard library (it runs before anything is installed).
"""

from __future__ import annotations

import re
import sys
from pathlib import Path

_NAME = re.compile(r'^([A-Za-z0-9][A-Za-z0-9._-]*)')


def canonical(name: str) -> str:
    """A distribution name as pip compares it (PEP 503): lower case, runs of -_. as one -."""
    return re.sub(r'[-_.]+', '-', name).lower()


def requirement_name(line: str) -> str | None:
    """The canonical package name a requirement line names, None for an option line."""
    match = _NAME.match(line)
    return canonical(match.group(1)) if match else None


def requirement_lines(path: Path, seen: set[Path] | None = None) -> list[str]:
    """The requirement and option lines of a file and of the files it includes with -r."""
    seen = set() if seen is None else seen
    path = path.resolve()
    if path in seen:
        return []
    seen.add(path)
    lines = []
    for raw in path.read_text().splitlines():
        line = raw.split(' #', 1)[0].strip()
        if not line or line.startswith('#'):
            continue
        include = re.match(r'^(?:-r|--requirement)[ =]\s*(\S+)$', line)
        if include:
            lines += requirement_lines(path.parent / include.group(1), seen)
        else:
            lines.append(line)
    return lines


def dropped(overrides: Path, files: list[Path]) -> list[str]:
    """The lines of `files` less those on a package that `overrides` names, duplicates once."""
    names = {requirement_name(line) for line in requirement_lines(overrides)} - {None}
    if not names:
        raise SystemExit(f'{overrides}: names no package')
    out: list[str] = []
    for path in files:
        for line in requirement_lines(path):
            if requirement_name(line) not in names and line not in out:
                out.append(line)
    return out


def main(argv: list[str]) -> int:
    if len(argv) < 2:
        print(__doc__.strip(), file=sys.stderr)
        return 2
    missing = [a for a in argv if not Path(a).is_file()]
    if missing:
        print(f'drop_pins: no such file: {", ".join(missing)}', file=sys.stderr)
        return 2
    print('\n'.join(dropped(Path(argv[0]), [Path(a) for a in argv[1:]])))
    return 0


if __name__ == '__main__':
    sys.exit(main(sys.argv[1:]))
