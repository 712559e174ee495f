"""An exported actor run with onnxruntime: a policy without torch (ROS-free; numpy and
onnxruntime only).

``omni-train`` writes ``actor.onnx`` beside ``actor.pt``, and ``omni-export ACTOR.pt``
(`omni_ddpg_agent.onnx_export`) converts an existing one. The ONNX file holds the actor's
network (``observation`` float32 ``(batch, obs_size)`` -> ``action`` float32
``(batch, act_size)`` in [-1, 1]: Gemm and Relu layers, then Tanh) and, in the model's
``metadata_props``:

* `RECORD_KEY`: the JSON of the record the ``.pt`` carries besides its weights (format
  tag, sizes, observation layout, action scale, drive mode, control period, residual
  settings, the training run's task and settings; `omni_ddpg_agent.actor_file`);
* `DIGEST_KEY`: the SHA-256 of the serialized graph and that JSON, so that a damaged file
  (a changed weight, an edited record) is refused rather than run.

`OnnxPolicy` checks all of it on loading, as `omni_ddpg_agent.policy.ActorPolicy` checks a
``.pt`` (`omni_ddpg_agent.actor_file.check_record`), and the weights' shapes against the
recorded sizes, reading the file's protobuf itself (`read_model`), so that the ``onnx``
package is not needed to run.
"""

from __future__ import annotations

import hashlib
import json
from collections.abc import Iterator
from pathlib import Path
from typing import Any, NamedTuple

import numpy as np
import onnxruntime as ort

from .actor_file import PolicyFileError, check_record, network_sizes

#: metadata_props key of the actor's record (JSON).
RECORD_KEY = 'omni_ddpg_actor'
#: metadata_props key of the SHA-256 (hex) of the graph and the record (`record_digest`).
DIGEST_KEY = 'omni_ddpg_actor_sha256'
INPUT_NAME, OUTPUT_NAME = 'observation', 'action'

# Field numbers of onnx.proto (ModelProto, GraphProto, TensorProto, StringStringEntryProto).
_MODEL_GRAPH, _MODEL_METADATA = 7, 14
_GRAPH_INITIALIZER = 5
_TENSOR_DIMS, _TENSOR_NAME = 1, 8
_ENTRY_KEY, _ENTRY_VALUE = 1, 2


class ModelParts(NamedTuple):
    """What `OnnxPolicy` reads from an ONNX file before onnxruntime runs it.

    :param graph: the serialized GraphProto (the bytes `record_digest` covers).
    :param metadata: the model's ``metadata_props``.
    :param initializers: each initializer's name and dims, in the graph's order.
    """

    graph: bytes
    metadata: dict[str, str]
    initializers: list[tuple[str, tuple[int, ...]]]


def _varint(buf: bytes, pos: int) -> tuple[int, int]:
    result = shift = 0
    while True:
        if pos >= len(buf):
            raise ValueError('the data ends inside a number')
        b = buf[pos]
        pos += 1
        result |= (b & 0x7F) << shift
        if not b & 0x80:
            return result, pos
        shift += 7
        if shift > 63:
            raise ValueError('a number longer than 10 bytes')


def _fields(buf: bytes) -> Iterator[tuple[int, int, Any]]:
    """The fields of one protobuf message: (number, wire type, int or bytes)."""
    pos = 0
    while pos < len(buf):
        key, pos = _varint(buf, pos)
        number, wire = key >> 3, key & 7
        if wire == 0:
            value, pos = _varint(buf, pos)
        elif wire in (1, 2, 5):
            if wire == 2:
                size, pos = _varint(buf, pos)
            else:
                size = 8 if wire == 1 else 4
            value, pos = buf[pos:pos + size], pos + size
            if pos > len(buf):
                raise ValueError('the data ends inside a field')
        else:
            raise ValueError(f'field {number} has the unknown wire type {wire}')
        yield number, wire, value


def _text(value: Any) -> str:
    if not isinstance(value, bytes):
        raise ValueError('a string field is not length-delimited')
    return value.decode('utf-8')


def _initializer(tensor: bytes) -> tuple[str, tuple[int, ...]]:
    name, dims = '', []
    for number, wire, value in _fields(tensor):
        if number == _TENSOR_NAME:
            name = _text(value)
        elif number == _TENSOR_DIMS:
            if wire == 0:
                dims.append(value)
            else:  # packed
                pos = 0
                while pos < len(value):
                    d, pos = _varint(value, pos)
                    dims.append(d)
    return name, tuple(dims)


def read_model(data: bytes) -> ModelParts:
    """The graph bytes, metadata and initializer shapes of a serialized ModelProto.

    :raises ValueError: data that is not a well-formed ModelProto with one graph.
    """
    graphs, metadata = [], {}
    for number, _, value in _fields(data):
        if number == _MODEL_GRAPH:
            graphs.append(value)
        elif number == _MODEL_METADATA:
            entry = {n: _text(v) for n, _, v in _fields(value)}
            metadata[entry.get(_ENTRY_KEY, '')] = entry.get(_ENTRY_VALUE, '')
    if len(graphs) != 1 or not isinstance(graphs[0], bytes):
        raise ValueError(f'a model has one graph, this data has {len(graphs)}')
    inits = [_initializer(v) for n, _, v in _fields(graphs[0]) if n == _GRAPH_INITIALIZER]
    return ModelParts(bytes(graphs[0]), metadata, inits)


def record_digest(graph: bytes, record_json: str) -> str:
    """SHA-256 (hex) of a serialized graph and the record's JSON (`DIGEST_KEY`)."""
    h = hashlib.sha256(graph)
    h.update(b'\0')
    h.update(record_json.encode('utf-8'))
    return h.hexdigest()


def denormals_flushed() -> bool:
    """Whether this thread's floating-point unit treats subnormal floats as zero (the x86
    MXCSR's flush-to-zero and denormals-are-zero bits, which ``torch.set_flush_denormal``
    sets): a subnormal float times one comes out as zero."""
    return bool(np.float32(1e-39) * np.float32(1.0) == 0.0)


def layer_shapes(sizes: list[int]) -> list[tuple[int, ...]]:
    """The weight and bias shapes of an MLP with layer widths ``sizes``, in order."""
    out: list[tuple[int, ...]] = []
    for n_in, n_out in zip(sizes[:-1], sizes[1:]):
        out += [(n_out, n_in), (n_out,)]
    return out


class OnnxPolicy:
    """A loaded ONNX actor: observation(s) -> normalised action(s) in [-1, 1], with the
    interface of `omni_ddpg_agent.policy.ActorPolicy` (``meta``, ``residual``,
    ``observation``, ``action_scale``, ``obs_size``, ``act_size``, ``controller()``).

    It runs on one onnxruntime thread (a small MLP: fastest, and its sums in one order).

    :param path: the ``.onnx`` file.
    :param expect_observation: refuse a file trained on another observation layout.
    :raises PolicyFileError: a missing, damaged or foreign file, or one whose record does
        not fit its network.
    """

    def __init__(self, path: str | Path, expect_observation: str | None = None) -> None:
        path = Path(path)
        if not path.is_file():
            raise PolicyFileError(f'{path}: no such file')
        data = path.read_bytes()
        try:
            parts = read_model(data)
        except ValueError as err:
            raise PolicyFileError(f'{path}: not a readable ONNX file (truncated or another '
                                  f'format?): {err}') from None
        text = parts.metadata.get(RECORD_KEY)
        if text is None:
            check_record(path, None)  # not an actor's file: says so
        try:
            record = json.loads(text)
        except ValueError as err:
            raise PolicyFileError(f'{path}: its actor record ({RECORD_KEY}) is not JSON: '
                                  f'{err}') from None
        if parts.metadata.get(DIGEST_KEY) != record_digest(parts.graph, text):
            raise PolicyFileError(f'{path}: damaged: its network or record differs from what '
                                  f'was exported ({DIGEST_KEY} missing or not matching); '
                                  'export it again (omni-export ACTOR.pt)')
        self.residual = check_record(path, record, expect_observation)
        #: the record (as the ``.pt`` file's ``meta``).
        self.meta: dict[str, Any] = record
        self.observation: str = record['observation']
        self.action_scale = float(record['action_scale'])
        self.obs_size, self.act_size = int(record['obs_size']), int(record['act_size'])
        sizes = network_sizes(record)
        found = [dims for _, dims in parts.initializers]
        if found != layer_shapes(sizes):
            raise PolicyFileError(f'{path}: weights do not fit the stated network sizes: the '
                                  f'graph holds {found}, obs_size, hidden and act_size '
                                  f'{sizes} need {layer_shapes(sizes)}')
        options = ort.SessionOptions()
        options.intra_op_num_threads = options.inter_op_num_threads = 1
        options.execution_mode = ort.ExecutionMode.ORT_SEQUENTIAL
        options.log_severity_level = 3  # errors only
        # onnxruntime's first session in a process sets the calling thread's subnormal mode
        # to its option (default: off), which would undo ``--flush-denormals`` in a training
        # process that exports its actor, and slow its updates tenfold; keep the caller's.
        options.add_session_config_entry('session.set_denormal_as_zero',
                                          '1' if denormals_flushed() else '0')
        try:
            self.session = ort.InferenceSession(data, options,
                                                providers=['CPUExecutionProvider'])
        except Exception as err:  # onnxruntime raises its own kinds for a bad graph
            raise PolicyFileError(f'{path}: onnxruntime cannot run it: {err}') from None
        inputs, outputs = self.session.get_inputs(), self.session.get_outputs()
        if [i.name for i in inputs] != [INPUT_NAME] or [o.name for o in outputs] != \
                [OUTPUT_NAME]:
            raise PolicyFileError(f'{path}: the graph maps {[i.name for i in inputs]} to '
                                  f'{[o.name for o in outputs]}, not {INPUT_NAME!r} to '
                                  f'{OUTPUT_NAME!r}')

    def controller(self) -> Any:
        """This actor as the controller to run (`omni_ddpg_agent.rollout.PolicyController`:
        wheel speeds in rad/s), with a fresh base controller for a residual actor."""
        return self.residual.controller(self, self.action_scale)

    def __call__(self, obs: np.ndarray) -> np.ndarray:
        """Actions (float32, in [-1, 1]) for observations of shape ``(..., obs_size)``."""
        obs = np.asarray(obs, dtype=np.float32)
        if obs.ndim == 0 or obs.shape[-1] != self.obs_size:
            raise ValueError(f'observation has {obs.shape[-1] if obs.ndim else 0} values, the '
                             f'actor expects {self.obs_size}')
        batch = np.ascontiguousarray(obs.reshape(-1, self.obs_size))
        (action,) = self.session.run([OUTPUT_NAME], {INPUT_NAME: batch})
        return action.reshape(*obs.shape[:-1], self.act_size)
