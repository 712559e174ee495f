"""The scripts of ``tools/`` as modules, for tests that call their functions or ``main()``
in the test's own process (no interpreter and torch start per call)."""

from __future__ import annotations

import importlib.util
import sys
from pathlib import Path
from types import ModuleType

TOOLS = Path(__file__).resolve().parents[1] / 'tools'
# the scripts import their shared helpers (tools/study_output.py) as siblings, as they do
# when run as ``python tools/<name>.py``
if str(TOOLS) not in sys.path:
    sys.path.append(str(TOOLS))


def tool_module(name: str) -> ModuleType:
    """The script ``tools/<name>.py`` as a module."""
    spec = importlib.util.spec_from_file_location(name, TOOLS / f'{name}.py')
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module
