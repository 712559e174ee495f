"""The ONNX file of an exported actor, to run without torch (ROS-free; ``omni-export``).

    omni-export runs/circle/actor.pt                 # writes runs/circle/actor.onnx
    omni-export a.pt b.pt                            # a.onnx, b.onnx
    omni-export runs/circle/actor.pt --onnx circle.onnx

``omni-train`` calls `convert` on every actor it exports, so a run folder holds
``actor.onnx`` beside ``actor.pt`` (and ``actor_last.onnx``). The file's format, its
record and its checks are `omni_ddpg_agent.actors.onnx_format`'s and `onnx_actor`'s;
`OnnxPolicy` runs it with onnxruntime. The graph is written here from the actor's layers
with the ``onnx`` package (Gemm, Relu, Tanh; opset `OPSET`), not traced by
``torch.onnx.export``: the network is a small MLP, and the file then needs neither the
exporter's own dependencies nor a deprecated path. Each written file is checked: loaded
back with `OnnxPolicy`, its actions must equal the torch actor's within `TOLERANCE` on a
batch of `CHECK_OBSERVATIONS` random observations, or the file is removed and
`PolicyFileError` raised. (Both compute in
float32; on one observation at a time their sums run in other orders, and they differ by
up to about 2e-5 on the shipped actors, each as far from the float64 result.)
"""

from __future__ import annotations

import json
import os
import tempfile
from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import Any

import numpy as np
import torch
from torch import nn

from .onnx_actor import OnnxPolicy
from .onnx_format import DIGEST_KEY, INPUT_NAME, OUTPUT_NAME, RECORD_KEY, read_model, record_digest
from .record import ONNX_SUFFIX, PolicyFileError, is_onnx
from .torch_actor import ActorPolicy

#: ONNX operator set and IR version of the written files (Gemm, Relu and Tanh are in every
#: onnxruntime release since 1.12).
OPSET, IR_VERSION = 17, 8
#: largest difference of an action (of [-1, 1]) between the written file and the torch actor.
TOLERANCE = 1e-5
CHECK_OBSERVATIONS = 1000

Layer = tuple[Any, ...]  # ('linear', name, weight (out, in), bias (out,)), ('relu',), ('tanh',)


def network_layers(policy: ActorPolicy) -> list[Layer]:
    """The actor's layers in order, weights as float32 arrays (subnormals already zero,
    `omni_ddpg_agent.actors.torch_actor.without_subnormals`)."""
    layers: list[Layer] = []
    for i, module in enumerate(policy.actor.net):
        if isinstance(module, nn.Linear):
            layers.append(('linear', f'net.{i}',
                           module.weight.detach().numpy().astype(np.float32),
                           module.bias.detach().numpy().astype(np.float32)))
        elif isinstance(module, nn.ReLU):
            layers.append(('relu',))
        elif isinstance(module, nn.Tanh):
            layers.append(('tanh',))
        else:
            raise ValueError(f'cannot write the layer {module} as ONNX')
    return layers


def model_bytes(layers: Sequence[Layer], record: Mapping[str, Any]) -> bytes:
    """The serialized ONNX model of an MLP (``layers`` as `network_layers` gives them) with
    ``record`` (plain values, JSON) and its digest in ``metadata_props``."""
    # imported here: the onnx package takes about a second to import (ml_dtypes), which every
    # training process and every --help of a command that trains would otherwise pay
    import onnx
    from onnx import TensorProto, helper, numpy_helper

    nodes, inits, x = [], [], INPUT_NAME
    linear = [layer for layer in layers if layer[0] == 'linear']
    if not linear:
        raise ValueError('an actor has at least one linear layer')
    for i, layer in enumerate(layers):
        out = OUTPUT_NAME if i == len(layers) - 1 else f'hidden{i}'
        if layer[0] == 'linear':
            _, name, w, b = layer
            inits += [numpy_helper.from_array(np.asarray(w, np.float32), f'{name}.weight'),
                      numpy_helper.from_array(np.asarray(b, np.float32), f'{name}.bias')]
            nodes.append(helper.make_node('Gemm', [x, f'{name}.weight', f'{name}.bias'], [out],
                                          name=name, transB=1))
        elif layer[0] in ('relu', 'tanh'):
            nodes.append(helper.make_node(layer[0].capitalize(), [x], [out],
                                          name=f'{layer[0]}{i}'))
        else:
            raise ValueError(f'unknown layer {layer[0]!r}')
        x = out
    obs_size, act_size = linear[0][2].shape[1], linear[-1][2].shape[0]
    graph = helper.make_graph(
        nodes, 'omni_ddpg_actor',
        [helper.make_tensor_value_info(INPUT_NAME, TensorProto.FLOAT, ['batch', obs_size])],
        [helper.make_tensor_value_info(OUTPUT_NAME, TensorProto.FLOAT, ['batch', act_size])],
        initializer=inits)
    model = helper.make_model(graph, opset_imports=[helper.make_opsetid('', OPSET)],
                              ir_version=IR_VERSION, producer_name='omni_ddpg_agent',
                              doc_string='omni-ddpg actor: observation -> action in [-1, 1]; '
                                         f'its record in metadata_props {RECORD_KEY!r}')
    onnx.checker.check_model(model)
    try:
        text = json.dumps(dict(record), sort_keys=True)
    except TypeError as err:
        raise ValueError(f'the actor record holds a value JSON cannot carry: {err}') from None
    graph_bytes = read_model(model.SerializeToString()).graph
    helper.set_model_props(model, {RECORD_KEY: text,
                                   DIGEST_KEY: record_digest(graph_bytes, text)})
    data = model.SerializeToString()
    if read_model(data).graph != graph_bytes:  # the digest covers what is written
        raise RuntimeError('the graph serialized differently with its metadata')
    return data


def _write_atomically(data: bytes, path: Path) -> None:
    """Write to a temporary file in the same folder, fsync, then rename (as
    `omni_ddpg_agent.actors.torch_actor.atomic_save`)."""
    try:
        fd, tmp = tempfile.mkstemp(prefix=f'.{path.name}.', suffix='.tmp', dir=path.parent)
    except OSError as err:
        raise OSError(f'cannot write {path}: {err.strerror}') from None
    try:
        with os.fdopen(fd, 'wb') as f:
            f.write(data)
            f.flush()
            os.fsync(f.fileno())
        os.replace(tmp, path)
    except BaseException:
        Path(tmp).unlink(missing_ok=True)
        raise


def check_same_actions(policy: ActorPolicy, onnx_policy: OnnxPolicy, n: int,
                       seed: int = 0) -> float:
    """The largest action difference between the two on a batch of ``n`` random
    observations (standard normal values: the observations are normalised to about
    that range, `omni_sim.tracking.observe`)."""
    obs = np.random.default_rng(seed).normal(size=(n, policy.obs_size)).astype(np.float32)
    return float(np.abs(onnx_policy(obs) - policy(obs)).max())


def convert(src: str | Path, dst: str | Path | None = None) -> Path:
    """Write the ONNX file of the actor file ``src`` (default ``dst``: beside it, suffix
    ``.onnx``) and check it (see the module docstring); the path written.

    :raises PolicyFileError: ``src`` is not a usable actor file, or the written file does
        not act as it does.
    """
    src = Path(src)
    if is_onnx(src):
        raise PolicyFileError(f'{src}: already an ONNX file; give the actor .pt file')
    dst = src.with_suffix(ONNX_SUFFIX) if dst is None else Path(dst)
    if not is_onnx(dst):
        raise PolicyFileError(f'{dst}: an ONNX actor file is named *{ONNX_SUFFIX}')
    with torch.random.fork_rng(devices=[]):  # building the network draws initial weights
        policy = ActorPolicy(src)
    try:
        data = model_bytes(network_layers(policy), policy.meta)
    except ValueError as err:
        raise PolicyFileError(f'{src}: cannot be written as ONNX: {err}') from None
    _write_atomically(data, dst)
    diff = check_same_actions(policy, OnnxPolicy(dst), CHECK_OBSERVATIONS)
    if not diff <= TOLERANCE:
        dst.unlink(missing_ok=True)
        raise PolicyFileError(f'{dst}: its actions differ from {src} by up to {diff:.3g} '
                              f'(more than {TOLERANCE}); not written')
    return dst
