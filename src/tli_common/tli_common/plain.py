"""ROS messages as plain JSON-ready values (dicts, lists, numbers, strings), for displays, and
the JSON Schema of those values.

Any generated message type works (its ``get_fields_and_field_types`` and ``SLOT_TYPES``).
Non-finite floats become None (JSON has no NaN), ``builtin_interfaces/Time`` and ``Duration``
become ``{"sec": int, "nsec": int}`` (the time form of the Foxglove protocol, which Foxglove
plots and tables read as a time), ``byte`` (octet) fields and arrays become ints.

``message_schema(type)`` is the schema of what ``to_plain`` makes of a message of that type,
read from the same type information (nested messages, fixed arrays, bounded and unbounded
sequences, bounded strings, integer ranges); ``json_schema`` makes a document of it (or of a
schema put together from such parts, for values a display reshapes).

Floating-point fields may be null. The JSON Schema reader of Foxglove Studio and of Lichtblick
(``parseJsonSchema`` in their ``mcap-support``) takes a field's ``type`` only as one string and
refuses the whole channel for ``"type": ["number", "null"]``; so a floating-point field is
``{"$ref": "#/definitions/number_or_null", "type": "number"}`` in a draft-07 document. A JSON
Schema validator follows the ``$ref`` and ignores its siblings (draft-07's rule): number or
null; that reader ignores the ``$ref`` and sees a number, which it can plot.
"""

from __future__ import annotations

import importlib
import math
from typing import Any

from rosidl_parser import definition as idl

DRAFT = 'http://json-schema.org/draft-07/schema#'
NUMBER_OR_NULL = 'number_or_null'
NSEC_MAX = 999_999_999
INTEGER_RANGES = {
    'int8': (-2 ** 7, 2 ** 7 - 1), 'uint8': (0, 2 ** 8 - 1), 'octet': (0, 2 ** 8 - 1),
    'int16': (-2 ** 15, 2 ** 15 - 1), 'uint16': (0, 2 ** 16 - 1),
    'int32': (-2 ** 31, 2 ** 31 - 1), 'uint32': (0, 2 ** 32 - 1),
    'int64': (-2 ** 63, 2 ** 63 - 1), 'uint64': (0, 2 ** 64 - 1),
    # IDL's own names for the same widths
    'short': (-2 ** 15, 2 ** 15 - 1), 'unsigned short': (0, 2 ** 16 - 1),
    'long': (-2 ** 31, 2 ** 31 - 1), 'unsigned long': (0, 2 ** 32 - 1),
    'long long': (-2 ** 63, 2 ** 63 - 1), 'unsigned long long': (0, 2 ** 64 - 1)}


def to_plain(value: Any) -> Any:
    """The message (or field value) as JSON-ready Python values."""
    if _is_message(value):
        if _is_time(type(value)):
            return {'sec': int(value.sec), 'nsec': int(value.nanosec)}
        return {name: _plain_field(getattr(value, name), slot)
                for name, slot in zip(value.get_fields_and_field_types(), value.SLOT_TYPES)}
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


def _plain_field(value: Any, slot: idl.AbstractType) -> Any:
    # rclpy gives an octet as bytes of length one, and an octet sequence as a list of them
    if _is_octet(slot):
        return value[0]
    if isinstance(slot, idl.AbstractNestedType) and _is_octet(slot.value_type):
        return [v[0] if isinstance(v, bytes) else int(v) for v in value]
    return to_plain(value)


def _is_octet(slot: idl.AbstractType) -> bool:
    return isinstance(slot, idl.BasicType) and slot.typename == idl.OCTET_TYPE


def _is_message(value: Any) -> bool:
    return hasattr(value, 'get_fields_and_field_types') and hasattr(value, 'SLOT_TYPES')


def _is_time(msg_type: type) -> bool:
    """builtin_interfaces/Time or Duration (the only messages of exactly these fields)."""
    return set(msg_type.get_fields_and_field_types()) == {'sec', 'nanosec'}


# --- the schema of those values --------------------------------------------------------------

def type_name(msg_type: type) -> str:
    """The ROS name of a generated message type: ``tli_msgs/msg/Recognition``."""
    package, kind = msg_type.__module__.split('.')[:2]
    return f'{package}/{kind}/{msg_type.__name__}'


def number_schema() -> dict[str, Any]:
    """A floating-point value: a number, or null where it was not finite."""
    return {'$ref': f'#/definitions/{NUMBER_OR_NULL}', 'type': 'number'}


def object_schema(properties: dict[str, Any], required: tuple[str, ...] | None = None,
                  title: str | None = None) -> dict[str, Any]:
    """An object of exactly these properties (`required`: all of them unless given)."""
    schema: dict[str, Any] = {'type': 'object'}
    if title:
        schema['title'] = title
    schema.update(properties=properties,
                  required=list(properties if required is None else required),
                  additionalProperties=False)
    return schema


def array_schema(items: dict[str, Any], min_items: int | None = None,
                 max_items: int | None = None) -> dict[str, Any]:
    schema: dict[str, Any] = {'type': 'array', 'items': items}
    if min_items is not None:
        schema['minItems'] = min_items
    if max_items is not None:
        schema['maxItems'] = max_items
    return schema


def message_schema(msg_type: type) -> dict[str, Any]:
    """The schema of ``to_plain`` of a message of `msg_type`, to put into a document."""
    if _is_time(msg_type):
        low, high = INTEGER_RANGES['int32']
        return {'type': 'object', 'title': msg_type.__name__.lower(), 'properties': {
            'sec': {'type': 'integer', 'minimum': low, 'maximum': high},
            'nsec': {'type': 'integer', 'minimum': 0, 'maximum': NSEC_MAX}},
            'required': ['sec', 'nsec'], 'additionalProperties': False}
    fields = msg_type.get_fields_and_field_types()
    return object_schema({name: field_schema(slot)
                          for name, slot in zip(fields, msg_type.SLOT_TYPES)},
                         title=type_name(msg_type))


def field_schema(slot: idl.AbstractType) -> dict[str, Any]:
    """The schema of ``to_plain`` of a field of this rosidl type (a ``SLOT_TYPES`` entry)."""
    if isinstance(slot, idl.BasicType):
        name = slot.typename
        if name == idl.BOOLEAN_TYPE:
            return {'type': 'boolean'}
        if name in idl.FLOATING_POINT_TYPES:
            return number_schema()
        if name in INTEGER_RANGES:
            low, high = INTEGER_RANGES[name]
            return {'type': 'integer', 'minimum': low, 'maximum': high}
        if name in idl.CHARACTER_TYPES:     # rclpy: a str of one character
            return {'type': 'string', 'maxLength': 1}
        raise TypeError(f'no JSON Schema for the basic type {name!r}')
    if isinstance(slot, idl.AbstractGenericString):
        schema = {'type': 'string'}
        if slot.has_maximum_size():          # a bound in bytes is one in characters too
            schema['maxLength'] = slot.maximum_size
        return schema
    if isinstance(slot, idl.NamespacedType):
        module = importlib.import_module('.'.join(slot.namespaces))
        return message_schema(getattr(module, slot.name))
    if isinstance(slot, idl.Array):
        return array_schema(field_schema(slot.value_type), slot.size, slot.size)
    if isinstance(slot, idl.BoundedSequence):
        return array_schema(field_schema(slot.value_type), max_items=slot.maximum_size)
    if isinstance(slot, idl.UnboundedSequence):
        return array_schema(field_schema(slot.value_type))
    raise TypeError(f'no JSON Schema for {type(slot).__name__}')


def json_schema(schema: dict[str, Any] | type, title: str | None = None) -> dict[str, Any]:
    """A JSON Schema document (draft-07) of a message type's plain values, or of `schema`
    (put together from ``message_schema``, ``field_schema`` and the helpers above)."""
    if isinstance(schema, type):
        title = title or type_name(schema)
        schema = message_schema(schema)
    document = {'$schema': DRAFT, **schema}
    if title:
        document['title'] = title
    document['definitions'] = {NUMBER_OR_NULL: {'type': ['number', 'null']}}
    return document
