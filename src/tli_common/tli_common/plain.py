"""ROS messages as plain JSON-ready values (dicts, lists, numbers, strings), for displays.

Any generated message type works (its ``get_fields_and_field_types``). Non-finite floats become
None (JSON has no NaN), ``builtin_interfaces/Time`` and ``Duration`` become seconds, byte and
uint8 arrays become lists of ints.
"""

from __future__ import annotations

import math
from typing import Any


def to_plain(value: Any) -> Any:
    """The message (or field value) as JSON-ready Python values."""
    if hasattr(value, 'get_fields_and_field_types'):
        if _is_time(value):
            return value.sec + value.nanosec * 1e-9
        return {name: to_plain(getattr(value, name))
                for name in value.get_fields_and_field_types()}
    if isinstance(value, float):
        return value if math.isfinite(value) else None
    if isinstance(value, (bool, int, str)) or value is None:
        return value
    if isinstance(value, (bytes, bytearray)):
        return list(value)
    if hasattr(value, 'tolist'):          # numpy arrays and scalars
        return to_plain(value.tolist())
    if isinstance(value, (list, tuple)) or hasattr(value, '__iter__'):   # array.array
        return [to_plain(v) for v in value]
    raise TypeError(f'cannot make a plain value of {type(value).__name__}')


def _is_time(value: Any) -> bool:
    fields = value.get_fields_and_field_types()
    return set(fields) == {'sec', 'nanosec'}
