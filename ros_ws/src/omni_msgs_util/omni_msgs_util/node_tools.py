"""Small helpers every node of the project shares: typed parameters with clear errors,
and the Jazzy ``main()`` pattern."""

from __future__ import annotations

import math
import sys
from collections.abc import Callable, Sequence
from typing import Any

import rclpy
from rcl_interfaces.msg import ParameterDescriptor
from rclpy.executors import ExternalShutdownException
from rclpy.node import Node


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


def declare(node: Node, name: str, default: Any, description: str = '') -> Any:
    """Declare ``name`` with ``default`` and return its value, checked against the type of
    the default (an integer is accepted for a number). Raises `ParameterError`."""
    descriptor = ParameterDescriptor(description=description, dynamic_typing=True)
    value = node.declare_parameter(name, default, descriptor).value
    return _coerce(name, value, default)


def check_no_unknown_parameters(node: Node, extra_known: Sequence[str] = ()) -> None:
    """Raise `ParameterError` if an override (YAML or command line) names a parameter
    the node never declared, listing what it knows."""
    overrides = getattr(node, '_parameter_overrides', {}) or {}
    known = set(node._parameters) | set(extra_known)  # noqa: SLF001 (rclpy keeps them here)
    unknown = sorted(k for k in overrides if k not in known and not k.startswith('qos_overrides.'))
    if unknown:
        raise ParameterError(
            f"unknown parameter(s) {unknown} for node '{node.get_name()}'; "
            f'known: {sorted(known)}. Remove it or check its spelling.')


def ensure(condition: bool, name: str, message: str) -> None:
    if not condition:
        raise ParameterError(f"parameter '{name}': {message}")


def run_node(factory: Callable[[], Node], args: list[str] | None = None,
             until: Callable[[Node], bool] | None = None) -> int:
    """Create the node and spin it until shutdown (the Jazzy pattern), or until
    ``until(node)`` holds.

    A `ValueError` from the node's constructor (bad parameter) is printed and gives
    exit status 2.
    """
    try:
        rclpy.init(args=args)
    except Exception as err:  # e.g. a --params-file that is missing or not YAML
        print(f'error: cannot start ROS: {err}', file=sys.stderr)
        return 2
    node = None
    try:
        try:
            node = factory()
        except ValueError as err:
            print(f'error: {err}', file=sys.stderr)
            return 2
        if until is None:
            rclpy.spin(node)
        else:
            while rclpy.ok() and not until(node):
                rclpy.spin_once(node, timeout_sec=0.1)
    except (KeyboardInterrupt, ExternalShutdownException):
        pass
    finally:
        if node is not None:
            node.destroy_node()
        rclpy.try_shutdown()
    return 0
