"""Record ROS messages to MCAP files that rosbag2 (`ros2 bag play/info`), Foxglove and the
`rosbags` library open, and read them back, also when the file was cut off by kill -9.

The file is what rosbag2's MCAP storage writes: profile ``ros2``; one schema per message type,
named ``pkg/msg/Type``, encoding ``ros2msg``, holding the full .msg text with its dependencies;
channels with message encoding ``cdr`` and the ``offered_qos_profiles`` metadata (YAML, every key
as rosbag2 Jazzy writes it); zstd-compressed chunks, a summary with statistics and chunk indexes.
On top of that, one metadata record named ``trajectory_server`` holds the node's parameters
(name -> YAML text), so a recording can be checked without anything else.

Messages are serialized with rclpy and trimmed to their exact CDR size: rclpy appends padding
after a trailing empty float64 sequence (JointState with ``effort=[]``), which rosbags rejects.

Writing happens in a process of the recorder's, fed through a pipe, so `Recorder.write` never
blocks the caller and the writing never holds its GIL. A chunk is closed at most CHUNK_PERIOD
after its first message, by the wall clock or by log time, so after a kill -9 of both processes
everything but the last fraction of a second stays readable by a streaming reader such as
`read_recording` (indexed readers need the summary of a closed file); after a kill -9 of the
caller alone, the writer closes the file complete.
Times are integer nanoseconds.
"""

import datetime
import importlib
import io
import json
import math
import os
import pathlib
import queue
import re
import select
import signal
import struct
import subprocess
import sys
import threading
import time
import zlib
from dataclasses import dataclass, field
from typing import NamedTuple

import lz4.frame
import numpy as np
import yaml
import zstandard
from mcap.data_stream import ReadDataStream
from mcap.opcode import Opcode
from mcap.records import Channel, Chunk, Header, Metadata, Schema
from mcap.writer import CompressionType, Writer
from rclpy.serialization import deserialize_message, serialize_message
from rosidl_parser import definition

from . import __version__

METADATA_NAME = "trajectory_server"
"""Name of the MCAP metadata record that holds the parameters."""
CHUNK_PERIOD = 0.5
"""Seconds: the longest a chunk stays open, by the wall clock and by log time."""
WRITE_BATCH_PERIOD = 0.02
"""Seconds the thread that feeds the writer process waits once it has drained the queue, so that
at 1 kHz it wakes ~50 times a second with a batch, rather than once per message."""
CLOSE_TIMEOUT = 10.0
"""Seconds `Recorder.close` waits for the writer process to finish the file."""
CHUNK_SIZE = 768 * 1024
"""Bytes (uncompressed): a chunk is also closed when it grows past this (rosbag2's default)."""
MCAP_MAGIC = b"\x89MCAP0\r\n"
DEFINITION_SEPARATOR = "=" * 80
PRIMITIVE_TYPES = {"bool", "byte", "char", "float32", "float64", "int8", "uint8", "int16",
                   "uint16", "int32", "uint32", "int64", "uint64", "string", "wstring"}
_CDR_SIZES = {"boolean": 1, "octet": 1, "char": 1, "int8": 1, "uint8": 1, "int16": 2,
              "uint16": 2, "int32": 4, "uint32": 4, "float": 4, "int64": 8, "uint64": 8,
              "double": 8}
_CDR_HEADER = 4  # the encapsulation header before the CDR body, bytes
_DURATION_INFINITE = {"sec": 9223372036, "nsec": 854775807}  # RMW_DURATION_INFINITE


class RecordingError(ValueError):
    """A file that cannot be read as a recording, or a message type that cannot be recorded."""


# --- message definitions -----------------------------------------------------------------------

def type_name(msg_type):
    """The ROS type name of a generated message class: 'sensor_msgs/msg/JointState'."""
    return f"{msg_type.__module__.split('.')[0]}/msg/{msg_type.__name__}"


def _msg_file(package, name):
    """The .msg file of package/name: from the ament index when it knows the package, else
    under sys.prefix/share (the pip wheels)."""
    try:
        from ament_index_python.packages import get_package_share_directory
        share = pathlib.Path(get_package_share_directory(package))
    except (ImportError, LookupError, OSError, ValueError):  # not installed, not indexed
        share = pathlib.Path(sys.prefix) / "share" / package
    path = share / "msg" / f"{name}.msg"
    if not path.is_file():
        path = pathlib.Path(sys.prefix) / "share" / package / "msg" / f"{name}.msg"
    if not path.is_file():
        raise RecordingError(f"no message definition for {package}/msg/{name} (looked for "
                             f"{path})")
    return path.read_text()


def _dependencies(text, package):
    """The non-primitive field types of a .msg text as sorted 'pkg/Type' names (nested arrays,
    bounded sequences and bounded strings included; constants are primitive)."""
    found = set()
    for line in text.splitlines():
        words = line.split("#", 1)[0].split()
        if len(words) < 2:
            continue
        base = re.match(r"[A-Za-z0-9_/]*", words[0]).group()
        if not base or base in PRIMITIVE_TYPES:
            continue
        parts = base.split("/")
        found.add(f"{package}/{base}" if len(parts) == 1 else f"{parts[0]}/{parts[-1]}")
    return sorted(found)


def message_definition(msg_type):
    """The full ros2msg text of a message class, as rosbag2 stores it: the type's .msg text,
    then each dependency (depth first, each once) after a line of 80 '=' and 'MSG: pkg/Type'."""
    package, _, name = type_name(msg_type).split("/")
    seen = set()

    def expand(package, name):
        text = _msg_file(package, name)
        for dependency in _dependencies(text, package):
            if dependency not in seen:
                seen.add(dependency)
                text += f"\n{DEFINITION_SEPARATOR}\nMSG: {dependency}\n"
                text += expand(*dependency.split("/"))
        return text

    return expand(package, name)


# --- CDR ---------------------------------------------------------------------------------------

def _align(offset, size):
    return (offset + size - 1) // size * size


def _cdr_end(msg, offset):
    """The offset (bytes into the CDR body) where the serialized `msg` starting at `offset`
    ends: ROS 2 CDR (XCDR1) with each primitive aligned to its size, strings and sequences
    prefixed by a 4-byte length, and no alignment for the items of an empty sequence."""
    for name, slot in zip(msg.get_fields_and_field_types(), type(msg).SLOT_TYPES):
        offset = _field_end(getattr(msg, name), slot, offset)
    return offset


def _field_end(value, slot, offset):
    if isinstance(slot, definition.BasicType):
        size = _CDR_SIZES[slot.typename]
        return _align(offset, size) + size
    if isinstance(slot, definition.AbstractWString):
        raise RecordingError("wstring fields are not supported")
    if isinstance(slot, definition.AbstractString):
        return _align(offset, 4) + 4 + len(value.encode()) + 1
    if isinstance(slot, definition.NamespacedType):
        return _cdr_end(value, offset)
    if isinstance(slot, definition.AbstractSequence):
        offset = _align(offset, 4) + 4
    item = slot.value_type
    if isinstance(item, definition.BasicType):
        if len(value):
            size = _CDR_SIZES[item.typename]
            offset = _align(offset, size) + size * len(value)
        return offset
    for element in value:
        offset = _field_end(element, item, offset)
    return offset


def _exact(data, msg):
    """`data`, rclpy's CDR bytes of `msg`, cut to the exact length of its CDR encoding."""
    size = _CDR_HEADER + _cdr_end(msg, 0)
    if size > len(data):
        raise RecordingError(f"{type_name(type(msg))}: computed CDR size {size} exceeds rclpy's "
                             f"{len(data)} bytes")
    return data[:size]


def serialize(msg):
    """CDR bytes of a message, exactly as long as its CDR encoding (rclpy's padding cut off)."""
    return _exact(serialize_message(msg), msg)


# --- QoS and parameters ------------------------------------------------------------------------

def _duration(value):
    """A QoS duration as rosbag2 writes it; rmw's default (0) is reported as infinite."""
    ns = value.nanoseconds
    return dict(_DURATION_INFINITE) if ns == 0 else {"sec": ns // 10**9, "nsec": ns % 10**9}


def qos_yaml(qos):
    """`offered_qos_profiles` for one rclpy QoSProfile: a YAML list with one complete entry,
    policies by name, as rosbag2 (Jazzy, metadata version 9) writes them."""
    entry = {"history": qos.history.name.lower(), "depth": int(qos.depth),
             "reliability": qos.reliability.name.lower(),
             "durability": qos.durability.name.lower(),
             "deadline": _duration(qos.deadline), "lifespan": _duration(qos.lifespan),
             "liveliness": qos.liveliness.name.lower(),
             "liveliness_lease_duration": _duration(qos.liveliness_lease_duration),
             "avoid_ros_namespace_conventions": bool(qos.avoid_ros_namespace_conventions)}
    return yaml.safe_dump([entry], sort_keys=False, default_flow_style=False)


def parameter_yaml(value):
    """A parameter value as one line of YAML: [2.175, 2.175], 100.0, quintic, true, null."""
    if hasattr(value, "tolist"):  # numpy arrays and scalars
        value = value.tolist()
    if isinstance(value, tuple):
        value = list(value)
    text = yaml.safe_dump(value, default_flow_style=True, width=math.inf)
    return text.removesuffix("\n...\n").strip()


# --- writing -----------------------------------------------------------------------------------

def _timestamp_name():
    now = datetime.datetime.now(datetime.timezone.utc)
    return f"trajectory_server_{now:%Y%m%dT%H%M%S}.{now.microsecond // 1000:03d}Z.mcap"


def default_path():
    """runs/trajectory_server_<UTC timestamp>.mcap, relative to the working directory."""
    return pathlib.Path("runs") / _timestamp_name()


class Recorder:
    """Writes messages to an MCAP file from a writer process of its own.

    `path`: the file to write (it must not exist yet: a recording is never overwritten), or an
    existing directory (or a path ending in '/') to create trajectory_server_<UTC timestamp>.mcap
    in; missing parent directories are created. `parameters`: name -> Python value, stored as the
    `trajectory_server` metadata record. `on_error(exc)` is called once, from a thread of the
    recorder's (from the constructor if the writer process cannot start), if opening or writing
    the file fails (not writable, disk full); recording then stops and later writes are dropped.
    Nothing raises into the caller for such errors.

    `write` only queues. A thread of the caller's hands the queue to the writer process in
    batches through a pipe; the process trims, frames, compresses and writes, so none of that
    holds the caller's GIL (at 1 kHz it would delay the setpoint thread). The writer ignores
    SIGINT and SIGTERM and closes the file complete when the recorder is closed, or when the
    caller dies (its end of the pipe closes, e.g. on kill -9).
    """

    def __init__(self, path, parameters, on_error=None):
        path = pathlib.Path(path)
        if path.is_dir() or str(path).endswith(("/", "\\")):
            path = path / _timestamp_name()
        self.path = path
        self.error = None  # the exception that stopped the recording, if any
        self._on_error = on_error
        self._channels = {}  # topic -> channel number in the frames
        self._queue = queue.SimpleQueue()
        self._accepting = True
        self._failed = threading.Lock()
        self._threads = []
        try:
            self._process = subprocess.Popen(
                [sys.executable, "-c", "from trajectory_server.recording import writer_process; "
                                       "writer_process()"],
                stdin=subprocess.PIPE, stdout=subprocess.PIPE)
        except OSError as error:  # no process to write with: recording stops, the caller not
            self._fail(error)
            return
        self._queue.put(_frame(_OPEN, json.dumps({
            "path": str(path), "library": f"trajectory_server/{__version__}",
            "metadata": {name: parameter_yaml(value)
                         for name, value in parameters.items()}}).encode()))
        self._threads = [threading.Thread(target=target, name=f"trajectory_server-recorder-{n}",
                                          daemon=True)
                         for n, target in (("feed", self._feed), ("watch", self._watch))]
        for thread in self._threads:
            thread.start()

    def add_topic(self, topic, msg_type, qos):
        """Register a channel for `topic` with messages of class `msg_type` (e.g.
        sensor_msgs.msg.JointState) offered with the rclpy QoSProfile `qos`. Raises
        RecordingError if the type's .msg definition cannot be found, ValueError if the topic
        was added before."""
        if topic in self._channels:
            raise ValueError(f"topic {topic!r} was already added to the recorder")
        definition_text = message_definition(msg_type)
        self._channels[topic] = len(self._channels)
        self._queue.put(_frame(_TOPIC, json.dumps({
            "topic": topic, "type": type_name(msg_type), "definition": definition_text,
            "qos": qos_yaml(qos)}).encode()))

    def write(self, topic, msg, log_time_ns, publish_time_ns):
        """Queue `msg` on a registered topic: a message (not to be modified afterwards) or its
        CDR bytes as rclpy serializes them; never blocks. Times: integer nanoseconds."""
        if not self._accepting:
            return
        channel = self._channels.get(topic)
        if channel is None:
            raise KeyError(f"topic {topic!r} was not added to the recorder")
        data = msg if isinstance(msg, bytes) else serialize_message(msg)
        self._queue.put(_frame(_MESSAGE, _MESSAGE_FRAME.pack(
            channel, int(log_time_ns), int(publish_time_ns)) + data))

    def close(self):
        """Write what is queued, then the summary and footer, and close the file; a writer
        process that has not finished CLOSE_TIMEOUT later is killed (and that is an error)."""
        if self._accepting:
            self._accepting = False
            self._queue.put(_CLOSE)
        deadline = time.monotonic() + CLOSE_TIMEOUT
        for thread in self._threads:
            thread.join(max(0.0, deadline - time.monotonic()))
        if any(thread.is_alive() for thread in self._threads):
            self._fail(RecordingError(f"the recording process did not finish the file within "
                                      f"{CLOSE_TIMEOUT:g} s; it was stopped"))
            self._process.kill()
            for thread in self._threads:
                thread.join()

    def __enter__(self):
        return self

    def __exit__(self, *exc_info):
        self.close()

    def _feed(self):
        """Hand the queue to the writer process in batches, WRITE_BATCH_PERIOD apart."""
        pipe = self._process.stdin
        try:
            while True:
                frames = [self._queue.get()]
                while not self._queue.empty():
                    frames.append(self._queue.get())
                closing = _CLOSE in frames
                pipe.write(b"".join(frames[:frames.index(_CLOSE)] if closing else frames))
                pipe.flush()
                if closing:
                    break
                time.sleep(WRITE_BATCH_PERIOD)
        except OSError:  # the writer process has ended: _watch says why
            pass
        finally:
            try:
                pipe.close()
            except OSError:
                pass

    def _watch(self):
        """Follow the writer process: an error it reports, or its unexpected end."""
        for line in self._process.stdout:
            event = json.loads(line)
            if "error" in event:
                self._fail(_rebuilt_error(event["error"]))
        code = self._process.wait()
        if code:
            self._fail(RecordingError(f"the recording process ended with exit code {code}"))

    def _fail(self, error):
        with self._failed:
            if self.error is not None:
                return
            self._accepting = False
            self.error = error
        if self._on_error is not None:
            self._on_error(error)


_OPEN, _TOPIC, _MESSAGE = 1, 2, 3
_FRAME = struct.Struct("<BI")               # kind, payload length
_MESSAGE_FRAME = struct.Struct("<HQQ")      # channel number, log time, publish time
_CLOSE = object()


def _frame(kind, payload):
    return _FRAME.pack(kind, len(payload)) + payload


def _error_fields(exc):
    if isinstance(exc, OSError) and exc.errno is not None:
        return {"errno": exc.errno, "strerror": exc.strerror, "filename": exc.filename}
    return {"message": str(exc)}


def _rebuilt_error(fields):
    """The writer process's exception, as it reported it: an OSError (of the subclass its
    errno gives, e.g. FileExistsError) or a RecordingError."""
    if "errno" in fields:
        return OSError(fields["errno"], fields["strerror"], fields["filename"])
    return RecordingError(fields["message"])


class _Frames:
    """The frames on a pipe: next(timeout) gives (kind, payload), None on timeout, or raises
    EOFError when the pipe is closed."""

    def __init__(self, fd):
        self.fd, self.buffer = fd, bytearray()

    def next(self, timeout):
        while True:
            if len(self.buffer) >= _FRAME.size:
                kind, length = _FRAME.unpack_from(self.buffer)
                end = _FRAME.size + length
                if len(self.buffer) >= end:
                    payload = bytes(self.buffer[_FRAME.size:end])
                    del self.buffer[:end]
                    return kind, payload
            if not select.select([self.fd], [], [], timeout)[0]:
                return None
            data = os.read(self.fd, 1 << 16)
            if not data:
                raise EOFError
            self.buffer += data


def writer_process():
    """The writer process's main: frames from stdin, events (one JSON line each) to stdout."""
    signal.signal(signal.SIGINT, signal.SIG_IGN)  # the node closes us, or its pipe does
    signal.signal(signal.SIGTERM, signal.SIG_IGN)
    frames = _Frames(sys.stdin.fileno())
    stream = None
    try:
        _, payload = frames.next(None)
        opening = json.loads(payload)
        path = pathlib.Path(opening["path"])
        path.parent.mkdir(parents=True, exist_ok=True)
        stream = open(path, "xb")
        writer = Writer(stream, chunk_size=CHUNK_SIZE, compression=CompressionType.ZSTD)
        writer.start(profile="ros2", library=opening["library"])
        writer.add_metadata(METADATA_NAME, opening["metadata"])
        writer.flush()
        _write_frames(frames, writer)
        writer.finish()
        stream.close()
    except Exception as exc:  # any failure stops the recording, never the node
        print(json.dumps({"error": _error_fields(exc)}), flush=True)
        if stream is not None:
            try:
                stream.close()
            except OSError:
                pass


def _write_frames(frames, writer):
    """Topics and messages until the pipe closes; a chunk is closed CHUNK_PERIOD after its first
    message, by the wall clock or by log time."""
    channels = {}  # channel number -> (MCAP channel id, message class)
    schemas = {}   # type name -> schema id
    opened = None  # (monotonic seconds, log time ns) of the open chunk's first message
    while True:
        timeout = None if opened is None else max(
            0.0, opened[0] + CHUNK_PERIOD - time.monotonic())
        try:
            frame = frames.next(timeout)
        except EOFError:
            return
        log_time = None
        if frame is not None and frame[0] == _TOPIC:
            topic = json.loads(frame[1])
            if topic["type"] not in schemas:
                schemas[topic["type"]] = writer.register_schema(
                    topic["type"], "ros2msg", topic["definition"].encode())
            channels[len(channels)] = (writer.register_channel(
                topic["topic"], "cdr", schemas[topic["type"]],
                {"offered_qos_profiles": topic["qos"]}), message_class(topic["type"]))
        elif frame is not None:
            number, log_time, publish_time = _MESSAGE_FRAME.unpack_from(frame[1])
            channel, cls = channels[number]
            data = frame[1][_MESSAGE_FRAME.size:]
            writer.add_message(channel, log_time, _exact(data, deserialize_message(data, cls)),
                               publish_time)
            if opened is None:
                opened = (time.monotonic(), log_time)
        if opened is not None and (
                time.monotonic() - opened[0] >= CHUNK_PERIOD
                or (log_time is not None and log_time - opened[1] >= CHUNK_PERIOD * 1e9)):
            writer.flush()
            opened = None


# --- reading -----------------------------------------------------------------------------------


class RecordedMessage:
    """One message as recorded: `topic`, `type` ('pkg/msg/Type'), `log_time` and
    `publish_time` (ns), `data` (CDR bytes) and `message`, decoded into the generated class on
    first use (RecordingError if it does not decode)."""

    __slots__ = ("topic", "type", "log_time", "publish_time", "data", "_class", "_message")

    def __init__(self, topic, type, log_time, publish_time, data, message_class):
        self.topic, self.type = topic, type
        self.log_time, self.publish_time = log_time, publish_time
        self.data, self._class, self._message = data, message_class, None

    @property
    def message(self):
        if self._message is None:
            try:
                self._message = deserialize_message(self.data, self._class)
            except Exception as exc:  # rclpy raises its own error types for bad CDR
                raise RecordingError(f"the message on {self.topic} at log time {self.log_time} "
                                     f"ns does not decode as {self.type}: {exc}") from None
        return self._message


class Block(NamedTuple):
    """Consecutive messages of one channel and one size, as columns: `log_time` and
    `publish_time`, (n,) int64 ns, and `data`, (n, size) uint8, one message's CDR bytes a row."""
    topic: str
    type: str
    message_class: type
    log_time: np.ndarray
    publish_time: np.ndarray
    data: np.ndarray

    def message(self, i):
        """Row i as a RecordedMessage."""
        return RecordedMessage(self.topic, self.type, int(self.log_time[i]),
                               int(self.publish_time[i]), self.data[i].tobytes(),
                               self.message_class)


@dataclass
class Table:
    """The messages on the topics ending with one suffix, in file order, as Blocks."""
    blocks: list = field(default_factory=list)

    def __len__(self):
        return sum(len(block.data) for block in self.blocks)

    @property
    def log_time(self):
        """(K,) int64 ns."""
        return self._column("log_time")

    @property
    def publish_time(self):
        """(K,) int64 ns."""
        return self._column("publish_time")

    def messages(self):
        """Every message as a RecordedMessage (one Python object each: slow for many)."""
        return [block.message(i) for block in self.blocks for i in range(len(block.data))]

    def _column(self, name):
        return np.concatenate([np.empty(0, np.int64)] + [getattr(b, name) for b in self.blocks])


@dataclass
class Recording:
    path: pathlib.Path
    parameters: dict                 # the trajectory_server metadata as Python values
    topics: dict                     # topic -> 'pkg/msg/Type', every channel in the file
    messages: list                   # RecordedMessage, in file order (tabled topics left out)
    truncated: bool                  # the file ends before its footer (cut off, e.g. kill -9)
    profile: str = ""
    undecoded: dict = field(default_factory=dict)  # topic -> type of channels not decoded
    tables: dict = field(default_factory=dict)     # suffix -> Table, for read_recording's tables

    def on(self, suffix):
        """The messages whose topic ends with `suffix` (e.g. '/joint_setpoints')."""
        return [m for m in self.messages if m.topic.endswith(suffix)]


def message_class(name):
    """The generated class for 'pkg/msg/Type', or None if it is not installed."""
    parts = name.split("/")
    if len(parts) != 3 or parts[1] != "msg":
        return None
    try:
        return getattr(importlib.import_module(f"{parts[0]}.msg"), parts[2])
    except (ImportError, AttributeError):
        return None


_RECORD_HEAD = struct.Struct("<BQ")       # opcode, body length
_MESSAGE_HEAD = struct.Struct("<HIQQ")    # channel id, sequence, log time, publish time
_ROW_KEY = _RECORD_HEAD.size + 2          # opcode, length, channel id: one block's rows share it
_LOG_TIME = _RECORD_HEAD.size + 6         # offsets into a message record
_PUBLISH_TIME = _LOG_TIME + 8
_DATA = _RECORD_HEAD.size + _MESSAGE_HEAD.size


def _records(file, size):
    """(opcode, body) of each complete record after the magic, up to and including the footer;
    stops early at a record that the file cuts short."""
    while True:
        head = file.read(_RECORD_HEAD.size)
        if len(head) < _RECORD_HEAD.size:
            return
        opcode, length = _RECORD_HEAD.unpack(head)
        if length > size - file.tell():
            return
        yield opcode, file.read(length)
        if opcode == Opcode.FOOTER:
            return


def _run_length(rows):
    """How many of the (n, stride) uint8 rows, from the first on, begin with the first's
    opcode, length and channel id: after a message record of `stride` bytes, each of those is
    the next record, a message of the same channel and size."""
    keys, count, window = rows[:, :_ROW_KEY], 1, 64
    while count < len(rows):
        same = (keys[count:count + window] == keys[0]).all(axis=1)
        if not same.all():
            return count + int(np.argmin(same))
        count, window = count + window, window * 4
    return len(rows)


def _times(rows, offset):
    """The little-endian 8-byte times at `offset` in each row, as (n,) int64 ns."""
    return np.ascontiguousarray(rows[:, offset:offset + 8]).view("<i8")[:, 0]


_READERS = {Opcode.HEADER: Header.read, Opcode.SCHEMA: Schema.read, Opcode.CHANNEL: Channel.read,
            Opcode.METADATA: Metadata.read}


class _Channel(NamedTuple):
    topic: str
    type: str
    message_class: type
    table: Table  # where its messages go, or None: to Recording.messages


class _Reader:
    """Adds the contents of MCAP records to a Recording; `topics`: suffixes to keep (None:
    all); the recording's tables: suffixes to read into Tables."""

    def __init__(self, recording, topics):
        self.recording = recording
        self.topics = None if topics is None else tuple(topics)
        self.schemas = {}   # id -> Schema
        self.channels = {}  # id -> _Channel, or None for a channel left out
        self.zstd = zstandard.ZstdDecompressor()

    def record(self, opcode, body):
        if opcode == Opcode.CHUNK:
            self.chunk(self.decompress(Chunk.read(ReadDataStream(io.BytesIO(body)))))
        elif opcode == Opcode.MESSAGE:  # outside a chunk: read as a chunk of this one record
            self.chunk(_RECORD_HEAD.pack(opcode, len(body)) + body)
        elif opcode in _READERS:
            self.collect(_READERS[opcode](ReadDataStream(io.BytesIO(body))))

    def decompress(self, chunk):
        if chunk.compression == "zstd":
            data = self.zstd.decompress(chunk.data, max_output_size=chunk.uncompressed_size)
        elif chunk.compression == "lz4":
            data = lz4.frame.decompress(chunk.data)
        elif chunk.compression == "":
            data = chunk.data
        else:
            raise RecordingError(f"unsupported chunk compression {chunk.compression!r}")
        if chunk.uncompressed_crc and zlib.crc32(data) != chunk.uncompressed_crc:
            raise RecordingError("chunk CRC mismatch")
        return data

    def chunk(self, data):
        """The records of a decompressed chunk (messages parsed in place, for speed)."""
        position, end = 0, len(data)
        while position < end:
            opcode, length = _RECORD_HEAD.unpack_from(data, position)
            stop = position + _RECORD_HEAD.size + length
            if stop > end:
                raise RecordingError(f"a record (opcode {opcode:#04x}) at byte {position} of "
                                     f"its chunk runs past the chunk's end")
            if opcode == Opcode.MESSAGE:
                stop = self.message(data, position, stop)
            else:
                self.record(opcode, data[position + _RECORD_HEAD.size:stop])
            position = stop

    def message(self, data, position, stop):
        """Read the message record from `position` to `stop` and, on a tabled channel, the
        records after it of the same channel and size, as one Block; where the next record
        begins."""
        channel_id, _, log_time, publish_time = _MESSAGE_HEAD.unpack_from(
            data, position + _RECORD_HEAD.size)
        if channel_id not in self.channels:
            raise RecordingError(f"a message on channel {channel_id}, which no channel record "
                                 f"defines")
        channel = self.channels[channel_id]
        if channel is None:
            return stop
        if channel.table is None:
            self.recording.messages.append(RecordedMessage(
                channel.topic, channel.type, log_time, publish_time,
                data[position + _DATA:stop], channel.message_class))
            return stop
        stride = stop - position
        rows = np.frombuffer(data, np.uint8, (len(data) - position) // stride * stride,
                             position).reshape(-1, stride)
        rows = rows[:_run_length(rows)]
        channel.table.blocks.append(Block(
            channel.topic, channel.type, channel.message_class, _times(rows, _LOG_TIME),
            _times(rows, _PUBLISH_TIME), rows[:, _DATA:]))
        return position + rows.size

    def collect(self, record):
        """Add a header, schema, channel or metadata record."""
        recording = self.recording
        if isinstance(record, Header):
            recording.profile = record.profile
        elif isinstance(record, Schema):
            self.schemas[record.id] = record
        elif isinstance(record, Channel):
            schema = self.schemas.get(record.schema_id)
            name = schema.name if schema else ""
            recording.topics[record.topic] = name
            cls = message_class(name) if record.message_encoding == "cdr" else None
            if cls is None:
                recording.undecoded[record.topic] = name
            table = next((table for suffix, table in recording.tables.items()
                          if record.topic.endswith(suffix)), None)
            wanted = (table is not None or self.topics is None
                      or record.topic.endswith(self.topics))
            self.channels[record.id] = _Channel(record.topic, name, cls, table) \
                if cls and wanted else None
        elif isinstance(record, Metadata) and record.name == METADATA_NAME:
            recording.parameters = {key: yaml.safe_load(text)
                                    for key, text in record.metadata.items()}


def read_recording(path, topics=None, tables=()):
    """Read a recording front to back (no index needed), up to its last complete record.

    `topics`: topic suffixes to keep messages of (None: all). Each RecordedMessage decodes into
    its generated message class on first use of `.message`; channels whose type is not
    installed, or not CDR, are listed in `undecoded` and their messages left out. `tables`:
    topic suffixes whose messages are read as columns, into `tables[suffix]` (a Table), instead
    of into `messages`. `truncated` is set when the file ends before its footer (as after
    kill -9: everything up to the last complete chunk is read). Raises RecordingError for a file
    that is not MCAP, or a record that is complete but does not parse (a damaged file).
    """
    path = pathlib.Path(path)
    with open(path, "rb") as file:
        size = os.fstat(file.fileno()).st_size
        if file.read(len(MCAP_MAGIC)) != MCAP_MAGIC:
            raise RecordingError(f"{path}: not an MCAP file (it does not start with the MCAP "
                                 f"magic bytes)")
        recording = Recording(path, {}, {}, [], truncated=True,
                              tables={suffix: Table() for suffix in tables})
        reader = _Reader(recording, topics)
        footer = False
        for opcode, body in _records(file, size):
            try:
                reader.record(opcode, body)
            except Exception as exc:  # mcap, zstd, lz4 and struct each raise their own types
                offset = file.tell() - len(body) - _RECORD_HEAD.size
                raise RecordingError(f"{path}: damaged record (opcode {opcode:#04x}) at byte "
                                     f"{offset}: {exc}") from None
            footer = opcode == Opcode.FOOTER
        recording.truncated = not (footer and file.read(len(MCAP_MAGIC)) == MCAP_MAGIC)
    return recording
