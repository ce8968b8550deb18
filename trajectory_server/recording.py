"""MCAP recordings of the node's topics, in three modules as mcap's Python packages split them
(this one gathers their names for the node, the tools and the tests):

* recording_writer: `Recorder` (the node's side: queue, feeding thread, close) and the writer
  process that frames, trims and compresses into the file;
* recording_reader: `read_recording` and what it returns (`Recording`, `RecordedMessage`,
  `Table`, `Block`), telling a file cut off from a damaged one (`DamagedRecording`);
* recording_schema: what the file says about its messages (schemas, QoS, the parameters'
  metadata), type names and classes, `RecordingError`;

and _cdr, the CDR layout (message sizes and field offsets from the bytes) that the writer and
`check` share.
"""

from ._cdr import serialize
from .recording_reader import (Block, DamagedRecording, RecordedMessage, Recording, Table,
                               read_recording)
from .recording_schema import (DEFINITION_SEPARATOR, RecordingError, message_class,
                               message_definition, type_name)
from .recording_writer import (CHUNK_PERIOD, CHUNK_SIZE, Recorder, default_path,
                               record_path_problem)

__all__ = ["Block", "CHUNK_PERIOD", "CHUNK_SIZE", "DEFINITION_SEPARATOR", "DamagedRecording",
           "RecordedMessage", "Recorder", "Recording", "RecordingError", "Table",
           "default_path", "message_class", "message_definition", "read_recording",
           "record_path_problem", "serialize", "type_name"]
