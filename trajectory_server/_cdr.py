"""ROS 2 CDR (XCDR1, as rmw serializes messages) read from the bytes: the one place that knows
its layout, for the recorder (which trims rclpy's padding off each message) and `check` (which
decodes the setpoints' fields straight from the bytes of many messages at once).

A serialized message is a 4-byte encapsulation header (byte 1: 0x01 little-endian, 0x00 big),
then the body: each primitive aligned to its own size (counted from the start of the body),
strings as a uint32 length (the NUL included) and their bytes, sequences as a uint32 count
and their items, fixed arrays as their items alone, and no alignment for the items of an empty
sequence. Offsets are bytes; the functions here take them into the whole message (the header
included) unless they say "body".
"""

import importlib
import struct

from rclpy.serialization import serialize_message
from rosidl_parser import definition

HEADER = 4
"""Bytes of the encapsulation header before the CDR body."""
LITTLE_ENDIAN = b"\x00\x01"
"""The first two bytes of a little-endian (CDR_LE) message."""
SIZES = {"boolean": 1, "octet": 1, "char": 1, "int8": 1, "uint8": 1, "int16": 2,
         "uint16": 2, "int32": 4, "uint32": 4, "float": 4, "int64": 8, "uint64": 8,
         "double": 8}
"""Bytes (and alignment) of each rosidl basic type."""
_U32 = {True: struct.Struct("<I").unpack_from, False: struct.Struct(">I").unpack_from}
_WALKERS = {}  # message class -> its walker


class CdrError(ValueError):
    """Bytes that are not a CDR message of the class, or a class it cannot walk."""


def aligned(offset, size):
    """The first body offset at or after `offset` (bytes into the body) aligned to `size`."""
    return (offset + size - 1) // size * size


def message_size(data, msg_class):
    """The exact length in bytes of the CDR encoding of a `msg_class` message at the start of
    `data` (its encapsulation header included), read from its length prefixes. CdrError if
    `data` is shorter."""
    return HEADER + _walk(data, msg_class, None)


def field_spans(data, msg_class):
    """Where each top-level field of the `msg_class` message in `data` lies: field name ->
    [(begin, end), ...], offsets into `data`, one span per value without the padding before it
    (rclpy leaves padding uninitialised): a nested message's values in order (a std_msgs/Header:
    stamp.sec, stamp.nanosec, frame_id), a string's length and bytes as one, a sequence's count
    then each item (a sequence of a basic type: all of its items as one span, empty when the
    count is 0). CdrError if `data` is shorter than its lengths say."""
    spans = {}
    offset = 0
    u32 = _U32[_little_endian(data)]
    for name, walk in zip(msg_class.get_fields_and_field_types(), _walker(msg_class).fields,
                          strict=True):
        spans[name] = []
        try:
            offset = walk(data, offset, u32, spans[name])
        except (struct.error, IndexError):
            raise _too_short(data, msg_class) from None
        spans[name] = [(HEADER + begin, HEADER + end) for begin, end in spans[name]]
    if HEADER + offset > len(data):
        raise _too_short(data, msg_class)
    return spans


def serialize(msg):
    """CDR bytes of a message, exactly as long as its CDR encoding (rclpy's padding cut off:
    rclpy pads after a trailing empty float64 sequence, JointState with effort=[], which
    rosbags rejects)."""
    data = serialize_message(msg)
    return data[:message_size(data, type(msg))]


def _little_endian(data):
    if len(data) < HEADER:
        raise CdrError(f"{len(data)} bytes are too few for a CDR encapsulation header")
    return data[1] & 1 == 1


def _too_short(data, msg_class):
    module = msg_class.__module__.split(".")[0]
    return CdrError(f"{module}/msg/{msg_class.__name__}: {len(data)} bytes are too few for "
                    f"the lengths they hold")


def _walk(data, msg_class, spans):
    """The body offset where the message ends; its value spans (body offsets) into `spans`."""
    try:
        end = _walker(msg_class)(data, 0, _U32[_little_endian(data)], spans)
    except (struct.error, IndexError):
        end = None
    if end is None or HEADER + end > len(data):
        raise _too_short(data, msg_class)
    return end


class _Walker:
    """(data, body offset, read_u32, spans or None) -> the body offset where a `msg_class`
    value that starts there ends, adding its value spans to `spans` unless None; `fields`:
    one such function per field. Built once per class."""

    def __init__(self, msg_class):
        self.fields = [_field_walker(slot) for slot in msg_class.SLOT_TYPES]

    def __call__(self, data, offset, u32, spans):
        for walk in self.fields:
            offset = walk(data, offset, u32, spans)
        return offset


def _walker(msg_class):
    if msg_class not in _WALKERS:
        _WALKERS[msg_class] = _Walker(msg_class)
    return _WALKERS[msg_class]


def _field_walker(slot):
    """The walker of one field of rosidl type `slot`."""
    if isinstance(slot, definition.BasicType):
        size = SIZES[slot.typename]

        def basic_end(data, offset, u32, spans):
            begin = aligned(offset, size)
            if spans is not None:
                spans.append((begin, begin + size))
            return begin + size
        return basic_end
    if isinstance(slot, definition.AbstractWString):
        raise CdrError("wstring fields are not supported")
    if isinstance(slot, definition.AbstractString):
        def string_end(data, offset, u32, spans):
            begin = aligned(offset, 4)
            end = begin + 4 + u32(data, HEADER + begin)[0]
            if spans is not None:
                spans.append((begin, end))
            return end
        return string_end
    if isinstance(slot, definition.NamespacedType):
        return _walker(getattr(importlib.import_module(".".join(slot.namespaces)), slot.name))
    fixed = None if isinstance(slot, definition.AbstractSequence) else slot.size
    item = slot.value_type
    if isinstance(item, definition.BasicType):
        size, item_end = SIZES[item.typename], None
    else:
        item_end = _field_walker(item)

    def items_end(data, offset, u32, spans):
        count = fixed
        if count is None:
            offset = aligned(offset, 4)
            count = u32(data, HEADER + offset)[0]
            if spans is not None:
                spans.append((offset, offset + 4))
            offset += 4
        if item_end is None:
            begin = aligned(offset, size) if count else offset
            if spans is not None:
                spans.append((begin, begin + size * count))
            return begin + size * count
        if count > len(data):  # each item takes a byte at least: a count no bytes can hold
            raise IndexError
        for _ in range(count):
            offset = item_end(data, offset, u32, spans)
        return offset
    return items_end
