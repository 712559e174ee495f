"""The trainer's checkpoint (ROS-free): all that a bit-exact resume needs, in one file.

``checkpoint.pt`` in the run folder, written atomically, holds the settings, the
learner (networks, targets, optimisers, TD3 noise generator), the replay buffer, the
exploration noise, the environments, the last observation, every random generator and
counter, the evaluations so far and the wall time. It loads with
``torch.load(weights_only=True)``, which takes tensors but not numpy arrays: arrays are
packed into tensors (`pack`, `unpack`). `resume` rebuilds a `Trainer` from it and trims
the run's logs back to the checkpoint's step.
"""

from __future__ import annotations

import json
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np
import torch

from .policy import PolicyFileError, atomic_save, safe_load
from .run_log import EVALS, SCALARS
from .settings import TrainSettings

if TYPE_CHECKING:
    from .train import Trainer

CHECKPOINT_FORMAT = 'omni-ddpg-checkpoint/2'
"""The format this version writes and resumes (2: the flat optimiser state)."""
FILE = 'checkpoint.pt'
"""file name of the checkpoint in the run folder."""


def pack(obj: Any) -> Any:
    """``obj`` with every numpy array (in dicts, lists, tuples) stored as a tensor."""
    if isinstance(obj, np.ndarray):
        return {'__ndarray__': torch.from_numpy(np.ascontiguousarray(obj).copy())}
    if isinstance(obj, dict):
        return {k: pack(v) for k, v in obj.items()}
    if isinstance(obj, (list, tuple)):
        return type(obj)(pack(v) for v in obj)
    return obj


def unpack(obj: Any) -> Any:
    """The inverse of `pack`."""
    if isinstance(obj, dict):
        if set(obj) == {'__ndarray__'}:
            return obj['__ndarray__'].numpy()
        return {k: unpack(v) for k, v in obj.items()}
    if isinstance(obj, (list, tuple)):
        return type(obj)(unpack(v) for v in obj)
    return obj


def save(t: Trainer) -> None:
    """Write the trainer's state to ``<run folder>/checkpoint.pt`` (atomically)."""
    state = {
        'format': CHECKPOINT_FORMAT, 'settings': t.s.to_dict(),
        'agent': t.agent.state_dict(), 'buffer': t.buffer.state_dict(),
        'noise': t.noise.state_dict(),
        'env': pack(t.env.state_dict()), 'obs': torch.from_numpy(t.obs.copy()),
        'rng': pack(t.rng.bit_generator.state),
        'global_step': t.global_step, 'update_debt': t.update_debt,
        'episodes': t.episodes, 'recent_returns': list(t.recent_returns),
        'evals': json.dumps(t.evals), 'best_rmse': t.best_rmse,
        'wall_time': t.wall_time(),
    }
    atomic_save(state, t.out / FILE)


def load(out: Path) -> dict[str, Any]:
    """The checkpoint of the run in ``out``; PolicyFileError if it is none or of another
    format."""
    state = safe_load(out / FILE)
    if not isinstance(state, dict) or not str(state.get('format', '')).startswith(
            'omni-ddpg-checkpoint/'):
        raise PolicyFileError(f'{out}/{FILE}: not an omni-train checkpoint')
    if state['format'] != CHECKPOINT_FORMAT:
        raise PolicyFileError(f'{out}/{FILE}: written in format {state["format"]}, '
                              f'this version resumes {CHECKPOINT_FORMAT} only; start the '
                              'run again (its exported actors still load)')
    return state


def resume(cls: type[Trainer], out: Path, steps: int | None = None) -> Trainer:
    """A ``cls`` (the `Trainer`) in the state of the checkpoint in ``out`` (with a new
    step budget ``steps`` if given), the logs trimmed to the checkpoint's step."""
    state = load(out)
    settings = TrainSettings.from_dict(state['settings'])
    if steps is not None:
        settings.steps = steps
    t = cls(settings, out)
    try:
        t.agent.load_state_dict(state['agent'])
    except (RuntimeError, KeyError) as err:
        raise PolicyFileError(f'{out}/{FILE} does not fit these settings: '
                              f'{str(err).splitlines()[0]}') from None
    t.buffer.load_state_dict(state['buffer'])
    t.noise.load_state_dict(state['noise'])
    t.env.load_state_dict(unpack(state['env']))
    t.obs = state['obs'].numpy().copy()
    t.rng = np.random.default_rng()
    t.rng.bit_generator.state = unpack(state['rng'])
    t.global_step, t.update_debt = int(state['global_step']), float(state['update_debt'])
    t.episodes = int(state['episodes'])
    t.recent_returns.extend(state['recent_returns'])
    t.evals = json.loads(state['evals'])
    t.best_rmse = float(state['best_rmse'])
    t.wall_before = float(state['wall_time'])
    trim_logs(out, t.global_step)
    return t


def trim_logs(out: Path, step: int) -> None:
    """Drop the rows of ``scalars.csv`` and ``eval.jsonl`` after environment step ``step``:
    the session that died wrote them after its checkpoint, the resumed run writes them
    again, so none is lost and none appears twice."""
    def keep(path: Path, step_of) -> None:
        if not path.exists():
            return
        lines = path.read_text().splitlines(keepends=True)
        kept = [ln for ln in lines if step_of(ln) is None or step_of(ln) <= step]
        if len(kept) != len(lines):
            tmp = path.with_suffix(path.suffix + '.tmp')
            tmp.write_text(''.join(kept))
            tmp.replace(path)

    def csv_step(line: str) -> int | None:
        head = line.split(',', 1)[0]
        return int(head) if head.isdigit() else None

    def jsonl_step(line: str) -> int | None:
        try:
            return int(json.loads(line)['step'])
        except (ValueError, KeyError, TypeError):
            return None

    keep(out / SCALARS, csv_step)
    keep(out / EVALS, jsonl_step)
