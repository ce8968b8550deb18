"""Record ROS messages to an MCAP file that rosbag2 (`ros2 bag play/info`), Foxglove and the
`rosbags` library open: profile ``ros2``, the schemas, channels and metadata of
recording_schema, zstd-compressed chunks, a summary with statistics and chunk indexes. The last
record of the data, ``trajectory_server_recording``, says how many messages were written and
how many the recorder dropped.

Messages are serialized with rclpy and trimmed to their exact CDR size, read from the length
prefixes in the bytes (_cdr): rclpy appends padding after a trailing empty float64 sequence
(JointState with ``effort=[]``), which rosbags rejects.

Writing happens in a process of the recorder's, fed through a pipe (frames: _frame, _Frames),
so `Recorder.write` never blocks the caller and the writing never holds its GIL. A chunk is
closed at most CHUNK_PERIOD after its first message, by the wall clock or by log time, so after
a kill -9 of both processes everything but the last fraction of a second stays readable by a
streaming reader such as `read_recording` (indexed readers need the summary of a closed file);
after a kill -9 of the caller alone, the writer closes the file complete. Closing never hangs
and loses nothing silently (Recorder.close, Recorder.lost). Times are integer nanoseconds.
"""

import datetime
import json
import os
import pathlib
import queue
import select
import signal
import struct
import subprocess
import sys
import tempfile
import threading
import time
import traceback

from mcap.writer import CompressionType, Writer
from rclpy.serialization import serialize_message

from . import __version__
from ._cdr import message_size
from .recording_schema import (CLOSING_METADATA, METADATA_NAME, RecordingError, message_class,
                               message_definition, parameter_yaml, qos_yaml, type_name)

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
                [sys.executable, "-c", "from trajectory_server.recording_writer import "
                                       "writer_process; writer_process()"],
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
        data = data[:message_size(data, cls)]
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
