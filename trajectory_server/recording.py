"""Record ROS messages to MCAP files that rosbag2 (`ros2 bag play/info`), Foxglove and the
`rosbags` library open, and read them back, also when the file was cut off by kill -9.

The file is what rosbag2's MCAP storage writes: profile ``ros2``; one schema per message type,
named ``pkg/msg/Type``, encoding ``ros2msg``, holding the full .msg text with its dependencies;
channels with message encoding ``cdr`` and the ``offered_qos_profiles`` metadata (YAML, every key
as rosbag2 Jazzy writes it); zstd-compressed chunks, a summary with statistics and chunk indexes.
On top of that, one metadata record named ``trajectory_server`` holds the node's parameters
(name -> YAML text), so a recording can be checked without anything else, and the last record
of the data, ``trajectory_server_recording``, says how many messages were written and how many
the recorder dropped.

Messages are serialized with rclpy and trimmed to their exact CDR size, read from the length
prefixes in the bytes: rclpy appends padding after a trailing empty float64 sequence (JointState
with ``effort=[]``), which rosbags rejects.

Writing happens in a process of the recorder's, fed through a pipe, so `Recorder.write` never
blocks the caller and the writing never holds its GIL. A chunk is closed at most CHUNK_PERIOD
after its first message, by the wall clock or by log time, so after a kill -9 of both processes
everything but the last fraction of a second stays readable by a streaming reader such as
`read_recording` (indexed readers need the summary of a closed file); after a kill -9 of the
caller alone, the writer closes the file complete. Closing never hangs and loses nothing
silently (Recorder.close, Recorder.lost).

Reading tells a file cut off (no footer at its end: truncated, read to its last complete
record) from a damaged one (DamagedRecording, with the byte offset).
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
import tempfile
import threading
import time
import traceback
import zlib
from dataclasses import dataclass, field
from typing import NamedTuple

import lz4.frame
import numpy as np
import yaml
import zstandard
from mcap.data_stream import ReadDataStream
from mcap.opcode import Opcode
from mcap.records import Channel, Chunk, Header, Metadata, Schema, Statistics
from mcap.stream_reader import get_chunk_data_stream
from mcap.writer import CompressionType, Writer
from rclpy.serialization import deserialize_message, serialize_message
from rosidl_parser import definition

from . import __version__

METADATA_NAME = "trajectory_server"
"""Name of the MCAP metadata record that holds the parameters."""
CLOSING_METADATA = "trajectory_server_recording"
"""Name of the metadata record the writer adds last: `messages` (in the file), `dropped` (by
the recorder, its queue full; "unknown" if it was not closed), `closed` ("true", or "false"
when the caller ended without closing, e.g. kill -9)."""
CHUNK_PERIOD = 0.5
"""Seconds: the longest a chunk stays open, by the wall clock and by log time."""
WRITE_BATCH_PERIOD = 0.02
"""Seconds the thread that feeds the writer process waits once it has drained the queue, so that
at 1 kHz it wakes ~50 times a second with a batch, rather than once per message."""
CLOSE_STALL_TIMEOUT = 5.0
"""Seconds without progress of the writer process after which `Recorder.close` gives up."""
START_TIMEOUT = 20.0
"""Seconds from a Recorder's creation that close allows a writer process which has not opened
its file yet (start-up imports on a loaded machine)."""
EXIT_WAIT = 0.5
"""Seconds close waits for the writer process to end once recording has failed."""
KILL_WAIT = 0.25
"""Seconds close waits for a killed writer process, and for the feeding thread, to end."""
CLOSE_POLL = 0.05
"""Seconds between close's looks at the writer's progress."""
MAX_BACKLOG = 256 * 1024 * 1024
"""Bytes of messages queued for the writer process at most (at 1 kHz, ~15 minutes of a
stalled writer); beyond, messages are dropped and counted."""
FEED_BATCH = 1024 * 1024
"""Bytes the feeding thread joins into one batch at most."""
PIPE_PIECE = 64 * 1024
"""Bytes per write to the pipe: each one written is a sign of progress."""
CHUNK_SIZE = 768 * 1024
"""Bytes (uncompressed): a chunk is also closed when it grows past this (rosbag2's default)."""
MAX_CHUNK_BYTES = 1 << 30
"""Bytes: the largest uncompressed chunk read (rosbag2 and our recorder write < 1 MiB); a chunk
that claims more is damage, and nothing that large is allocated."""
MIN_MESSAGE_BYTES = 8
"""Bytes of a file that a message takes at least, for the room reserved ahead for a table
(compressed, a node's setpoint takes ~75)."""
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


class DamagedRecording(RecordingError):
    """A file whose bytes contradict themselves (a record that does not parse, sizes that
    disagree with the file or with its summary); `offset`: the byte where it shows."""

    def __init__(self, path, offset, what):
        super().__init__(f"{path}: damaged {what}")
        self.offset = offset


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


_U32 = {True: struct.Struct("<I").unpack_from, False: struct.Struct(">I").unpack_from}
_SIZERS = {}  # message class -> its sizer


def _sizer(msg_class):
    """A function (data, offset, read_u32) -> the offset (bytes into the CDR body) where the
    serialized `msg_class` that starts at `offset` ends, read from the bytes: ROS 2 CDR (XCDR1)
    with each primitive aligned to its size, strings and sequences prefixed by a 4-byte length,
    and no alignment for the items of an empty sequence. Built once per class."""
    if msg_class not in _SIZERS:
        fields = [_field_sizer(slot) for slot in msg_class.SLOT_TYPES]

        def struct_end(data, offset, u32):
            for field_end in fields:
                offset = field_end(data, offset, u32)
            return offset
        _SIZERS[msg_class] = struct_end
    return _SIZERS[msg_class]


def _field_sizer(slot):
    if isinstance(slot, definition.BasicType):
        size = _CDR_SIZES[slot.typename]
        return lambda data, offset, u32: _align(offset, size) + size
    if isinstance(slot, definition.AbstractWString):
        raise RecordingError("wstring fields are not supported")
    if isinstance(slot, definition.AbstractString):
        def string_end(data, offset, u32):
            offset = _align(offset, 4)
            return offset + 4 + u32(data, _CDR_HEADER + offset)[0]
        return string_end
    if isinstance(slot, definition.NamespacedType):
        return _sizer(getattr(importlib.import_module(".".join(slot.namespaces)), slot.name))
    fixed = None if isinstance(slot, definition.AbstractSequence) else slot.size
    item = slot.value_type
    if isinstance(item, definition.BasicType):
        size, item_end = _CDR_SIZES[item.typename], None
    else:
        item_end = _field_sizer(item)

    def items_end(data, offset, u32):
        count = fixed
        if count is None:
            offset = _align(offset, 4)
            count = u32(data, _CDR_HEADER + offset)[0]
            offset += 4
        if item_end is None:
            return _align(offset, size) + size * count if count else offset
        for _ in range(count):
            offset = item_end(data, offset, u32)
        return offset
    return items_end


def cdr_size(data, msg_class):
    """The exact length in bytes of the CDR encoding of a `msg_class` message at the start of
    `data` (its encapsulation header included), read from its length prefixes. RecordingError
    if `data` is shorter."""
    try:
        size = _CDR_HEADER + _sizer(msg_class)(data, 0, _U32[data[1] & 1 == 1])
    except (struct.error, IndexError):
        size = None
    if size is None or size > len(data):
        raise RecordingError(f"{type_name(msg_class)}: {len(data)} bytes are too few for the "
                             f"lengths they hold")
    return size


def serialize(msg):
    """CDR bytes of a message, exactly as long as its CDR encoding (rclpy's padding cut off)."""
    data = serialize_message(msg)
    return data[:cdr_size(data, type(msg))]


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


def _file_path(value):
    """The file a Recorder given `value` writes: default_path() for '', a timestamped file in
    a folder (one that exists, or a path ending in '/'), else the path itself."""
    text = str(value)
    if not text:
        return default_path()
    path = pathlib.Path(text)
    if text.endswith(("/", os.sep)) or path.is_dir():
        return path / _timestamp_name()
    return path


def record_path_problem(value):
    """Why a Recorder could not create its file at `value` (the node's record_path), as one
    line that names record_path; None if it can. '' stands for default_path(). Problems: not a
    string; a file that exists (a recording is never overwritten; /dev/full exists too); a
    file on the way where a folder should be; a folder in which no file can be created
    (read-only, /proc, permissions), found by creating and removing an empty file there,
    since root passes every permission check. A full disk is not a problem here: it fails the
    recording (on_error) when a write fails."""
    if not isinstance(value, str):
        return f"record_path must be a string (a file or folder), not {type(value).__name__}"
    if "\0" in value:
        return "record_path must not contain a NUL character"
    path = _file_path(value)
    try:
        os.lstat(path)
    except FileNotFoundError:
        pass
    except OSError as error:  # a file on the way (ENOTDIR), a name too long, a loop
        return f"record_path {value!r}: {error.strerror} ({path})"
    else:
        return f"record_path {value!r}: {path} exists (a recording is never overwritten)"
    folder = path.parent
    while not folder.is_dir():  # the nearest folder that exists; the rest is created
        folder = folder.parent
    try:
        handle, probe = tempfile.mkstemp(prefix=".trajectory_server_probe_", dir=folder)
    except OSError as error:
        return (f"record_path {value!r}: cannot create a file in {folder} "
                f"({error.strerror or error})")
    os.close(handle)
    os.unlink(probe)
    return None


class Recorder:
    """Writes messages to an MCAP file from a writer process of its own.

    `path`: the file to write (it must not exist yet: a recording is never overwritten), an
    existing folder (or a path ending in '/') to create trajectory_server_<UTC timestamp>.mcap
    in, or '' for default_path(); missing parent folders are created (record_path_problem
    tells beforehand whether this can work). `parameters`: name -> Python value, stored as
    the `trajectory_server` metadata record. `on_error(exc)` is called once, from a thread of
    the recorder's (from the constructor if the writer process cannot start; from `close` if
    it gives up), when opening or writing the file fails (not writable, disk full), the writer
    process ends, or close gives up on it; recording then stops and later writes are counted
    in `lost`. Nothing raises into the caller for such errors, and no exception of on_error
    ends the recorder (it is printed).

    `write` only queues. A thread of the caller's hands the queue to the writer process in
    batches through a pipe; the process trims, frames, compresses and writes, so none of that
    holds the caller's GIL (at 1 kHz it would delay the setpoint thread). The writer ignores
    SIGINT and SIGTERM and closes the file complete when the recorder is closed, or when the
    caller dies (its end of the pipe closes, e.g. on kill -9). The queue holds at most
    MAX_BACKLOG bytes: while the writer is that far behind, messages are dropped and counted.

    No message is lost silently: `lost` counts the messages given to `write` that are not in
    the file, and the file ends with a `trajectory_server_recording` metadata record (the
    messages written, the messages the recorder dropped, whether it was closed) that
    read_recording and `check` report.
    """

    def __init__(self, path, parameters, on_error=None):
        self.path = _file_path(path)
        self.error = None  # the exception that stopped the recording, if any
        self._on_error = on_error
        self._channels = {}  # topic -> channel number in the frames
        self._queue = queue.SimpleQueue()  # frames (bytes) for the writer process; None: end
        self._lock = threading.Lock()  # the counts, _accepting, _closing, error
        self._accepting, self._closing, self._closed = True, False, False
        self._offered = 0  # messages given to write() before close
        self._queued = 0   # of them, queued for the writer process
        self._backlog = 0  # bytes in the queue
        self._written = 0  # messages in the file, as the writer process last reported
        self._fed = 0      # bytes handed to the writer process
        self._ready = False  # the writer process has opened the file
        self._started = time.monotonic()
        self._process = None
        try:
            self._process = subprocess.Popen(
                [sys.executable, "-c", "from trajectory_server.recording import writer_process; "
                                       "writer_process()"],
                stdin=subprocess.PIPE, stdout=subprocess.PIPE)
        except OSError as error:  # no process to write with: recording stops, the caller not
            self._fail(error)
            return
        self._put(_frame(_OPEN, json.dumps({
            "path": str(self.path), "library": f"trajectory_server/{__version__}",
            "metadata": {name: parameter_yaml(value)
                         for name, value in parameters.items()}}).encode()))
        self._feeder, self._watcher = (
            threading.Thread(target=target, name=f"trajectory_server-recorder-{name}",
                             daemon=True)
            for name, target in (("feed", self._feed), ("watch", self._watch)))
        self._feeder.start()
        self._watcher.start()

    def add_topic(self, topic, msg_type, qos):
        """Register a channel for `topic` with messages of class `msg_type` (e.g.
        sensor_msgs.msg.JointState) offered with the rclpy QoSProfile `qos`. Raises
        RecordingError if the type's .msg definition cannot be found, ValueError if the topic
        was added before."""
        if topic in self._channels:
            raise ValueError(f"topic {topic!r} was already added to the recorder")
        definition_text = message_definition(msg_type)
        self._channels[topic] = len(self._channels)
        self._put(_frame(_TOPIC, json.dumps({
            "topic": topic, "type": type_name(msg_type), "definition": definition_text,
            "qos": qos_yaml(qos)}).encode()))

    def write(self, topic, msg, log_time_ns, publish_time_ns):
        """Queue `msg` on a registered topic: a message (not to be modified afterwards) or its
        CDR bytes as rclpy serializes them; never blocks. Times: integer nanoseconds. After a
        failure, or while the queue is full (MAX_BACKLOG), the message is counted in `lost`
        instead; after close, ignored."""
        channel = self._channels.get(topic)
        if channel is None:
            raise KeyError(f"topic {topic!r} was not added to the recorder")
        frame = None
        if self._accepting:
            data = msg if isinstance(msg, bytes) else serialize_message(msg)
            frame = _frame(_MESSAGE, _MESSAGE_FRAME.pack(
                channel, int(log_time_ns), int(publish_time_ns)) + data)
        with self._lock:
            if self._closing:
                return
            self._offered += 1
            if frame is not None and self._accepting and \
                    self._backlog + len(frame) <= MAX_BACKLOG:
                self._queued += 1
                self._backlog += len(frame)
                self._queue.put(frame)

    @property
    def lost(self):
        """Messages given to `write` (before close) that are not in the file: dropped while
        the queue was full, given after a failure, or not written when the writer failed or
        ended, or close gave up on it. While recording, those known so far (the dropped
        ones); final once close has returned."""
        with self._lock:
            if self.error is not None or self._closed:
                return self._offered - self._written
            return self._offered - self._queued

    @property
    def written(self):
        """Messages in the file: in its complete chunks, as the writer process last said."""
        return self._written

    def describe(self):
        """One line for a status or a log: the file and the messages in it (once closed), or
        why recording stopped, and the lost messages if any."""
        lost = self.lost
        loss = f"; {lost} messages lost" if lost else ""
        if self.error is not None:
            return f"failed: {self.error}{loss}"
        if self._closed:
            return f"{self.path} ({self._written} messages{loss})"
        return f"{self.path}{loss}"

    def close(self, stall_timeout=None):
        """Write what is queued, then the summary and footer, and close the file; never raises,
        and a second call returns at once.

        It waits as long as the writer process makes progress (takes bytes from the pipe, or
        writes chunks), and gives up when it has made none for `stall_timeout` seconds
        (CLOSE_STALL_TIMEOUT if None; while the process has not opened the file yet, also
        until START_TIMEOUT after the recorder was made): it then kills it, reports that (with
        the count) as the error, and `lost` counts what was not written. Once recording has
        failed (the file could not be opened or written, the process ended) or if the process
        never started, it waits at most EXIT_WAIT for the process to end. So it returns within
        EXIT_WAIT + 2 KILL_WAIT (1 s) in those states, and within `stall_timeout` +
        2 KILL_WAIT of the writer's last progress otherwise."""
        stall_timeout = CLOSE_STALL_TIMEOUT if stall_timeout is None else stall_timeout
        with self._lock:
            if self._closing:
                return
            self._closing = True  # no write queues anything from here on
            ending, self._accepting = self._accepting, False
            dropped = self._offered - self._queued
        if ending:
            self._put(_frame(_END, json.dumps({"dropped": dropped}).encode()))
        self._queue.put(None)
        if self._process is not None:
            self._wait_for_writer(stall_timeout)
        with self._lock:
            self._closed = True

    def _wait_for_writer(self, stall_timeout):
        """Until the writer process ends, or gives no sign of progress for the time close
        allows; then kill it."""
        last, since = None, time.monotonic()
        while self._watcher.is_alive():
            now = time.monotonic()
            progress = (self._fed, self._written, self._ready)
            if progress != last:
                last, since = progress, now
            if self.error is not None:
                allowed = EXIT_WAIT
            elif not self._ready:
                allowed = max(stall_timeout, self._started + START_TIMEOUT - since)
            else:
                allowed = stall_timeout
            if now - since >= allowed:
                self._fail(RecordingError(
                    f"the recording process made no progress for {allowed:.3g} s while "
                    f"closing; it was stopped"))
                self._process.kill()
                self._watcher.join(KILL_WAIT)
                break
            self._watcher.join(CLOSE_POLL)
        self._feeder.join(KILL_WAIT)

    def __enter__(self):
        return self

    def __exit__(self, *exc_info):
        self.close()

    def _put(self, frame):
        """Queue a frame that is not a message (never dropped)."""
        with self._lock:
            self._backlog += len(frame)
            self._queue.put(frame)

    def _feed(self):
        """Hand the queue to the writer process in batches of up to FEED_BATCH bytes,
        WRITE_BATCH_PERIOD apart once it is drained, until the None that close queues."""
        pipe = self._process.stdin
        try:
            while True:
                frames, size = [], 0
                frame = self._queue.get()
                while frame is not None:
                    frames.append(frame)
                    size += len(frame)
                    if size >= FEED_BATCH or self._queue.empty():
                        break
                    frame = self._queue.get()
                with self._lock:
                    self._backlog -= size
                self._send(pipe.fileno(), b"".join(frames))
                if frame is None:
                    return
                if self._queue.empty():
                    time.sleep(WRITE_BATCH_PERIOD)
        except OSError:  # the writer process has ended: _watch says why
            pass
        finally:
            try:
                pipe.close()
            except OSError:
                pass

    def _send(self, fd, data):
        """Write `data` to the pipe in pieces, counting the bytes (close's sign of progress)."""
        view = memoryview(data)
        while view:
            sent = os.write(fd, view[:PIPE_PIECE])
            self._fed += sent
            view = view[sent:]

    def _watch(self):
        """Follow the writer process: its progress, an error it reports, its unexpected end."""
        for line in self._process.stdout:
            try:
                event = json.loads(line)
            except ValueError:  # not one of its event lines
                continue
            self._written = event.get("written", self._written)
            self._ready = self._ready or event.get("ready", False)
            if "error" in event:
                self._fail(_rebuilt_error(event["error"]))
        code = self._process.wait()
        if code:
            self._fail(RecordingError(f"the recording process ended with exit code {code}"))

    def _fail(self, error):
        with self._lock:
            if self.error is not None:
                return
            self._accepting = False
            self.error = error
        if self._on_error is not None:
            try:
                self._on_error(error)
            except Exception:  # the caller's callback must not end our thread, nor close
                traceback.print_exc()


_OPEN, _TOPIC, _MESSAGE, _END = 1, 2, 3, 4  # _END: close was called; payload {"dropped": n}
_FRAME = struct.Struct("<BI")               # kind, payload length
_MESSAGE_FRAME = struct.Struct("<HQQ")      # channel number, log time, publish time
_MESSAGE_RECORD = 31  # bytes of an MCAP message record besides its data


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
            data = os.read(self.fd, 1 << 20)
            if not data:
                raise EOFError
            self.buffer += data


def _event(**fields):
    """One event line to the recorder; none if it is gone (its end of the pipe closed)."""
    try:
        os.write(sys.stdout.fileno(), (json.dumps(fields) + "\n").encode())
    except OSError:
        pass


def writer_process():
    """The writer process's main: frames from stdin; events, one JSON line each, to stdout:
    {"ready": true} once the file is open, {"written": n} after each chunk (n: the messages in
    the file's complete chunks), {"error": ..., "written": n} if opening or writing fails, and
    {"written": n, "closed": true} once the file is complete."""
    signal.signal(signal.SIGINT, signal.SIG_IGN)  # the node closes us, or its pipe does
    signal.signal(signal.SIGTERM, signal.SIG_IGN)
    frames = _Frames(sys.stdin.fileno())
    file = None
    try:
        _, payload = frames.next(None)
        file = _File(json.loads(payload))
        _event(ready=True)
        file.write_frames(frames)
        file.finish()
        _event(written=file.written, closed=True)
    except Exception as exc:  # any failure stops the recording, never the node
        _event(error=_error_fields(exc), written=file.written if file else 0)
        if file is not None:
            try:
                file.stream.close()
            except OSError:
                pass


class _File:
    """The writer process's MCAP file: chunks closed at CHUNK_SIZE bytes or CHUNK_PERIOD after
    their first message (by the wall clock or by log time), and the counts."""

    def __init__(self, opening):
        path = pathlib.Path(opening["path"])
        path.parent.mkdir(parents=True, exist_ok=True)
        self.stream = open(path, "xb")
        # chunks are closed here, not by size inside mcap, so that `written` is exact
        self.writer = Writer(self.stream, chunk_size=sys.maxsize,
                             compression=CompressionType.ZSTD)
        self.writer.start(profile="ros2", library=opening["library"])
        self.writer.add_metadata(METADATA_NAME, opening["metadata"])
        self.writer.flush()
        self.channels = {}  # channel number -> (MCAP channel id, message class)
        self.schemas = {}   # type name -> schema id
        self.added = self.written = 0  # messages added; in complete chunks in the file
        self.chunk_bytes = 0
        self.opened = None  # (monotonic seconds, log time ns) of the open chunk's first message
        self.dropped = None  # the recorder's count of dropped messages, once it closes

    def write_frames(self, frames):
        """Topics and messages until the pipe closes."""
        while True:
            timeout = None if self.opened is None else max(
                0.0, self.opened[0] + CHUNK_PERIOD - time.monotonic())
            try:
                frame = frames.next(timeout)
            except EOFError:
                return
            log_time = None
            if frame is None:
                pass
            elif frame[0] == _TOPIC:
                self.add_topic(json.loads(frame[1]))
            elif frame[0] == _END:
                self.dropped = json.loads(frame[1])["dropped"]
            else:
                log_time = self.add_message(frame[1])
            opened = self.opened
            if opened is not None and (
                    time.monotonic() - opened[0] >= CHUNK_PERIOD
                    or (log_time is not None and log_time - opened[1] >= CHUNK_PERIOD * 1e9)
                    or self.chunk_bytes >= CHUNK_SIZE):
                self.flush()

    def add_topic(self, topic):
        if topic["type"] not in self.schemas:
            self.schemas[topic["type"]] = self.writer.register_schema(
                topic["type"], "ros2msg", topic["definition"].encode())
        self.channels[len(self.channels)] = (self.writer.register_channel(
            topic["topic"], "cdr", self.schemas[topic["type"]],
            {"offered_qos_profiles": topic["qos"]}), message_class(topic["type"]))

    def add_message(self, payload):
        """Add one message frame's message, trimmed to its CDR size; its log time."""
        number, log_time, publish_time = _MESSAGE_FRAME.unpack_from(payload)
        channel, cls = self.channels[number]
        data = payload[_MESSAGE_FRAME.size:]
        data = data[:cdr_size(data, cls)]
        self.writer.add_message(channel, log_time, data, publish_time)
        self.added += 1
        self.chunk_bytes += _MESSAGE_RECORD + len(data)
        if self.opened is None:
            self.opened = (time.monotonic(), log_time)
        return log_time

    def flush(self):
        """Close the chunk: compressed, written and flushed to the file."""
        self.writer.flush()
        self.written, self.chunk_bytes, self.opened = self.added, 0, None
        _event(written=self.written)

    def finish(self):
        """The last chunk, the closing metadata record, the summary and the footer."""
        self.flush()
        self.writer.add_metadata(CLOSING_METADATA, {
            "messages": str(self.added),
            "dropped": "unknown" if self.dropped is None else str(self.dropped),
            "closed": "true" if self.dropped is not None else "false"})
        self.writer.finish()
        self.stream.close()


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
    """The messages on the topics ending with one suffix, in file order, as Blocks.

    read_recording gives it each Block with `add`, after `reserve` (for a complete file): a
    consumer of its own with these two methods can stand in for it (check keeps columns, not
    the bytes, so that each chunk is let go once read)."""
    blocks: list = field(default_factory=list)

    def add(self, block):
        self.blocks.append(block)

    def reserve(self, count):
        """Before the first add: at most `count` messages will come (from the summary's
        statistics, capped at a message per MIN_MESSAGE_BYTES of the file: a hint that a
        damaged file may get wrong). A Table needs no room ahead."""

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
    message_count: int = 0           # message records read, on every channel and topic
    closing: dict = None             # the recorder's closing record: messages, dropped, closed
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


def _records(file, end, complete, path):
    """(offset, opcode, body) of each record from the file's position up to byte `end`. A
    record that runs past `end` is damage in a `complete` file; otherwise that is where the
    file was cut off (reading stops), unless it is a chunk whose header disagrees with its
    record length. A footer here (in a file that does not end with one) is damage."""
    offset = file.tell()
    while offset < end:
        head = file.read(_RECORD_HEAD.size)
        left = end - offset - _RECORD_HEAD.size
        if len(head) < _RECORD_HEAD.size or left < 0:
            if complete:
                raise DamagedRecording(path, offset, f"data section: a record header at byte "
                                                     f"{offset} runs past its end")
            return
        opcode, length = _RECORD_HEAD.unpack(head)
        if length > left:
            what = f"record (opcode {opcode:#04x}) at byte {offset}: its length {length} "
            if complete:
                raise DamagedRecording(path, offset, what + f"runs past the data section "
                                                            f"({left} bytes left)")
            if opcode == Opcode.CHUNK:
                expected = _chunk_length(file.read(min(left, _CHUNK_HEADER_MAX)))
                if expected is not None and expected != length:
                    raise DamagedRecording(path, offset, what + f"disagrees with its chunk "
                                                                f"header ({expected})")
            return
        if opcode == Opcode.FOOTER:
            raise DamagedRecording(path, offset, f"footer at byte {offset}: the file does not "
                                                 f"end with it and the magic")
        yield offset, opcode, file.read(length)
        offset += _RECORD_HEAD.size + length


_CHUNK_HEAD = struct.Struct("<QQQII")  # start and end time, uncompressed size, CRC, name length
_CHUNK_HEADER_MAX = _CHUNK_HEAD.size + 64 + 8  # with a compression name of up to 64 bytes
_U64 = struct.Struct("<Q")


def _chunk_length(head):
    """The record length a chunk header (the start of a chunk record's body) implies, or None
    if `head` is too short to tell."""
    if len(head) < _CHUNK_HEAD.size:
        return None
    at = _CHUNK_HEAD.size + _CHUNK_HEAD.unpack_from(head)[4]
    if at + _U64.size > len(head):
        return None
    return at + _U64.size + _U64.unpack_from(head, at)[0]


def _chunk(body):
    """A chunk record's body as an mcap Chunk (its data a view into `body`), after checking its
    sizes: the data fills the record exactly, the uncompressed size is at most MAX_CHUNK_BYTES
    and agrees with a size the compressed frame declares (what a decompressor allocates)."""
    if len(body) < _CHUNK_HEAD.size:
        raise RecordingError(f"its {len(body)} bytes are too few for a chunk header")
    start, end, uncompressed, crc, name_length = _CHUNK_HEAD.unpack_from(body)
    at = _CHUNK_HEAD.size + name_length
    if at + _U64.size > len(body):
        raise RecordingError(f"its compression name ({name_length} bytes) runs past the record")
    compression = bytes(body[_CHUNK_HEAD.size:at]).decode()
    (size,) = _U64.unpack_from(body, at)
    at += _U64.size
    if size != len(body) - at:
        raise RecordingError(f"its chunk data length {size} disagrees with the record "
                             f"({len(body) - at} bytes of data)")
    data = memoryview(body)[at:]
    if uncompressed > MAX_CHUNK_BYTES:
        raise RecordingError(f"it claims {uncompressed} bytes uncompressed (more than "
                             f"{MAX_CHUNK_BYTES})")
    if compression == "zstd":
        declared = zstandard.frame_content_size(data)  # -1: the frame does not say
    elif compression == "lz4":
        declared = lz4.frame.get_frame_info(data)["content_size"] or -1
    elif compression == "":
        declared = size
    else:
        raise RecordingError(f"unsupported chunk compression {compression!r}")
    if declared not in (-1, uncompressed):
        raise RecordingError(f"it claims {uncompressed} bytes uncompressed; its "
                             f"{compression or 'uncompressed'} data holds {declared}")
    return Chunk(compression=compression, data=data, message_start_time=start,
                 message_end_time=end, uncompressed_crc=crc, uncompressed_size=uncompressed)


def _run_length(rows):
    """How many of the (n, stride) uint8 rows, from the first on, begin with the first's
    opcode, length and channel id: after a message record of `stride` bytes, each of those is
    the next record, a message of the same channel and size. All of them, as in a chunk of
    one topic, in one comparison; else in growing windows."""
    keys, count, window = rows[:, :_ROW_KEY], 1, 64
    if (keys[-1] == keys[0]).all() and (keys == keys[0]).all():
        return len(rows)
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

    def __init__(self, recording, topics, chunk_indexes=None):
        self.recording = recording
        self.topics = None if topics is None else tuple(topics)
        self.schemas = {}   # id -> Schema
        self.channels = {}  # id -> _Channel, or None for a channel left out
        self.chunk_indexes = chunk_indexes  # start offset -> ChunkIndex not yet met, or None
        self.closing_offset = None  # where the closing record is

    def record(self, opcode, body, offset=None):
        """One record; `offset`: where it starts in the file (None inside a chunk)."""
        if opcode == Opcode.CHUNK:
            chunk = _chunk(body)
            if offset is not None:
                self.indexed(offset, len(body), chunk)
            stream, length = get_chunk_data_stream(chunk, validate_crc=True)
            if length != chunk.uncompressed_size:
                raise RecordingError(f"its data decompress to {length} bytes, not the "
                                     f"{chunk.uncompressed_size} it claims")
            self.chunk(stream.read(length))
        elif opcode == Opcode.MESSAGE:  # outside a chunk: read as a chunk of this one record
            self.chunk(_RECORD_HEAD.pack(opcode, len(body)) + body)
        elif opcode in _READERS:
            record = _READERS[opcode](ReadDataStream(io.BytesIO(body)))
            if isinstance(record, Metadata) and record.name == CLOSING_METADATA:
                self.closing_offset = offset
            self.collect(record)

    def indexed(self, offset, length, chunk):
        """Check a chunk against its entry in the summary's chunk index, if the file has one."""
        if self.chunk_indexes is None:
            return
        index = self.chunk_indexes.pop(offset, None)
        if index is None:
            raise RecordingError("the summary's chunk index has no chunk at this byte")
        found = (_RECORD_HEAD.size + length, chunk.compression, len(chunk.data),
                 chunk.uncompressed_size)
        listed = (index.chunk_length, index.compression, index.compressed_size,
                  index.uncompressed_size)
        if found != listed:
            raise RecordingError(f"its length, compression, compressed and uncompressed size "
                                 f"{found} disagree with its chunk index {listed}")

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
        if channel is None or channel.table is None:
            self.recording.message_count += 1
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
        self.recording.message_count += len(rows)
        channel.table.add(Block(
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
        elif isinstance(record, Metadata) and record.name == CLOSING_METADATA:
            values = record.metadata
            recording.closing = {
                "messages": int(values["messages"]),
                "dropped": None if values["dropped"] == "unknown" else int(values["dropped"]),
                "closed": values["closed"] == "true"}


class _Summary(NamedTuple):
    data_end: int         # where the data section ends: the summary's start, or the footer's
    chunk_indexes: dict   # chunk start offset -> ChunkIndex; None if the summary has none
    statistics: object    # the summary's Statistics record, or None
    start: int            # the summary's first byte (the footer's, if it has none)
    topics: dict          # channel id -> topic, of the channels the summary repeats

    def messages_on(self, suffix, size):
        """How many messages the statistics count on the topics ending with `suffix`, at most
        one per MIN_MESSAGE_BYTES of the file's `size`; None if the summary does not say."""
        if self.statistics is None:
            return None
        counts = self.statistics.channel_message_counts
        if not set(counts) <= set(self.topics):
            return None
        return min(size // MIN_MESSAGE_BYTES, sum(
            n for channel, n in counts.items() if self.topics[channel].endswith(suffix)))


_FOOTER = struct.Struct("<BQQQI")  # opcode, length, summary start, summary offset start, CRC
_FOOTER_CRC_PART = _FOOTER.size - 4  # the footer bytes its summary CRC covers


def _summary(file, size, path):
    """The _Summary of a file that ends with a footer and the magic, its offsets and CRC
    checked (DamagedRecording), or None for a file that does not (cut off)."""
    footer_at = size - _FOOTER.size - len(MCAP_MAGIC)
    if footer_at < len(MCAP_MAGIC):
        return None
    file.seek(footer_at)
    tail = file.read()
    opcode, length, start, offsets_start, crc = _FOOTER.unpack_from(tail)
    if tail[-len(MCAP_MAGIC):] != MCAP_MAGIC or opcode != Opcode.FOOTER or \
            length != _FOOTER.size - _RECORD_HEAD.size:
        return None
    summary_end = footer_at if offsets_start == 0 else offsets_start
    if not (start == 0 or len(MCAP_MAGIC) <= start <= summary_end <= footer_at):
        raise DamagedRecording(path, footer_at, f"footer at byte {footer_at}: its summary start "
                                                f"{start} and offsets {offsets_start} are not "
                                                f"inside the file")
    start = start or footer_at
    file.seek(start)
    summary = file.read(footer_at - start)
    if crc and zlib.crc32(tail[:_FOOTER_CRC_PART], zlib.crc32(summary)) != crc:
        raise DamagedRecording(path, start, f"summary at byte {start}: its CRC does not match")
    chunk_indexes, statistics, topics = {}, None, {}
    position = 0
    while position < summary_end - start:
        try:
            opcode, length = _RECORD_HEAD.unpack_from(summary, position)
            body = summary[position + _RECORD_HEAD.size:position + _RECORD_HEAD.size + length]
            if len(body) < length:
                raise RecordingError("it runs past the summary")
            if opcode == Opcode.CHUNK_INDEX:
                index = _chunk_index(body)
                chunk_indexes[index.chunk_start_offset] = index
            elif opcode == Opcode.STATISTICS:
                statistics = Statistics.read(ReadDataStream(io.BytesIO(body)))
            elif opcode == Opcode.CHANNEL:
                channel = Channel.read(ReadDataStream(io.BytesIO(body)))
                topics[channel.id] = channel.topic
        except Exception as exc:  # mcap and struct raise their own types
            raise DamagedRecording(path, start + position, f"summary record at byte "
                                                           f"{start + position}: {exc}") from None
        position += _RECORD_HEAD.size + length
    return _Summary(start, chunk_indexes or None, statistics, start, topics)


class _ChunkIndex(NamedTuple):
    """The fields of a chunk index record that check a chunk."""
    chunk_start_offset: int
    chunk_length: int
    compression: str
    compressed_size: int
    uncompressed_size: int


def _chunk_index(body):
    """A chunk index record's body as a _ChunkIndex (parsed with struct: mcap's reader took a
    second for the 7,200 of an hour at 1 kHz); struct.error if it is short."""
    _, _, offset, length, map_length = _CHUNK_INDEX_HEAD.unpack_from(body)
    at = _CHUNK_INDEX_HEAD.size + map_length + _U64.size  # past the map and its length
    (name_length,) = struct.unpack_from("<I", body, at)
    at += 4 + name_length
    compressed, uncompressed = struct.unpack_from("<QQ", body, at)
    return _ChunkIndex(offset, length, bytes(body[at - name_length:at]).decode(), compressed,
                       uncompressed)


_CHUNK_INDEX_HEAD = struct.Struct("<QQQQI")  # start and end time, offset, length, map length


def _check_counts(recording, reader, summary, path):
    """Every chunk the summary indexes was read; the messages read agree with the summary's
    statistics and with the closing record (DamagedRecording if not)."""
    count, closing = recording.message_count, recording.closing
    if summary is not None and reader.chunk_indexes:
        missing = min(reader.chunk_indexes)
        raise DamagedRecording(path, missing, f"recording: its summary indexes a chunk at byte "
                                              f"{missing} that the data section does not hold")
    if summary is not None and summary.statistics is not None and \
            summary.statistics.message_count != count:
        raise DamagedRecording(path, summary.start, f"recording: its summary (at byte "
                                                    f"{summary.start}) counts "
                                                    f"{summary.statistics.message_count} "
                                                    f"messages; the data section holds {count}")
    if closing is not None and closing["messages"] != count:
        raise DamagedRecording(path, reader.closing_offset, f"recording: its closing record (at "
                                                            f"byte {reader.closing_offset}) "
                                                            f"counts {closing['messages']} "
                                                            f"messages; the file holds {count}")


def read_recording(path, topics=None, tables=()):
    """Read a recording front to back, up to its last complete record.

    `topics`: topic suffixes to keep messages of (None: all). Each RecordedMessage decodes into
    its generated message class on first use of `.message`; channels whose type is not
    installed, or not CDR, are listed in `undecoded` and their messages left out. `tables`:
    topic suffixes whose messages are read as columns, into `tables[suffix]` (a Table), instead
    of into `messages`; or a dict suffix -> a consumer of Blocks that stands in for the Table
    (see Table).

    A file that ends with its footer and the magic is complete: then every record must lie
    within the data section, and every chunk, the summary's statistics and chunk indexes, and
    the recorder's closing record must agree. A file that does not is `truncated` (cut off,
    as by kill -9): it is read up to its last complete record. Raises RecordingError for a
    file that is not MCAP, and DamagedRecording (with the byte offset) for a record that does
    not parse or sizes that disagree: a chunk whose lengths disagree with its record, that
    claims more than MAX_CHUNK_BYTES or another size than its data holds, or fails its CRC.
    Nothing is allocated on the word of a header before it is checked against the file.
    """
    path = pathlib.Path(path)
    with open(path, "rb") as file:
        size = os.fstat(file.fileno()).st_size
        if file.read(len(MCAP_MAGIC)) != MCAP_MAGIC:
            raise RecordingError(f"{path}: not an MCAP file (it does not start with the MCAP "
                                 f"magic bytes)")
        summary = _summary(file, size, path)
        file.seek(len(MCAP_MAGIC))
        tables = dict(tables) if isinstance(tables, dict) else {s: Table() for s in tables}
        recording = Recording(path, {}, {}, [], truncated=summary is None, tables=tables)
        for suffix, table in tables.items():
            count = None if summary is None else summary.messages_on(suffix, size)
            if count is not None:
                table.reserve(count)
        reader = _Reader(recording, topics, None if summary is None else summary.chunk_indexes)
        end = size if summary is None else summary.data_end
        for offset, opcode, body in _records(file, end, summary is not None, path):
            try:
                reader.record(opcode, body, offset)
            except Exception as exc:  # mcap, zstd, lz4 and struct each raise their own types
                raise DamagedRecording(path, offset, f"record (opcode {opcode:#04x}) at byte "
                                                     f"{offset}: {exc}") from None
        _check_counts(recording, reader, summary, path)
    return recording
