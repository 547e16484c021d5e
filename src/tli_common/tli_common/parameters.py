"""A node's ROS parameters from one table: name, default, range, description, and whether the
parameter may change while the node runs.

    PARAMETERS = (
        Param('seed', 0, 'seed of every random choice'),
        Param('service_timeout', 120.0, '[s] how long a service call waits', low=0.0,
              dynamic=True),
    )
    declare(node, PARAMETERS)
    settings = values(node, PARAMETERS)      # name -> value

The table is what ``ros2 param describe`` shows (its description says what the parameter
does); a parameter that is not `dynamic` is declared read-only (it needs a restart).
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass
from typing import Any

from rcl_interfaces.msg import FloatingPointRange, IntegerRange, ParameterDescriptor
from rclpy.exceptions import ParameterUninitializedException
from rclpy.node import Node
from rclpy.parameter import Parameter

INT_MAX = 100_000           # the upper end of an integer range given only its lower end


@dataclass(frozen=True)
class Param:
    """One parameter. `default` None with `array`: a string array with no default (unset)."""

    name: str
    default: Any
    description: str
    low: float | None = None
    high: float | None = None
    dynamic: bool = False       # settable while the node runs (else read-only)
    array: bool = False         # a string array (its default may be unset)

    def descriptor(self) -> ParameterDescriptor:
        descriptor = ParameterDescriptor(description=self.description,
                                         read_only=not self.dynamic)
        if self.low is None and self.high is None:
            return descriptor
        if isinstance(self.default, bool) or not isinstance(self.default, (int, float)):
            raise TypeError(f'parameter {self.name!r}: a range needs a number default')
        if isinstance(self.default, int):
            descriptor.integer_range = [IntegerRange(
                from_value=int(self.low if self.low is not None else -INT_MAX),
                to_value=int(self.high if self.high is not None else INT_MAX), step=1)]
        else:
            descriptor.floating_point_range = [FloatingPointRange(
                from_value=float(self.low if self.low is not None else -1e300),
                to_value=float(self.high if self.high is not None else 1e300), step=0.0)]
        return descriptor


def declare(node: Node, params: Sequence[Param]) -> None:
    """Declare every parameter of the table on the node."""
    for param in params:
        default = param.default
        if param.array and not default:
            default = Parameter.Type.STRING_ARRAY
        node.declare_parameter(param.name, default, param.descriptor())


def values(node: Node, params: Sequence[Param]) -> dict[str, Any]:
    """name -> the parameter's value (an unset array: an empty tuple)."""
    out: dict[str, Any] = {}
    for param in params:
        try:
            value = node.get_parameter(param.name).value
        except ParameterUninitializedException:
            value = None
        if param.array:
            value = tuple(value or ())
        out[param.name] = value
    return out
