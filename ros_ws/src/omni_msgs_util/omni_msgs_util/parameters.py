"""Node parameters with clear errors (rclpy, public API only): `declare` (statically typed,
checked at start-up and on every ``ros2 param set``, live or read-only), the checks
`positive` and `non_negative`, `ensure`, and `check_no_unknown_parameters`, which refuses an
override (YAML or ``-p``) that names no parameter of the node.

A node that uses them is built with ``automatically_declare_parameters_from_overrides=True``
(`NODE_OPTIONS`): rclpy then declares every override, so that `declare` reads its value
and `check_no_unknown_parameters` sees those no `declare` claimed, through the node's public
parameter API.
"""

from __future__ import annotations

import contextlib
import math
import sys
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import yaml
from rcl_interfaces.msg import (
    FloatingPointRange,
    IntegerRange,
    ParameterDescriptor,
    SetParametersResult,
)
from rclpy.exceptions import InvalidParameterTypeException, InvalidParameterValueException
from rclpy.node import Node
from rclpy.parameter import Parameter
from rclpy.time_source import USE_SIM_TIME_NAME
from rclpy.type_description_service import START_TYPE_DESCRIPTION_SERVICE_PARAM

#: What a node that declares its parameters here passes to ``Node.__init__``.
NODE_OPTIONS = {'automatically_declare_parameters_from_overrides': True}
#: The parameters rclpy declares on every node itself (Jazzy).
RCLPY_PARAMETERS = frozenset({USE_SIM_TIME_NAME, START_TYPE_DESCRIPTION_SERVICE_PARAM})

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
    value = default
    if node.has_parameter(name):  # an override, which rclpy declared with the node
        override = node.get_parameter(name).value
        value = _widen(override, default)
        checked = _coerce(name, value, default)  # a wrong type named in our words
        problem = check(checked) if check is not None else None
        if problem:
            raise ParameterError(f"parameter '{name}': {problem}, got {checked!r}")
        if (low is not None and checked < low) or (high is not None and checked > high):
            raise ParameterError(f"parameter '{name}': must be in [{lo:g}, {hi:g}], got "
                                 f'{checked!r}')
        node.undeclare_parameter(name)  # declared again below, typed and described
    try:
        value = node.declare_parameter(name, value, descriptor, ignore_override=True).value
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


def remember_process_args(args: Sequence[str] | None) -> None:
    """The command line of a node process (``run_node``'s ``args``; None: ``sys.argv``),
    whose ``--params-file`` files `check_no_unknown_parameters` reads for their wildcard
    sections."""
    global _PROCESS_ARGS
    _PROCESS_ARGS = list(sys.argv if args is None else args)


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
    """Parameter names set in sections of the ``--params-file`` files among ``args`` whose
    node name is a wildcard (``/**``, ``/ns/*``): a section shared by several nodes, where
    each node takes what it knows. ``/**/name`` is node ``name``'s own section under any
    namespace, checked as its own."""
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
            # shared: a section whose node name is a wildcard (/**, /robot1/*), not one
            # that names its node under any namespace (/**/sim_node: that node's own)
            if '*' in str(section).rsplit('/', 1)[-1] and isinstance(body, dict):
                keys.update(_flatten(body.get('ros__parameters') or {}))
    return keys


def _flatten(tree: dict, prefix: str = '') -> set[str]:
    out = set()
    for k, v in tree.items():
        out |= _flatten(v, f'{prefix}{k}.') if isinstance(v, dict) else {f'{prefix}{k}'}
    return out


def check_no_unknown_parameters(node: Node, extra_known: Sequence[str] = ()) -> None:
    """Raise `ParameterError` if an override (YAML or command line) names a parameter
    the node never declared, listing what it knows (the node built with `NODE_OPTIONS`).
    A name from a wildcard section of a parameter file (``/**:``, shared by the nodes of a
    launch) is not refused: it is meant for another node."""
    known = set(_specs(node)) | set(extra_known) | RCLPY_PARAMETERS
    # every override is a declared parameter (NODE_OPTIONS); those `declare` did not claim
    # are unknown to the node (rclpy's own: use_sim_time, qos_overrides.*, are known)
    declared = node.list_parameters([], 0).names
    unknown = sorted(k for k in declared if k not in known and not k.startswith('qos_overrides.'))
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
            f'known: {sorted(known - RCLPY_PARAMETERS)}. Remove it or check its spelling.')


def ensure(condition: bool, name: str, message: str) -> None:
    if not condition:
        raise ParameterError(f"parameter '{name}': {message}")


