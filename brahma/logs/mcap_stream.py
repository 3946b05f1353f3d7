"""`McapStreamWriter`: a chunked MCAP writer whose memory does not grow with the run.

mcap's own `Writer` keeps one `ChunkIndex` object per chunk in memory until `finish`. The run
log closes a chunk every 50 ms (the crash-loss bound), 20 chunks a second, and those objects
alone grew the target by about 2 MB a minute in `bench/bench_soak.py`. This writer spools each
chunk's index record, serialized, to an unlinked temporary file and copies them into the
summary at `finish`; what stays in memory is the schemas, the channels and a message count
per channel. The records are mcap's own (`mcap.records`), so any MCAP reader reads the file:
data section (header, schemas and channels inside the chunk that first used them, chunks with
their message indexes, metadata), then the summary (schemas, channels, statistics, chunk
indexes, metadata indexes, summary offsets) and the footer with the summary CRC.

Messages go in by blocks: `add_messages` appends N Message records of one channel (equal-size
payloads, e.g. a numpy structured array of samples) as one numpy array of packed records and
one `tobytes`, and notes where the block starts; when the chunk closes, each channel's message
index (log time, offset of every record) is built from those notes with numpy. The bytes are
those of mcap's `Message.write` and `MessageIndex.write`; `add_message` is the 1-record case.

`sink` is a byte stream with `write(bytes)` and `tell()`; `flush()` calls `sink.flush()`.
"""

from __future__ import annotations

import functools
import struct
import tempfile
import zlib
from collections import defaultdict
from collections.abc import Callable, Mapping
from typing import Any, Protocol

import lz4.frame
import numpy as np
import zstandard
from mcap.data_stream import RecordBuilder
from mcap.opcode import Opcode
from mcap.records import (
    Channel,
    Chunk,
    ChunkIndex,
    DataEnd,
    Footer,
    Header,
    Metadata,
    MetadataIndex,
    Schema,
    Statistics,
    SummaryOffset,
)

MAGIC = b"\x89MCAP0\r\n"
_COMPRESSORS: dict[str, Callable[[bytes], bytes]] = {
    "zstd": zstandard.compress, "lz4": lz4.frame.compress, "": bytes}
# a Message record: opcode, record length, then its content (the length counts the content:
# channel_id u2, sequence u4, log_time u8, publish_time u8, payload); as mcap's Message.write
_MESSAGE_FIELDS = [("opcode", "u1"), ("length", "<u8"), ("channel_id", "<u2"),
                   ("sequence", "<u4"), ("log_time", "<u8"), ("publish_time", "<u8")]
_MESSAGE_CONTENT = 2 + 4 + 8 + 8  # content bytes before the payload
_LOG_TIME_AT = 1 + 8 + 2 + 4  # where a Message record holds its log_time
# a MessageIndex record: opcode, record length, channel_id u2, entries' byte length u4, entries
_INDEX_HEAD = struct.Struct("<BQHI")
_INDEX_ENTRY = np.dtype([("log_time", "<u8"), ("offset", "<u8")])


@functools.lru_cache(maxsize=256)
def _message_dtype(payload_size: int) -> np.dtype:
    """The packed numpy layout of a Message record with a `payload_size`-byte payload."""
    data = [("data", "u1", (payload_size,))] if payload_size else []
    return np.dtype(_MESSAGE_FIELDS + data)


def _payload_rows(data: np.ndarray | bytes | bytearray | memoryview) -> np.ndarray:
    """(N, size) uint8 view of N equal-size payloads: the rows (first axis) of an array, or one
    bytes-like payload."""
    if isinstance(data, bytes | bytearray | memoryview):
        n, raw = 1, np.frombuffer(data, np.uint8)
    else:
        arr = np.ascontiguousarray(data)
        if arr.ndim == 0:
            raise ValueError("payloads: an array with one row per message, or one bytes payload")
        n, raw = len(arr), np.frombuffer(arr, np.uint8)
    return raw.reshape(n, raw.size // n if n else 0)


def _index_entries(records: bytes, blocks: list[tuple[int, int, int]]) -> np.ndarray:
    """A channel's message index entries (log_time, offset) in a chunk's `records`, from the
    (first offset, count, record size) of each block of its messages; the log times are read
    back from the records (a strided view per block)."""
    entries = np.empty(sum(n for _, n, _ in blocks), _INDEX_ENTRY)
    log_times, offsets = entries["log_time"], entries["offset"]
    i = 0
    for start, n, size in blocks:
        log_times[i:i + n] = np.ndarray((n,), "<u8", records, start + _LOG_TIME_AT, (size,))
        offsets[i:i + n] = np.arange(start, start + n * size, size)
        i += n
    return entries


class ByteSink(Protocol):
    def write(self, data: bytes) -> int: ...
    def tell(self) -> int: ...
    def flush(self) -> None: ...


class McapStreamWriter:
    """Chunked MCAP with constant memory (module docstring). `compression`: "zstd", "lz4" or ""."""

    def __init__(self, sink: ByteSink, *, chunk_size: int = 4 * 1024 * 1024,
                 compression: str = "zstd") -> None:
        if compression not in _COMPRESSORS:
            raise ValueError(f"compression must be one of {sorted(_COMPRESSORS)}, "
                             f"got {compression!r}")
        self._sink = sink
        self._chunk_size = chunk_size
        self._compression = compression
        self._compress = _COMPRESSORS[compression]
        self._out = RecordBuilder()  # records bound for the data section
        self._chunk = RecordBuilder()  # the open chunk's records
        self._chunk_messages = 0
        self._chunk_start = self._chunk_end = 0
        # the open chunk's message index: per channel, (first offset, count, record size) of
        # each block of its messages (`_index_entries` expands them when the chunk closes)
        self._message_index: dict[int, list[tuple[int, int, int]]] = {}
        self._schemas: dict[int, Schema] = {}
        self._channels: dict[int, Channel] = {}
        self._metadata_index: list[MetadataIndex] = []  # a few per run
        self._counts: defaultdict[int, int] = defaultdict(int)
        self._messages = 0
        self._chunks = 0
        self._start_time = self._end_time = 0
        self._chunk_index = tempfile.TemporaryFile()  # serialized ChunkIndex records

    # ---- data section
    def start(self, profile: str = "", library: str = "") -> None:
        self._sink.write(MAGIC)
        Header(profile=profile, library=library).write(self._out)
        self._emit()

    def register_schema(self, name: str, encoding: str, data: bytes) -> int:
        schema = Schema(id=len(self._schemas) + 1, data=data, encoding=encoding, name=name)
        self._schemas[schema.id] = schema
        schema.write(self._chunk)
        return schema.id

    def register_channel(self, topic: str, message_encoding: str, schema_id: int,
                         metadata: Mapping[str, str] | None = None) -> int:
        channel = Channel(id=len(self._channels) + 1, topic=topic,
                          message_encoding=message_encoding, schema_id=schema_id,
                          metadata=dict(metadata or {}))
        self._channels[channel.id] = channel
        channel.write(self._chunk)
        return channel.id

    def add_message(self, channel_id: int, log_time: int, data: bytes, publish_time: int,
                    sequence: int = 0) -> None:
        """One message: `add_messages` with one payload."""
        self.add_messages(channel_id, log_time, data, publish_time, sequence)

    def add_messages(self, channel_id: int, log_times: int | np.ndarray,
                     data: np.ndarray | bytes, publish_times: int | np.ndarray | None = None,
                     sequence: int = 0) -> None:
        """Append N messages of one channel to the open chunk, in order.

        `data`: the payloads, row i (along the first axis) of an array being message i's (a
        structured array of samples, an (N, size) uint8 array, ...), or one bytes payload.
        `log_times`, `publish_times` (default: the log times): ns, one per message or one for
        all. The chunk closes after the block if it has grown past `chunk_size`."""
        rows = _payload_rows(data)
        n = len(rows)
        if n == 0:
            return
        if isinstance(log_times, int):  # one time for all: no numpy reductions
            lo = hi = log_times
        else:
            lo, hi = int(np.min(log_times)), int(np.max(log_times))
        if lo < 0:
            raise ValueError(f"log times must be >= 0 ns, got {lo}")
        rec = np.empty(n, _message_dtype(rows.shape[1]))
        rec["opcode"] = Opcode.MESSAGE
        rec["length"] = _MESSAGE_CONTENT + rows.shape[1]
        rec["channel_id"] = channel_id
        rec["sequence"] = sequence
        rec["log_time"] = log_times
        rec["publish_time"] = log_times if publish_times is None else publish_times
        if rows.shape[1]:
            rec["data"] = rows
        if self._messages == 0:
            self._start_time = self._end_time = lo
        self._start_time = min(self._start_time, lo)
        self._end_time = max(self._end_time, hi)
        self._counts[channel_id] += n
        self._messages += n
        if self._chunk_messages == 0:
            self._chunk_start = self._chunk_end = lo
        self._chunk_start = min(self._chunk_start, lo)
        self._chunk_end = max(self._chunk_end, hi)
        self._chunk_messages += n
        # the block's records start at the chunk's current length (RecordBuilder.count)
        self._message_index.setdefault(channel_id, []).append(
            (self._chunk.count, n, rec.itemsize))
        self._chunk.write(rec.tobytes())
        if self._chunk.count > self._chunk_size:
            self._close_chunk()

    def add_metadata(self, name: str, data: Mapping[str, str]) -> None:
        self._close_chunk()
        self._emit()
        offset = self._sink.tell()
        Metadata(name=name, metadata=dict(data)).write(self._out)
        self._metadata_index.append(MetadataIndex(offset=offset, length=self._out.count,
                                                  name=name))
        self._emit()

    def flush(self) -> None:
        """Close the open chunk (if it has messages) and hand everything to the sink."""
        self._close_chunk()
        self._emit()
        self._sink.flush()

    def _emit(self) -> None:
        self._sink.write(self._out.end())

    def _close_chunk(self) -> None:
        if self._chunk_messages == 0:
            return
        records = self._chunk.end()
        data = self._compress(records)
        self._emit()
        chunk_offset = self._sink.tell()
        Chunk(compression=self._compression, data=data, message_start_time=self._chunk_start,
              message_end_time=self._chunk_end, uncompressed_crc=zlib.crc32(records),
              uncompressed_size=len(records)).write(self._out)
        chunk_length = self._out.count
        index_offsets = {}
        for channel_id, blocks in self._message_index.items():  # as MessageIndex.write
            entries = _index_entries(records, blocks)
            index_offsets[channel_id] = chunk_offset + self._out.count
            self._out.write(_INDEX_HEAD.pack(Opcode.MESSAGE_INDEX, 2 + 4 + entries.nbytes,
                                             channel_id, entries.nbytes))
            self._out.write(entries.tobytes())
        index = ChunkIndex(
            message_start_time=self._chunk_start, message_end_time=self._chunk_end,
            chunk_start_offset=chunk_offset, chunk_length=chunk_length,
            message_index_offsets=index_offsets,
            message_index_length=self._out.count - chunk_length,
            compression=self._compression, compressed_size=len(data),
            uncompressed_size=len(records))
        spool = RecordBuilder()
        index.write(spool)
        self._chunk_index.write(spool.end())
        self._emit()
        self._chunks += 1
        self._chunk_messages = 0
        self._message_index = {}

    # ---- summary
    def finish(self) -> None:
        """Close the last chunk, write the summary and the footer, and flush the sink."""
        self._close_chunk()
        DataEnd(data_section_crc=0).write(self._out)
        self._emit()
        summary_start = self._sink.tell()
        crc = 0
        offsets: list[SummaryOffset] = []

        def group(opcode: Opcode, write: Callable[[Any], None]) -> None:
            nonlocal crc
            start = self._sink.tell()
            write(self._out)
            data = self._out.end()
            crc = zlib.crc32(data, crc)
            self._sink.write(data)
            if opcode == Opcode.CHUNK_INDEX:
                self._chunk_index.seek(0)
                while block := self._chunk_index.read(1 << 20):
                    crc = zlib.crc32(block, crc)
                    self._sink.write(block)
            offsets.append(SummaryOffset(group_opcode=opcode, group_start=start,
                                         group_length=self._sink.tell() - start))

        group(Opcode.SCHEMA, lambda b: [s.write(b) for s in self._schemas.values()])
        group(Opcode.CHANNEL, lambda b: [c.write(b) for c in self._channels.values()])
        group(Opcode.STATISTICS, Statistics(
            attachment_count=0, channel_count=len(self._channels),
            channel_message_counts=dict(self._counts), chunk_count=self._chunks,
            message_count=self._messages, message_end_time=self._end_time,
            message_start_time=self._start_time, metadata_count=len(self._metadata_index),
            schema_count=len(self._schemas)).write)
        group(Opcode.CHUNK_INDEX, lambda b: None)
        group(Opcode.METADATA_INDEX, lambda b: [m.write(b) for m in self._metadata_index])
        offset_start = self._sink.tell()
        for o in offsets:
            o.write(self._out)
        data = self._out.end()
        crc = zlib.crc32(data, crc)
        self._sink.write(data)
        crc = zlib.crc32(struct.pack("<BQQQ", Opcode.FOOTER, 20, summary_start, offset_start),
                         crc)
        Footer(summary_start=summary_start, summary_offset_start=offset_start,
               summary_crc=crc).write(self._out)
        self._emit()
        self._sink.write(MAGIC)
        self._sink.flush()
        self._chunk_index.close()

    def close_spool(self) -> None:
        """Drop the spooled chunk index without a summary (the log stays readable as a stream)."""
        self._chunk_index.close()

