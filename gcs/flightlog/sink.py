"""Where the flight-log writer's bytes go, and what it does when they stop going there.

`FileSink` is the log file without a user-space buffer: every write reaches the kernel at once
(the MCAP writer already builds each chunk into one write), so after a failed write (disk full,
file-size limit) the file holds exactly the bytes that were accepted, and `cut_to` can take it
back to a record boundary. `warning_chunk` is the one small chunk the writer appends after
that, when it fits: its last word, an `/events` warning naming the failure.
"""

from __future__ import annotations

import zlib
from pathlib import Path
from typing import Any

from mcap.data_stream import RecordBuilder
from mcap.records import Channel, Chunk, Message, MessageIndex, Schema

from gcs.flightlog import schemas as sch


class FileSink:
    """A binary file opened for writing, unbuffered, with the calls the MCAP writer makes."""

    def __init__(self, path: Path) -> None:
        self._raw = path.open("wb", buffering=0)

    def write(self, data: bytes | bytearray | memoryview) -> int:
        view = memoryview(data)
        while view:
            n = self._raw.write(view)
            if not n:
                raise OSError("short write: no bytes accepted")
            view = view[n:]
        return len(data)

    def tell(self) -> int:
        return self._raw.tell()

    def seek(self, offset: int) -> int:
        return self._raw.seek(offset)

    def truncate(self, size: int) -> int:
        return self._raw.truncate(size)

    def flush(self) -> None:
        """Nothing buffered here (no fsync either: a killed process loses nothing written)."""

    def close(self) -> None:
        self._raw.close()


def cut_to(stream: Any, offset: int) -> bool:
    """Truncate `stream` to `offset` and continue writing there; False if it cannot."""
    try:
        stream.truncate(offset)
        stream.seek(offset)
        return True
    except (OSError, AttributeError, ValueError):
        return False


def _end(builder: RecordBuilder) -> bytes:
    return bytes(builder.end())  # type: ignore[no-untyped-call]


def warning_chunk(schema_id: int, channel_id: int, sequence: int, t_ns: int, event: bytes) -> bytes:
    """One uncompressed chunk holding the foxglove.Log schema, the /events channel and one
    message (`event`, JSON), followed by its message index.

    Built from mcap's record types because the writer's own state is unusable after a failed
    write. Schema and channel are repeated (identical records, as MCAP allows) since their first
    copy may have been in the chunk that was lost."""
    inner = RecordBuilder()
    Schema(id=schema_id, name="foxglove.Log", encoding="jsonschema",
           data=sch.schema_bytes(sch.LOG_SCHEMA)).write(inner)  # fmt: skip
    Channel(id=channel_id, topic=sch.TOPIC_EVENTS, message_encoding="json", schema_id=schema_id,
            metadata={}).write(inner)  # fmt: skip
    offset = inner.count
    Message(channel_id=channel_id, log_time=t_ns, data=event, publish_time=t_ns,
            sequence=sequence).write(inner)  # fmt: skip
    data = _end(inner)
    out = RecordBuilder()
    Chunk(compression="", data=data, message_start_time=t_ns, message_end_time=t_ns,
          uncompressed_crc=zlib.crc32(data), uncompressed_size=len(data)).write(out)  # fmt: skip
    MessageIndex(channel_id=channel_id, records=[(t_ns, offset)]).write(out)
    return _end(out)
