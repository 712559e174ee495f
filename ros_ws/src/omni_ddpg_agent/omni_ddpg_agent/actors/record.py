"""What an exported actor file records, typed and checked the same way for both file kinds
(ROS-free, no torch).

An actor is exported twice by ``omni-train``: ``actor.pt`` (`torch_actor`, read with
torch) and ``actor.onnx`` beside it (`onnx_actor`, run with onnxruntime, no torch);
``omni-export`` writes the ``.onnx`` of an existing ``.pt``. Both carry the same record:
the format tag `ACTOR_FORMAT`, the network sizes (``obs_size``, ``act_size``, ``hidden``),
the observation layout, the action scale (rad/s per unit of action), the drive mode and
control period, the residual settings (`omni_ddpg_agent.control.residual`) and what the
training run adds (task, settings...); an ensemble of actors (`ensemble`) lists its
members under ``ensemble``.

`ActorRecord` is that record, typed: `ActorRecord.check` refuses a record that is not an
actor's or does not fit, `ActorRecord.read` reads a file's record without torch or
onnxruntime. Every question about an actor file (its drive, its base controller, its
observation) is answered by it.
"""

from __future__ import annotations

import json
import math
import pickle
import zipfile
from collections.abc import Mapping
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from omni_sim.params import DRIVE_MODES
from omni_sim.tracking import OBSERVATIONS, observation_size

from ..control.residual import Residual
from . import onnx_format

ACTOR_FORMAT = 'omni-ddpg-actor/1'
#: the entries every actor record has (the ``.pt`` adds its ``state_dict``).
RECORD_KEYS = ('obs_size', 'act_size', 'hidden', 'observation', 'action_scale')
#: the suffix of an actor run with onnxruntime; any other file is read as a torch file.
ONNX_SUFFIX = '.onnx'
#: the drive of a record from before actors recorded theirs (``drive_mode``).
DEFAULT_DRIVE = 'velocity'


class PolicyFileError(ValueError):
    """A policy or checkpoint file that cannot be used; the message says why and what to do."""


def is_onnx(path: str | Path) -> bool:
    """Whether ``path`` names an ONNX actor (by its suffix, ``.onnx``)."""
    return Path(path).suffix.lower() == ONNX_SUFFIX


def _whole(v: Any) -> bool:
    return isinstance(v, int) and not isinstance(v, bool) and v > 0


@dataclass(frozen=True)
class ActorRecord:
    """An actor file's record, checked.

    :param obs_size: observation values the network takes.
    :param act_size: actions it gives (3 wheel commands).
    :param hidden: hidden layer widths (an ensemble of N: N times each member's).
    :param observation: the observation layout (`omni_sim.tracking.OBSERVATIONS`).
    :param action_scale: command per unit of action: rad/s of wheel speed (velocity
        drive) or u (voltage drive).
    :param drive_mode: the simulator drive the actor commands, ``'velocity'`` or
        ``'voltage'`` (`DEFAULT_DRIVE` for a file from before the record had it).
    :param control_dt: the control period it was trained at, s (None: not recorded).
    :param residual: the base controller its action is added to (``kind`` 'none': none).
    :param members: how many actors its network averages (1: not an ensemble).
    :param meta: the whole record as stored (everything but the weights).
    """

    obs_size: int
    act_size: int
    hidden: tuple[int, ...]
    observation: str
    action_scale: float
    drive_mode: str
    control_dt: float | None
    residual: Residual
    members: int
    meta: Mapping[str, Any]

    @classmethod
    def check(cls, path: str | Path, record: Any, expect_observation: str | None = None,
              required: tuple[str, ...] = RECORD_KEYS) -> ActorRecord:
        """The record of the file ``path``, or `PolicyFileError` (naming ``path``) for a
        record that is not an exported actor's (no `ACTOR_FORMAT` tag), lacks one of
        ``required``, holds sizes that are not whole positive numbers or an action scale
        that is not a positive number, names an unknown drive, was trained on another
        observation layout than ``expect_observation`` (None: any), whose residual
        settings are inconsistent, or that observes its base's integral with an input
        size that does not fit."""
        if not isinstance(record, Mapping) or record.get('format') != ACTOR_FORMAT:
            raise PolicyFileError(f'{path}: not an exported actor ({ACTOR_FORMAT}); export '
                                  'one with omni-train (it writes actor.pt and actor.onnx in '
                                  'the run folder), or convert an actor.pt with omni-export')
        for key in required:
            if key not in record:
                raise PolicyFileError(f'{path}: actor file lacks {key!r}')
        hidden = record['hidden']
        group = record.get('ensemble')
        if group is not None and not (isinstance(group, (list, tuple)) and len(group) >= 2
                                      and all(isinstance(m, Mapping) for m in group)):
            raise PolicyFileError(f'{path}: ensemble must list two or more members, got '
                                  f'{str(group)[:80]!r}')
        if not (_whole(record['obs_size']) and _whole(record['act_size'])
                and isinstance(hidden, (list, tuple)) and all(_whole(h) for h in hidden)):
            raise PolicyFileError(f"{path}: network sizes must be whole positive numbers, "
                                  f"got obs_size={record['obs_size']!r}, "
                                  f"act_size={record['act_size']!r}, hidden={hidden!r}")
        scale = record['action_scale']
        if isinstance(scale, bool) or not isinstance(scale, (int, float)) \
                or not math.isfinite(scale) or scale <= 0.0:
            raise PolicyFileError(f'{path}: action_scale must be a positive number (rad/s), '
                                  f'got {scale!r}')
        drive = record.get('drive_mode', DEFAULT_DRIVE)
        if drive not in DRIVE_MODES:
            raise PolicyFileError(f'{path}: drive_mode must be one of {DRIVE_MODES}, got '
                                  f'{drive!r}')
        if expect_observation is not None and record['observation'] != expect_observation:
            raise PolicyFileError(
                f"{path}: trained on the '{record['observation']}' observation, but "
                f"'{expect_observation}' was asked for; use the matching observation setting")
        try:
            residual = Residual.from_meta(record)
        except ValueError as err:
            raise PolicyFileError(f'{path}: inconsistent residual settings: {err}') from None
        if residual.history and record['observation'] != 'error':
            raise PolicyFileError(f"{path}: residual_history keeps the 'error' observation's "
                                  f"values, but the actor observes '{record['observation']}'")
        if residual.extra_obs and record['observation'] in OBSERVATIONS:
            want = observation_size(record['observation']) + residual.extra_obs
            if record['obs_size'] != want:
                extra = ' and '.join(
                    ['the base integral'] * residual.observe_integral
                    + [f'a history of {residual.history} periods'] * bool(residual.history))
                raise PolicyFileError(
                    f"{path}: obs_size {record['obs_size']} does not match the "
                    f"'{record['observation']}' observation and {extra} it observes "
                    f'({want} values)')
        dt = record.get('control_dt')
        return cls(obs_size=int(record['obs_size']), act_size=int(record['act_size']),
                   hidden=tuple(int(h) for h in hidden), observation=str(record['observation']),
                   action_scale=float(scale), drive_mode=str(drive),
                   control_dt=None if dt is None else float(dt), residual=residual,
                   members=len(group) if group else 1,
                   meta={k: v for k, v in record.items() if k != 'state_dict'})

    @classmethod
    def read(cls, path: str | Path) -> ActorRecord:
        """The checked record of the actor file ``path``, read without torch or
        onnxruntime (`read_record`); `PolicyFileError` for a file that is not one."""
        return cls.check(path, read_record(path))

    @property
    def network_sizes(self) -> list[int]:
        """The widths of the network's linear layers, input first: ``[obs_size, *hidden,
        act_size]``, and for an ensemble of N ``[obs_size, *hidden, N * act_size,
        act_size]`` (the members' actions, ``tanh`` of the one before, then their mean)."""
        return [self.obs_size, *self.hidden] + \
            ([self.members * self.act_size, self.act_size] if self.members > 1
             else [self.act_size])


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
    (for a ``.onnx`` file from its metadata, `onnx_format.read_model`; for a ``.pt`` file
    from its pickle with every object but plain values left out). Not checked beyond
    being an actor's (`ActorRecord.check` does that); `PolicyFileError` for a file that is
    not readable as one."""
    path = Path(path)
    if not path.is_file():
        raise PolicyFileError(f'{path}: no such file')
    if is_onnx(path):
        try:
            text = onnx_format.read_model(path.read_bytes()).metadata.get(
                onnx_format.RECORD_KEY)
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
            raise PolicyFileError(f'{path}: not a readable torch actor file ({err}); an '
                                  'actor file is what omni-train or omni-export '
                                  'wrote') from None
    if not isinstance(record, Mapping) or record.get('format') != ACTOR_FORMAT:
        raise PolicyFileError(f'{path}: not an exported actor ({ACTOR_FORMAT})')
    return {k: v for k, v in record.items() if k != 'state_dict'}
