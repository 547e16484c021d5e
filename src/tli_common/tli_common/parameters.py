"""A node's ROS parameters from one table: name, default, range, description, and whether the
parameter may change while the node runs.

    PARAMETERS = (
        Param('seed', 0, 'seed of every random choice'),
        Param('sync_slop', 0.05, '[s] how far apart the images of one set may be', low=0.0,
              dynamic=True),
    )
    table = ParameterTable(PARAMETERS)
    settings = table.declare(node)               # name -> value
    table.on_change(node, apply)                 # `ros2 param set` on a dynamic one

The table is what ``ros2 param describe`` shows. A parameter that is not `dynamic` is declared
read-only (it needs a restart, and the description says so); a dynamic one is validated against
its range and `check` when set, then logged, put into the node attributes it is bound to
(`attributes`, see `assign`) and handed to the node's `apply`. A renamed
parameter lists its old names in `renamed_from`: a value given under an old name is used, with
a deprecation warning, at start and at run time.
"""

from __future__ import annotations

from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass
from typing import Any

from rcl_interfaces.msg import FloatingPointRange, IntegerRange, ParameterDescriptor
from rcl_interfaces.msg import SetParametersResult
from rclpy.exceptions import ParameterUninitializedException
from rclpy.node import Node
from rclpy.parameter import Parameter

INT_MAX = 100_000           # the upper end of an integer range given only its lower end
READ_ONLY = ' (read-only: set at start)'


@dataclass(frozen=True)
class Param:
    """One parameter. An `array` is a string array whose default may be empty (unset)."""

    name: str
    default: Any
    description: str
    low: float | None = None
    high: float | None = None
    dynamic: bool = False       # settable while the node runs (else read-only)
    array: bool = False
    choices: tuple[Any, ...] = ()
    check: Callable[[Any], str] | None = None   # '' when the value is fine, else why not
    renamed_from: tuple[str, ...] = ()

    def descriptor(self) -> ParameterDescriptor:
        text = self.description
        if self.choices:
            text += f' (one of {", ".join(map(str, self.choices))})'
        if not self.dynamic:
            text += READ_ONLY
        descriptor = ParameterDescriptor(description=text, read_only=not self.dynamic)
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

    def normal(self, value: Any) -> Any:
        """The value as the node reads it (an array as a tuple, unset as empty)."""
        return tuple(value or ()) if self.array else value

    def problem(self, value: Any) -> str:
        """Why `value` is not a valid value ('' when it is); ranges are ROS's to check."""
        if self.choices and value not in self.choices:
            return f'{self.name} must be one of {list(self.choices)}, got {value!r}'
        if self.check is not None:
            why = self.check(value)
            if why:
                return f'{self.name}: {why}'
        return ''


class ParameterTable:
    """Declares, reads, validates and watches one node's parameters (see the module doc)."""

    def __init__(self, params: Sequence[Param]) -> None:
        self.params = {p.name: p for p in params}
        self.old_names = {old: p.name for p in params for old in p.renamed_from}
        if len(self.params) != len(params):
            raise ValueError('a parameter is listed twice')

    def declare(self, node: Node) -> dict[str, Any]:
        """Declare every parameter on the node; name -> value (an unset array: ()). A value
        given under an old name is the default of the new one (given under the new name too,
        the new one wins)."""
        for param in self.params.values():
            default = param.default
            for old in param.renamed_from:
                typed = Parameter.Type.STRING_ARRAY if param.array and not default else default
                given = node.declare_parameter(old, typed, ParameterDescriptor(
                    description=f'deprecated: the old name of {param.name}',
                    read_only=not param.dynamic)).value
                if given is not None and given != default and not (param.array and not given):
                    node.get_logger().warning(
                        f'parameter {old!r} is deprecated: use {param.name!r}')
                    default = given
            if param.array and not default:
                default = Parameter.Type.STRING_ARRAY
            node.declare_parameter(param.name, default, param.descriptor())
        bad = [why for p in self.params.values() if (why := p.problem(self._value(node, p.name)))]
        if bad:
            raise ValueError('; '.join(bad))
        return self.values(node)

    def values(self, node: Node) -> dict[str, Any]:
        return {name: self._value(node, name) for name in self.params}

    def _value(self, node: Node, name: str) -> Any:
        try:
            value = node.get_parameter(name).value
        except ParameterUninitializedException:
            value = None
        return self.params[name].normal(value)

    def on_change(self, node: Node, apply: Callable[[dict[str, Any]], None] | None = None,
                  check: Callable[[dict[str, Any]], str] | None = None,
                  attributes: Mapping[str, str] | None = None) -> None:
        """`ros2 param set`: old names forwarded, values validated (each against its entry,
        then all of them by `check`, which says why not or ''); every accepted change (name ->
        value, new names) is logged, assigned to the node's `attributes` and given to
        `apply`."""

        def forward(parameters: list[Parameter]) -> list[Parameter]:
            out = list(parameters)
            for p in parameters:
                if p.name in self.old_names:
                    node.get_logger().warning(
                        f'parameter {p.name!r} is deprecated: use {self.old_names[p.name]!r}')
                    out.append(Parameter(self.old_names[p.name], value=p.value))
            return out

        def validate(parameters: list[Parameter]) -> SetParametersResult:
            for p in parameters:
                param = self.params.get(p.name)
                why = param.problem(p.value) if param is not None else ''
                if why:
                    return SetParametersResult(successful=False, reason=why)
            if check is not None:
                values = self.values(node)
                values.update({p.name: self.params[p.name].normal(p.value)
                               for p in parameters if p.name in self.params})
                why = check(values)
                if why:
                    return SetParametersResult(successful=False, reason=why)
            return SetParametersResult(successful=True)

        def applied(parameters: list[Parameter]) -> None:
            changes = {p.name: self._value(node, p.name) for p in parameters
                       if p.name in self.params}
            if not changes:
                return
            node.get_logger().info(f'parameters set: {changes}')
            assign(node, changes, attributes or {})
            if apply is not None:
                apply(changes)

        node.add_pre_set_parameters_callback(forward)
        node.add_on_set_parameters_callback(validate)
        node.add_post_set_parameters_callback(applied)


def assign(target: Any, values: Mapping[str, Any], attributes: Mapping[str, str]) -> None:
    """Each value whose parameter is bound to an attribute (name -> attribute) into it."""
    for name, attribute in attributes.items():
        if name in values:
            setattr(target, attribute, values[name])
