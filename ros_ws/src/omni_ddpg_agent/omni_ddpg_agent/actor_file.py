"""What an exported actor file records, checked the same way for both file kinds (ROS-free,
no torch).

An actor is exported twice by ``omni-train``: ``actor.pt`` (`omni_ddpg_agent.policy`, read
with torch) and ``actor.onnx`` beside it (`omni_ddpg_agent.onnx_policy`, run with
onnxruntime, no torch); ``omni-export`` writes the ``.onnx`` of an existing ``.pt``. Both
carry the same record: the format tag `ACTOR_FORMAT`, the network sizes (``obs_size``,
``act_size``, ``hidden``), the observation layout, the action scale (rad/s per unit of
action), the drive mode and control period, the residual settings
(`omni_ddpg_agent.residual`) and what the training run adds (task, settings...).
`check_record` refuses a record that is not an actor's or does not fit; `load_actor` picks
the loader by the file's suffix, so a ``.onnx`` policy never imports torch.
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from pathlib import Path
from typing import Any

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
    trained on another observation layout than ``expect_observation`` (None: any), or
    whose residual settings are inconsistent.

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
        return Residual.from_meta(record)
    except ValueError as err:
        raise PolicyFileError(f'{path}: inconsistent residual settings: {err}') from None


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
