"""ROS messages from YAML, as `ros2 topic pub` builds them, for users without the ROS CLI.

This follows rosidl_runtime_py.set_message_fields, but checks each value against its field type
and raises ValueError naming the field path, e.g. "points[0].time_from_start.sec: expected an
integer, got 1.5". Only the generated message classes are needed, no node.
"""

import array
import copy
import importlib
import math
import numbers
import re
import reprlib
from collections.abc import Mapping, Sequence

import numpy
import yaml
from rosidl_parser.definition import (
    AbstractGenericString, AbstractNestedType, Array, BoundedSequence, NamespacedType)

INTEGER_RANGES = {
    "int8": (-2**7, 2**7 - 1), "int16": (-2**15, 2**15 - 1),
    "int32": (-2**31, 2**31 - 1), "int64": (-2**63, 2**63 - 1),
    "uint8": (0, 2**8 - 1), "uint16": (0, 2**16 - 1),
    "uint32": (0, 2**32 - 1), "uint64": (0, 2**64 - 1),
    "octet": (0, 2**8 - 1),
}
FLOAT32_MAX = 3.402823466e+38  # the bound the generated float32 setters check


class _Loader(yaml.SafeLoader):
    """yaml.safe_load's loader that also reads 1e-3 and 1.0e3 as floats (YAML 1.1 wants 1.0e+3)."""


_Loader.add_implicit_resolver(
    "tag:yaml.org,2002:float",
    re.compile(r"^[-+]?(?:[0-9][0-9_]*(?:\.[0-9_]*)?|\.[0-9_]+)[eE][-+]?[0-9]+$"),
    list("-+.0123456789"))


def message_from_yaml(message_type, text: str):
    """Build a `message_type` message from YAML text in the form `ros2 topic pub` takes.

    The top level must be a mapping of field names to values; empty text gives a default message.
    """
    try:
        values = yaml.load(text, Loader=_Loader)
    except yaml.YAMLError as error:
        raise ValueError(f"invalid YAML: {error}") from None
    return fill_message(message_type(), {} if values is None else values)


def fill_message(message, values: dict):
    """Set the fields named in `values` and return `message`.

    As in set_message_fields, a mapping for a nested message replaces it with a new one built from
    defaults; top-level fields not named keep their values. On error nothing is set.
    """
    return _fill(message, values, path="")


def message_to_dict(message) -> dict:
    """The fields of `message`: nested messages as dicts, arrays as lists, octets as ints."""
    return {name: _plain(getattr(message, name), slot_type)
            for name, slot_type in _slot_types(message).items()}


def _fill(message, values, path):
    """Check and convert every value first, then set them on `message`."""
    if not isinstance(values, Mapping):
        raise _error(path, f"expected a mapping of {_type_name(type(message))} fields, "
                           f"got {_show(values)}")
    slot_types = _slot_types(message)
    converted = {}
    for name, value in values.items():
        field_path = f"{path}.{name}" if path else str(name)
        if name not in slot_types:
            raise _error(field_path, f"unknown field; {_type_name(type(message))} has "
                                     f"{', '.join(slot_types)}")
        converted[name] = _convert(value, slot_types[name], field_path)
    for name, value in converted.items():
        setattr(message, name, value)
    return message


def _convert(value, slot_type, path):
    """`value` as the field of rosidl type `slot_type` at `path` holds it."""
    if isinstance(slot_type, AbstractNestedType):
        return _convert_sequence(value, slot_type, path)
    if isinstance(slot_type, NamespacedType):
        message_class = getattr(importlib.import_module(".".join(slot_type.namespaces)),
                                slot_type.name)
        if type(value) is message_class:  # a message given as itself, as set_message_fields allows
            return copy.deepcopy(value)
        return _fill(message_class(), value, path)
    if isinstance(slot_type, AbstractGenericString):
        if not isinstance(value, str):
            raise _error(path, f"expected a string, got {_show(value)}")
        maximum_size = getattr(slot_type, "maximum_size", None)
        if maximum_size is not None and len(value) > maximum_size:
            raise _error(path, f"expected at most {maximum_size} characters, got {len(value)}")
        return value
    return _convert_basic(value, slot_type.typename, path)


def _convert_sequence(value, slot_type, path):
    """A list of converted items, its length checked against a fixed size or bound."""
    if isinstance(value, str) or not isinstance(value, (Sequence, numpy.ndarray)):
        raise _error(path, f"expected a list, got {_show(value)}")
    if isinstance(slot_type, Array) and len(value) != slot_type.size:
        raise _error(path, f"expected {slot_type.size} values, got {len(value)}")
    if isinstance(slot_type, BoundedSequence) and len(value) > slot_type.maximum_size:
        raise _error(path, f"expected at most {slot_type.maximum_size} values, got {len(value)}")
    return [_convert(item, slot_type.value_type, f"{path}[{index}]")
            for index, item in enumerate(value)]


def _convert_basic(value, typename, path):
    """A bool, float, int or octet (bytes of length 1) from `value`."""
    if typename == "boolean":
        if not isinstance(value, (bool, numpy.bool_)):
            raise _error(path, f"expected a boolean (true or false), got {_show(value)}")
        return bool(value)
    if typename in ("float", "double"):
        if isinstance(value, bool) or not isinstance(value, numbers.Real):
            raise _error(path, f"expected a number, got {_show(value)}")
        try:
            number = float(value)
        except OverflowError:
            raise _error(path, f"{value} is too large for a {typename}") from None
        if typename == "float" and math.isfinite(number) and abs(number) > FLOAT32_MAX:
            raise _error(path, f"{value} is outside the float32 range")
        return number
    if typename not in INTEGER_RANGES:
        raise _error(path, f"fields of type {typename} are not supported")
    if typename == "octet" and isinstance(value, bytes) and len(value) == 1:
        return value
    if isinstance(value, bool) or not isinstance(value, numbers.Integral):
        raise _error(path, f"expected an integer, got {_show(value)}")
    low, high = INTEGER_RANGES[typename]
    if not low <= value <= high:
        raise _error(path, f"{value} is outside the {typename} range [{low}, {high}]")
    return bytes([value]) if typename == "octet" else int(value)


def _plain(value, slot_type):
    """A field's value with messages as dicts, arrays as lists and octets as ints."""
    if isinstance(slot_type, AbstractNestedType):
        if isinstance(value, (array.array, numpy.ndarray)):
            return value.tolist()
        return [_plain(item, slot_type.value_type) for item in value]
    if isinstance(slot_type, NamespacedType):
        return message_to_dict(value)
    if getattr(slot_type, "typename", None) == "octet":
        return value[0]
    return value


def _slot_types(message):
    """Field name -> rosidl type, in field order."""
    return dict(zip(message.get_fields_and_field_types(), message.SLOT_TYPES))


def _type_name(message_class):
    """E.g. 'trajectory_msgs/msg/JointTrajectory'."""
    return "/".join(message_class.__module__.split(".")[:2] + [message_class.__name__])


def _show(value):
    """A short repr for error messages."""
    return reprlib.repr(value)


def _error(path, problem):
    return ValueError(f"{path}: {problem}" if path else problem)


# --- time fields: integer nanoseconds and seconds <-> builtin_interfaces Time and Duration ---

NS_PER_S = 1_000_000_000


def stamp_ns(stamp):
    """A Time (or Duration) message -> integer nanoseconds."""
    return stamp.sec * NS_PER_S + stamp.nanosec


def time_message(ns):
    """Integer nanoseconds -> builtin_interfaces/Time."""
    from builtin_interfaces.msg import Time
    return Time(sec=ns // NS_PER_S, nanosec=ns % NS_PER_S)


def duration_message(seconds):
    """Seconds -> builtin_interfaces/Duration, rounded to the nanosecond."""
    from builtin_interfaces.msg import Duration
    ns = round(seconds * 1e9)
    return Duration(sec=ns // NS_PER_S, nanosec=ns % NS_PER_S)


def duration_seconds(duration, field):
    """A Duration message -> seconds. A nanosec of 1e9 or more is not a normalised Duration
    (rclpy's own Duration refuses it): GoalRejected invalid_input, naming `field`."""
    if duration.nanosec >= NS_PER_S:
        from .errors import GoalRejected
        raise GoalRejected("invalid_input", f"{field}.nanosec: {duration.nanosec} is not below "
                                            f"{NS_PER_S} (carry whole seconds in sec)")
    return duration.sec + duration.nanosec * 1e-9


def key_values(status):
    """A DiagnosticStatus's key-value pairs as a dict."""
    return {kv.key: kv.value for kv in status.values}
