"""What an exported actor file records, checked the same way for both file kinds (ROS-free,
no torch).

An actor is exported twice by ``omni-train``: ``actor.pt`` (`omni_ddpg_agent.policy`, read
with torch) and ``actor.onnx`` beside it (`omni_ddpg_agent.onnx_policy`, run with
onnxruntime, no torch); ``omni-export`` writes the ``.onnx`` of an existing ``.pt``. Both
carry the same record: the format tag `ACTOR_FORMAT`, the network sizes (``obs_size``,
``act_size``, ``hidden``), the observation layout, the action scale (rad/s per unit of
action), the drive mode and control period, the residual settings
(`omni_ddpg_agent.residual`) and what the training run adds (task, settings...); an
ensemble of actors (`omni_ddpg_agent.ensemble`) lists its members under ``ensemble``.
`check_record` refuses a record that is not an actor's or does not fit; `load_actor` picks
the loader by the file's suffix, so a ``.onnx`` policy never imports torch.
"""

from __future__ import annotations

import math
import pickle
import zipfile
from collections.abc import Mapping
from pathlib import Path
from typing import Any

from omni_sim.tracking import OBSERVATIONS, observation_size

from .residual import Residual

ACTOR_FORMAT = 'omni-ddpg-actor/1'
#: the entries every actor record has (the ``.pt`` adds its ``state_dict``).
RECORD_KEYS = ('obs_size', 'act_size', 'hidden', 'observation', 'action_scale')
#: the suffix of an actor run with onnxruntime; any other file is read as a torch file.
ONNX_SUFFIX = '.onnx'


class PolicyFileError(ValueError):
    """A policy or checkpoint file that cannot be used; the message says why and what to do."""


def is_onnx(path: str | Path) -> bool:
    """Whether ``path`` names an ONNX actor (by its suffix, ``.onnx``)."""
    return Path(path).suffix.lower() == ONNX_SUFFIX


def check_record(path: str | Path, record: Any, expect_observation: str | None = None,
                 required: tuple[str, ...] = RECORD_KEYS) -> Residual:
    """Refuse (`PolicyFileError`, naming ``path``) a record that is not an exported actor's
    (no `ACTOR_FORMAT` tag), lacks one of ``required``, holds sizes that are not whole
    positive numbers or an action scale that is not a positive number (rad/s), was
    trained on another observation layout than ``expect_observation`` (None: any), whose
    residual settings are inconsistent, or that observes its base's integral with an
    input size that does not fit.

    :returns: the record's residual setting (``'none'`` for a file without one).
    """
    if not isinstance(record, Mapping) or record.get('format') != ACTOR_FORMAT:
        raise PolicyFileError(f'{path}: not an exported actor ({ACTOR_FORMAT}); export one '
                              'with omni-train (it writes actor.pt and actor.onnx in the run '
                              'folder), or convert an actor.pt with omni-export')
    for key in required:
        if key not in record:
            raise PolicyFileError(f'{path}: actor file lacks {key!r}')

    def whole(v: Any) -> bool:
        return isinstance(v, int) and not isinstance(v, bool) and v > 0

    hidden = record['hidden']
    group = record.get('ensemble')
    if group is not None and not (isinstance(group, (list, tuple)) and len(group) >= 2
                                  and all(isinstance(m, Mapping) for m in group)):
        raise PolicyFileError(f'{path}: ensemble must list two or more members, got '
                              f'{str(group)[:80]!r}')
    if not (whole(record['obs_size']) and whole(record['act_size'])
            and isinstance(hidden, (list, tuple)) and all(whole(h) for h in hidden)):
        raise PolicyFileError(f"{path}: network sizes must be whole positive numbers, got "
                              f"obs_size={record['obs_size']!r}, act_size={record['act_size']!r}"
                              f', hidden={hidden!r}')
    scale = record['action_scale']
    if isinstance(scale, bool) or not isinstance(scale, (int, float)) \
            or not math.isfinite(scale) or scale <= 0.0:
        raise PolicyFileError(f'{path}: action_scale must be a positive number (rad/s), got '
                              f'{scale!r}')
    if expect_observation is not None and record['observation'] != expect_observation:
        raise PolicyFileError(
            f"{path}: trained on the '{record['observation']}' observation, but "
            f"'{expect_observation}' was asked for; use the matching observation setting")
    try:
        residual = Residual.from_meta(record)
    except ValueError as err:
        raise PolicyFileError(f'{path}: inconsistent residual settings: {err}') from None
    if residual.observe_integral and record['observation'] in OBSERVATIONS:
        want = observation_size(record['observation']) + residual.extra_obs
        if record['obs_size'] != want:
            raise PolicyFileError(
                f"{path}: obs_size {record['obs_size']} does not match the "
                f"'{record['observation']}' observation and the base integral it observes "
                f'({want} values)')
    return residual


def members(record: Mapping[str, Any]) -> int:
    """How many actors the record's network averages: the length of its ``ensemble`` list
    (`omni_ddpg_agent.ensemble`), 1 for an actor trained as it is."""
    return len(record.get('ensemble') or ()) or 1


def network_sizes(record: Mapping[str, Any]) -> list[int]:
    """The widths of the record's linear layers, input first: ``[obs_size, *hidden,
    act_size]``, and for an ensemble of N ``[obs_size, *hidden, N * act_size, act_size]``
    (the members' actions, ``tanh`` of the one before, then their mean)."""
    n, act = members(record), int(record['act_size'])
    return [int(record['obs_size']), *(int(h) for h in record['hidden'])] + \
        ([n * act, act] if n > 1 else [act])


def load_actor(path: str | Path, expect_observation: str | None = None) -> Any:
    """The actor exported in ``path``: an `omni_ddpg_agent.onnx_policy.OnnxPolicy` for a
    ``.onnx`` file (numpy and onnxruntime only), else an
    `omni_ddpg_agent.policy.ActorPolicy` (imports torch). Both map observations to
    actions in [-1, 1] and have ``observation``, ``action_scale``, ``meta``, ``residual``
    and ``controller()``; `PolicyFileError` for a file that cannot be used."""
    if is_onnx(path):
        from .onnx_policy import OnnxPolicy
        return OnnxPolicy(path, expect_observation)
    from .policy import ActorPolicy
    return ActorPolicy(path, expect_observation)


class _Stub:
    """Anything a torch file's pickle names (tensors, storages): built as nothing."""

    def __init__(self, *args: Any, **kwargs: Any) -> None:
        pass

    def __setstate__(self, state: Any) -> None:
        pass


class _Dict(dict):
    """An OrderedDict of the pickle (a dict that takes attributes, as a state_dict has)."""


class _RecordUnpickler(pickle.Unpickler):
    """Reads a ``torch.save`` file's ``data.pkl`` without torch: every global it names is a
    `_Stub` (nothing is imported or run), tensors are None; plain values stay as they are."""

    def find_class(self, module: str, name: str) -> Any:
        if (module, name) == ('collections', 'OrderedDict'):
            return _Dict
        return _Stub

    def persistent_load(self, pid: Any) -> None:
        return None


def read_record(path: str | Path) -> dict[str, Any]:
    """The record of the actor file ``path`` (everything but its weights), read without torch
    (for a ``.onnx`` file with `omni_ddpg_agent.onnx_policy`'s reader, for a ``.pt`` file
    from its pickle with every object but plain values left out). Not checked beyond
    being an actor's (`check_record` does that on loading); `PolicyFileError` for a file
    that is not readable as one."""
    path = Path(path)
    if not path.is_file():
        raise PolicyFileError(f'{path}: no such file')
    if is_onnx(path):
        import json

        from .onnx_policy import RECORD_KEY, read_model
        try:
            text = read_model(path.read_bytes()).metadata.get(RECORD_KEY)
            record = json.loads(text) if text is not None else None
        except (ValueError, IndexError, KeyError) as err:
            raise PolicyFileError(f'{path}: not a readable ONNX actor: {err}') from None
    else:
        try:
            with zipfile.ZipFile(path) as z:
                name = next(n for n in z.namelist() if n.endswith('/data.pkl'))
                with z.open(name) as f:
                    record = _RecordUnpickler(f).load()
        except (OSError, StopIteration, zipfile.BadZipFile, pickle.UnpicklingError, EOFError,
                ValueError, TypeError, AttributeError) as err:
            raise PolicyFileError(f'{path}: not a readable torch actor file: {err}') from None
    if not isinstance(record, Mapping) or record.get('format') != ACTOR_FORMAT:
        raise PolicyFileError(f'{path}: not an exported actor ({ACTOR_FORMAT})')
    return {k: v for k, v in record.items() if k != 'state_dict'}


def recorded_drive(path: str | Path) -> str:
    """The simulator drive (``'velocity'`` or ``'voltage'``) the actor in ``path`` was
    trained for (its record's ``drive_mode``; 'velocity' for a file without one), read
    without torch (`read_record`)."""
    return str(read_record(path).get('drive_mode', 'velocity'))
