"""Small helpers every node of the project shares: typed parameters with clear errors,
inputs bounded in size (`BoundedInput`) and their counts on ``/diagnostics``
(`publish_counts`), the middleware's memory bounded
(`bound_middleware_memory`), SIGINT and SIGTERM taken between callbacks
(`StopOnSignals`), and the Jazzy ``main()`` pattern."""

from __future__ import annotations

import contextlib
import ctypes
import math
import os
import platform
import signal
import sys
import threading
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import rclpy
import yaml
from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus, KeyValue
from rcl_interfaces.msg import (
    FloatingPointRange,
    IntegerRange,
    ParameterDescriptor,
    SetParametersResult,
)
from rclpy.clock import Clock, ClockType
from rclpy.exceptions import InvalidParameterTypeException, InvalidParameterValueException
from rclpy.executors import ExternalShutdownException, SingleThreadedExecutor
from rclpy.node import Node
from rclpy.parameter import Parameter
from rclpy.qos import QoSProfile
from rclpy.serialization import deserialize_message
from rclpy.signals import SignalHandlerOptions

from .topics import DIAGNOSTICS, DIAGNOSTICS_QOS


class ParameterError(ValueError):
    """A node parameter has a bad type or value; the message names it."""


def _coerce(name: str, value: Any, default: Any) -> Any:
    def bad(expected: str) -> ParameterError:
        return ParameterError(f"parameter '{name}': expected {expected}, got {value!r}")

    if isinstance(default, bool):
        if not isinstance(value, bool):
            raise bad('a boolean')
        return value
    if isinstance(default, int):
        if isinstance(value, bool) or not isinstance(value, int):
            raise bad('an integer')
        return value
    if isinstance(default, float):
        if isinstance(value, bool) or not isinstance(value, (int, float)):
            raise bad('a number')
        if not math.isfinite(value):
            raise bad('a finite number')
        return float(value)
    if isinstance(default, str):
        if not isinstance(value, str):
            raise bad('a string')
        return value
    if isinstance(default, (list, tuple)):
        if isinstance(value, (str, bytes)) or not hasattr(value, '__iter__'):
            raise bad('a list')
        items = list(value)
        if default and isinstance(default[0], str):
            if not all(isinstance(v, str) for v in items):
                raise bad('a list of strings')
            return items
        if not all(isinstance(v, (int, float)) and not isinstance(v, bool) for v in items):
            raise bad('a list of numbers')
        if not all(math.isfinite(v) for v in items):
            raise bad('a list of finite numbers')
        return [float(v) for v in items]
    raise TypeError(f'unsupported default for {name}: {default!r}')


@dataclass
class _Spec:
    """What `declare` knows of a parameter: its default (the type), its check, its live
    applier (None: read-only)."""

    default: Any
    check: Callable[[Any], str | None] | None
    apply: Callable[[Any], None] | None


_SPECS = '_omni_parameter_specs'


def _specs(node: Node) -> dict[str, _Spec]:
    specs = node.__dict__.get(_SPECS)
    if specs is None:
        specs = node.__dict__[_SPECS] = {}
        node.add_on_set_parameters_callback(lambda params: _on_set(node, params))
    return specs


def _on_set(node: Node, params: list[Parameter]) -> SetParametersResult:
    """The nodes' on-set callback: each value of a parameter `declare` knows is coerced and
    checked; if all pass, the live ones are applied (not while being declared: the node is
    not built yet). Refusals carry the reason ``ros2 param set`` prints."""
    specs = node.__dict__.get(_SPECS, {})
    checked = []
    for param in params:
        spec = specs.get(param.name)
        if spec is None:
            continue
        try:
            value = _coerce(param.name, param.value, spec.default)
        except ParameterError as err:
            return SetParametersResult(successful=False, reason=str(err))
        problem = spec.check(value) if spec.check is not None else None
        if problem:
            return SetParametersResult(successful=False,
                                       reason=f"parameter '{param.name}': {problem}")
        checked.append((spec, value, param.name))
    for spec, value, name in checked:
        if spec.apply is not None and node.has_parameter(name):
            try:
                spec.apply(value)
            except ValueError as err:
                return SetParametersResult(successful=False,
                                           reason=f"parameter '{name}': {err}")
    return SetParametersResult(successful=True)


def _widen(value: Any, default: Any) -> Any:
    """An integer (or a list of them) given for a number parameter, as a float: YAML and
    ``-p`` write ``rate_hz: 50`` for 50.0, which a statically typed double refuses."""
    if isinstance(default, float) and isinstance(value, int) and not isinstance(value, bool):
        return float(value)
    if (isinstance(default, (list, tuple)) and default and isinstance(default[0], float)
            and isinstance(value, (list, tuple)) and value
            and all(isinstance(v, int) and not isinstance(v, bool) for v in value)):
        return [float(v) for v in value]
    return value


def declare(node: Node, name: str, default: Any, description: str = '', *,
            check: Callable[[Any], str | None] | None = None,
            apply: Callable[[Any], None] | None = None,
            low: float | None = None, high: float | None = None) -> Any:
    """Declare ``name``, statically typed by ``default``, and return its value.

    :param check: returns why a value is refused (or None): at start-up and on every
        ``ros2 param set``, which then fails with that reason.
    :param apply: takes a new value while the node runs; a parameter without one is
        read-only (a change could not take effect).
    :param low: with ``high``, the range in the descriptor (inclusive), which
        ``ros2 param describe`` shows and rclpy enforces.
    :raises ParameterError: a bad type or value, the parameter named.
    """
    descriptor = ParameterDescriptor(description=description, read_only=apply is None)
    if low is not None or high is not None:
        lo = -math.inf if low is None else low
        hi = math.inf if high is None else high
        if isinstance(default, int) and not isinstance(default, bool):
            big = 2 ** 63 - 1
            descriptor.integer_range = [IntegerRange(
                from_value=int(max(lo, -big)), to_value=int(min(hi, big)), step=0)]
        else:
            descriptor.floating_point_range = [FloatingPointRange(
                from_value=float(lo), to_value=float(hi), step=0.0)]
    _specs(node)[name] = _Spec(default, check, apply)
    overrides = getattr(node, '_parameter_overrides', None)
    if overrides and name in overrides:
        widened = _widen(overrides[name].value, default)
        _coerce(name, widened, default)  # a wrong type named in our words, not rclpy's
        if widened is not overrides[name].value:
            overrides[name] = Parameter(name, value=widened)
    try:
        value = node.declare_parameter(name, default, descriptor).value
    except (InvalidParameterTypeException, InvalidParameterValueException) as err:
        raise ParameterError(f"parameter '{name}': {_reason(err)}") from None
    return _coerce(name, value, default)


def _reason(err: Exception) -> str:
    """The useful part of rclpy's exception text."""
    text = str(err)
    return text.split('Reason: ', 1)[-1].strip() if 'Reason: ' in text else text


def positive(value: float) -> str | None:
    """A `declare` check: the value must be above zero."""
    return None if value > 0 else 'must be positive'


def non_negative(value: float) -> str | None:
    """A `declare` check: the value must not be below zero."""
    return None if value >= 0 else 'must be >= 0'


_PROCESS_ARGS: list[str] | None = None
_NODE_FILES: list[str] = []


@contextlib.contextmanager
def parameter_files(files: Sequence[str]):
    """While a node is built in-process with ``cli_args=['--ros-args', '--params-file',
    F]`` (omni-launch), tell `check_no_unknown_parameters` of those files too: rclpy does
    not keep a node's own arguments."""
    _NODE_FILES[:] = list(files)
    try:
        yield
    finally:
        _NODE_FILES.clear()


def _shared_keys(args: Sequence[str]) -> set[str]:
    """Parameter names set in wildcard sections (``/**``, ``/**/name``) of the
    ``--params-file`` files among ``args``: a file shared by several nodes, where each node
    takes what it knows."""
    files, it, in_ros = [], iter(args), False
    for arg in it:
        if arg == '--ros-args':
            in_ros = True
        elif arg == '--':
            in_ros = False
        elif in_ros and arg == '--params-file':
            files.append(next(it, ''))
    keys: set[str] = set()
    for f in files:
        try:
            data = yaml.safe_load(Path(f).read_text()) or {}
        except (OSError, yaml.YAMLError):
            continue  # rcl has read it already, or refused it
        for section, body in (data.items() if isinstance(data, dict) else ()):
            if '*' in str(section) and isinstance(body, dict):
                keys.update(_flatten(body.get('ros__parameters') or {}))
    return keys


def _flatten(tree: dict, prefix: str = '') -> set[str]:
    out = set()
    for k, v in tree.items():
        out |= _flatten(v, f'{prefix}{k}.') if isinstance(v, dict) else {f'{prefix}{k}'}
    return out


def check_no_unknown_parameters(node: Node, extra_known: Sequence[str] = ()) -> None:
    """Raise `ParameterError` if an override (YAML or command line) names a parameter
    the node never declared, listing what it knows. A name from a wildcard section of a
    parameter file (``/**:``, shared by the nodes of a launch) is not refused: it is meant
    for another node."""
    overrides = getattr(node, '_parameter_overrides', {}) or {}
    known = set(node._parameters) | set(extra_known)  # noqa: SLF001 (rclpy keeps them here)
    unknown = sorted(k for k in overrides if k not in known and not k.startswith('qos_overrides.'))
    shared = _shared_keys([*(sys.argv if _PROCESS_ARGS is None else _PROCESS_ARGS),
                           '--ros-args', *[a for f in _NODE_FILES for a in ('--params-file', f)]])
    ignored = [k for k in unknown if k in shared]
    if ignored:
        node.get_logger().info(f'parameter(s) {ignored} of a shared (/**) section are not '
                               "this node's; ignored")
    unknown = [k for k in unknown if k not in shared]
    if unknown:
        raise ParameterError(
            f"unknown parameter(s) {unknown} for node '{node.get_name()}'; "
            f'known: {sorted(known)}. Remove it or check its spelling.')


def ensure(condition: bool, name: str, message: str) -> None:
    if not condition:
        raise ParameterError(f"parameter '{name}': {message}")


#: Default bound on one serialized input message, bytes (`BoundedInput`): far above a
#: legitimate command or pose (44 bytes for three wheel speeds, about 370 for a pose).
MAX_INPUT_BYTES = 4096


class BoundedInput:
    """A subscription that refuses a message over ``max_bytes`` before it is converted.

    It subscribes to the serialized message (``raw=True``): a message over ``max_bytes``
    (its CDR bytes) is counted as ``oversize`` and dropped without being converted to
    Python objects; one that does not deserialize as ``msg_type`` is counted as
    ``malformed``; every other one is deserialized and passed to ``callback``.
    ``on_refused(reason, size)`` is told of each refusal. Counts: `counts`.
    """

    def __init__(self, node: Node, msg_type: type, topic: str, callback: Callable[[Any], None],
                 qos: QoSProfile, max_bytes: int = MAX_INPUT_BYTES,
                 on_refused: Callable[[str, int], None] | None = None) -> None:
        if max_bytes <= 0:
            raise ValueError(f'max_bytes must be positive, got {max_bytes}')
        self.msg_type, self.callback, self.max_bytes = msg_type, callback, max_bytes
        self.on_refused = on_refused
        self.received = self.oversize = self.malformed = 0
        self.largest_bytes = 0  # the largest message seen, refused or not
        self.subscription = node.create_subscription(msg_type, topic, self._on_raw, qos,
                                                     raw=True)

    def _on_raw(self, data: bytes) -> None:
        self.received += 1
        size = len(data)
        self.largest_bytes = max(self.largest_bytes, size)
        if size > self.max_bytes:
            self.oversize += 1
            self._refused('oversize', size)
            return
        try:
            msg = deserialize_message(data, self.msg_type)
        except Exception:  # noqa: BLE001 (rclpy raises several kinds on bad CDR)
            self.malformed += 1
            self._refused('malformed', size)
            return
        self.callback(msg)

    def _refused(self, reason: str, size: int) -> None:
        if self.on_refused is not None:
            self.on_refused(reason, size)

    def counts(self) -> dict[str, int]:
        return {'received': self.received, 'oversize': self.oversize,
                'malformed': self.malformed, 'largest_bytes': self.largest_bytes}


DIAGNOSTICS_PERIOD_S = 1.0


OK, WARN, ERROR = DiagnosticStatus.OK, DiagnosticStatus.WARN, DiagnosticStatus.ERROR
#: What a judge returns: the problems seen, each a level and a short sentence.
Problems = list[tuple[bytes, str]]


def status(name: str, values: dict[str, Any], problems: Problems,
           ok_message: str = 'ok') -> DiagnosticStatus:
    """A DiagnosticStatus with the worst level of ``problems`` (OK without any), their
    sentences joined as the message, and ``values`` as key-value pairs."""
    level = max((lvl for lvl, _ in problems), default=OK)
    return DiagnosticStatus(
        level=level, name=name, hardware_id='omni',
        message='; '.join(m for _, m in problems) or ok_message,
        values=[KeyValue(key=k, value=str(v)) for k, v in values.items()])


class Growth:
    """How much each count grew since the last look (`grew`): a diagnostic's level says
    what happened in its last period, not since the start."""

    def __init__(self) -> None:
        self._last: dict[str, float] = {}

    def grew(self, values: dict[str, Any]) -> dict[str, float]:
        out = {k: v - self._last.get(k, 0) for k, v in values.items()
               if isinstance(v, (int, float)) and not isinstance(v, bool)}
        self._last.update({k: v for k, v in values.items() if k in out})
        return out


def publish_counts(node: Node, name: str, values: Callable[[], dict[str, Any]],
                   judge: Callable[[dict[str, Any], dict[str, float]], Problems] | None = None
                   ) -> None:
    """Publish ``values()`` on ``/diagnostics`` every `DIAGNOSTICS_PERIOD_S` s of steady
    time (also when simulated time stands still), as one DiagnosticStatus called ``name``
    with hardware_id ``omni``: what a node received, refused and published, for
    ``ros2 topic echo /diagnostics``, rqt_runtime_monitor and the flood tests. Its level
    and message come from ``judge(values, growth)`` (the growth of each count over the
    last period); without a judge it is OK."""
    pub = node.create_publisher(DiagnosticArray, DIAGNOSTICS, DIAGNOSTICS_QOS)
    growth = Growth()

    def send() -> None:
        now = values()
        problems = judge(now, growth.grew(now)) if judge is not None else []
        msg = DiagnosticArray(status=[status(name, now, problems)])
        msg.header.stamp = node.get_clock().now().to_msg()
        pub.publish(msg)

    node.create_timer(DIAGNOSTICS_PERIOD_S, send, clock=Clock(clock_type=ClockType.STEADY_TIME))


def input_counts(**inputs: BoundedInput) -> dict[str, int]:
    """Each input's `BoundedInput.counts`, keys prefixed with its name (``odom_received``)."""
    return {f'{name}_{k}': v for name, i in inputs.items() for k, v in i.counts().items()}


#: The Fast DDS profile `bound_middleware_memory` gives the node processes.
FASTDDS_PROFILE = Path(__file__).resolve().with_name('fastdds_profile.xml')
#: Allocations from this size up are mapped and unmapped on their own (glibc).
MMAP_THRESHOLD_BYTES = 128 * 1024
_M_MMAP_THRESHOLD = -3  # mallopt parameter (malloc.h)


def bound_middleware_memory() -> bool:
    """Bound what a flood of large messages leaves in this process's memory; call it before
    the first ``rclpy.init`` of the process (`run_node` does). Returns whether it applied.

    rmw_fastrtps keeps the buffers of each reader's sample pool at the largest size they
    ever held (PREALLOCATED_WITH_REALLOC), and a reliable publisher with a deep history
    keeps many large samples in flight, so each flood leaves its peak behind. With
    `FASTDDS_PROFILE` (``RMW_FASTRTPS_USE_QOS_FROM_XML=1``) a released sample's buffer is
    freed (DYNAMIC), and glibc is told to map every allocation from
    `MMAP_THRESHOLD_BYTES` up on its own, so freed buffers go back to the system rather than
    fragmenting the heap. Nothing changes when another RMW is selected or the environment
    already names a Fast DDS profile or ``RMW_FASTRTPS_USE_QOS_FROM_XML``: that
    configuration is the user's.
    """
    if os.environ.get('RMW_IMPLEMENTATION', 'rmw_fastrtps_cpp') != 'rmw_fastrtps_cpp':
        return False
    if not FASTDDS_PROFILE.is_file() or any(k in os.environ for k in (
            'FASTRTPS_DEFAULT_PROFILES_FILE',
            'FASTDDS_DEFAULT_PROFILES_FILE', 'RMW_FASTRTPS_USE_QOS_FROM_XML')):
        return False
    os.environ['FASTRTPS_DEFAULT_PROFILES_FILE'] = str(FASTDDS_PROFILE)
    os.environ['RMW_FASTRTPS_USE_QOS_FROM_XML'] = '1'
    if platform.libc_ver()[0] == 'glibc':
        try:
            ctypes.CDLL(None).mallopt(_M_MMAP_THRESHOLD, MMAP_THRESHOLD_BYTES)
        except (OSError, AttributeError):
            pass
    return True


class StopOnSignals:
    """SIGINT and SIGTERM as a request to stop, taken between callbacks.

    Python's default SIGINT handler raises KeyboardInterrupt wherever the main thread is,
    and can so cut a callback between two steps that belong together (a bag writer that
    has counted a message but not stored it, a publisher half-way through a step);
    SIGTERM, which ``docker stop``, systemd and ``ros2 launch`` send, would kill the
    process without any clean-up. Inside ``with StopOnSignals() as stop:`` either signal
    only sets ``stop`` (true from then on, ``stop.signal`` the number), and the loop that
    spins with a bounded timeout ends at its next turn; a second signal raises
    KeyboardInterrupt at once (the user insists). Outside the main thread, where Python
    cannot take signals, it installs nothing and stays false.
    """

    SIGNALS = (signal.SIGINT, signal.SIGTERM)

    def __init__(self) -> None:
        self.signal: int | None = None
        self._old: dict[int, Any] = {}

    def __bool__(self) -> bool:
        return self.signal is not None

    def _handle(self, signum: int, _frame: Any) -> None:
        if self.signal is not None:
            raise KeyboardInterrupt
        self.signal = signum

    def __enter__(self) -> StopOnSignals:
        if threading.current_thread() is threading.main_thread():
            for sig in self.SIGNALS:
                self._old[sig] = signal.signal(sig, self._handle)
        return self

    def __exit__(self, *exc: Any) -> None:
        for sig, old in self._old.items():
            signal.signal(sig, old)
        self._old = {}


SPIN_TURN_S = 0.1
"""The longest a spinning ``main()`` waits before it looks for a stop request (s)."""


def run_node(factory: Callable[[], Node], args: list[str] | None = None,
             until: Callable[[Node], bool] | None = None) -> int:
    """Create the node and spin it until SIGINT, SIGTERM or shutdown, or until
    ``until(node)`` holds; the process's middleware memory bounded first
    (`bound_middleware_memory`). A signal stops the spinning between callbacks
    (`StopOnSignals`), and the node is destroyed cleanly, so what it writes is whole.

    A `ValueError` from the node's constructor (bad parameter) is printed and gives
    exit status 2.
    """
    global _PROCESS_ARGS
    _PROCESS_ARGS = list(sys.argv if args is None else args)
    bound_middleware_memory()
    try:  # signals are ours (StopOnSignals), not rclpy's KeyboardInterrupt
        rclpy.init(args=args, signal_handler_options=SignalHandlerOptions.NO)
    except Exception as err:  # e.g. a --params-file that is missing or not YAML
        print(f'error: cannot start ROS: {err}', file=sys.stderr)
        return 2
    node = None
    executor = None
    try:
        with StopOnSignals() as stop:
            try:
                node = factory()
            except ValueError as err:
                print(f'error: {err}', file=sys.stderr)
                return 2
            executor = SingleThreadedExecutor()
            executor.add_node(node)
            while not stop and rclpy.ok() and (until is None or not until(node)):
                executor.spin_once(timeout_sec=SPIN_TURN_S)
    except (KeyboardInterrupt, ExternalShutdownException):
        pass
    finally:
        if executor is not None:
            executor.shutdown()
        if node is not None:
            node.destroy_node()
        rclpy.try_shutdown()
    return 0
