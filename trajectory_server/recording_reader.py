"""Read recordings back, front to back, also when the file was cut off by kill -9: a file cut
off (no footer at its end) is truncated, read to its last complete record; one whose bytes
contradict themselves is damaged (DamagedRecording, with the byte offset). Messages decode into
their generated classes on first use, or stay CDR bytes in columns (Table, Block) for a reader
of many (check). Records are parsed with struct where mcap's reader was slow for them; chunks
are decompressed with mcap's stream reader after their sizes are checked against the file.
Times are integer nanoseconds.
"""

import io
import os
import pathlib
import struct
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
from rclpy.serialization import deserialize_message

from .recording_schema import CLOSING_METADATA, METADATA_NAME, RecordingError, message_class

MAX_CHUNK_BYTES = 1 << 30
"""Bytes: the largest uncompressed chunk read (rosbag2 and our recorder write < 1 MiB); a chunk
that claims more is damage, and nothing that large is allocated."""
MIN_MESSAGE_BYTES = 8
"""Bytes of a file that a message takes at least, for the room reserved ahead for a table
(compressed, a node's setpoint takes ~75)."""
MCAP_MAGIC = b"\x89MCAP0\r\n"


class DamagedRecording(RecordingError):
    """A file whose bytes contradict themselves (a record that does not parse, sizes that
    disagree with the file or with its summary); `offset`: the byte where it shows."""

    def __init__(self, path, offset, what):
        super().__init__(f"{path}: damaged {what}")
        self.offset = offset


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
