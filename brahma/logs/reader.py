"""Read run logs (format in `brahma.logs.schema`) into numpy arrays, including logs cut short by
a crash.

A log whose writer was killed has no summary and no footer, and its last record may be
partial. The reader first finds the end of the last complete top-level record (a scan of the
9-byte record headers), then reads that prefix sequentially with mcap's `StreamReader`; a
partial tail (at most the last flush interval) is ignored and reported as `complete=False`.
With mcap's own API, such a file is read by `mcap.reader.NonSeekingReader(f)
.iter_messages(log_time_order=False)`, which yields every complete message and then raises at
the cut (`make_reader` on a file picks the seeking reader, which needs the footer).
"""

from __future__ import annotations

import io
import json
import struct
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, NamedTuple

import numpy as np
from mcap.exceptions import EndOfFile, McapError
from mcap.opcode import Opcode
from mcap.records import Channel, Message, Metadata
from mcap.stream_reader import StreamReader

from brahma.logs import schema
from brahma.logs.errors import LogError

_MAGIC = bytes([137, 77, 67, 65, 80, 48, 13, 10])
_RECORD_HEADER = struct.Struct("<BQ")


class Signal(NamedTuple):
    ticks: np.ndarray  # int64, (N,)
    t: np.ndarray  # float64 s, (N,)
    values: np.ndarray  # float64, (N, n_fields)


class ParamChange(NamedTuple):
    name: str
    version: int
    tick: int
    t: float | None
    value: Any
    log_time_ns: int


@dataclass
class RunLog:
    signals: dict[str, Signal]
    fields: dict[str, tuple[str, ...]]
    params: list[ParamChange]
    timing: list[dict[str, Any]]
    metadata: dict[str, Any]  # the brahma.run record, values decoded from JSON
    end: dict[str, Any] | None  # the brahma.run_end record; None if the writer did not close
    complete: bool  # the file has its footer (False: cut short, e.g. by a crash)
    size_bytes: int = 0
    read_bytes: int = 0  # bytes up to the end of the last complete record
    other_topics: list[str] = field(default_factory=list)


def read_log(path: str | Path) -> RunLog:
    """Everything in a run log."""
    path = Path(path)
    try:
        with open(path, "rb") as f:
            size = f.seek(0, io.SEEK_END)
            valid, complete = _valid_prefix(f, size, path)
            f.seek(0)
            return _decode(_records(io.BufferedReader(_Prefix(f, valid)), complete), path,
                           complete, size, valid)
    except OSError as exc:
        raise LogError(f"cannot read run log {path}: {exc}") from None


def read_signals(path: str | Path) -> dict[str, Signal]:
    """{signal name: (ticks, t, values)} of a run log."""
    return read_log(path).signals


def read_params(path: str | Path) -> list[ParamChange]:
    """The parameter-change log, in order of writing."""
    return read_log(path).params


def read_timing(path: str | Path) -> list[dict[str, Any]]:
    """The timing-statistics snapshots, in order of writing."""
    return read_log(path).timing


class _Prefix(io.RawIOBase):
    """The first `length` bytes of a binary file."""

    def __init__(self, f: Any, length: int) -> None:
        self._f, self._left = f, length

    def readable(self) -> bool:
        return True

    def readinto(self, buf: Any) -> int:
        n = self._f.readinto(memoryview(buf)[: min(len(buf), self._left)])
        self._left -= n
        return n


def _valid_prefix(f: Any, size: int, path: Path) -> tuple[int, bool]:
    """(bytes up to the end of the last complete record, whether the footer is there)."""
    f.seek(0)
    if f.read(len(_MAGIC)) != _MAGIC:
        raise LogError(f"{path} is not an MCAP file (bad magic)")
    pos = len(_MAGIC)
    while pos + _RECORD_HEADER.size <= size:
        f.seek(pos)
        opcode, length = _RECORD_HEADER.unpack(f.read(_RECORD_HEADER.size))
        end = pos + _RECORD_HEADER.size + length
        if end > size:
            break
        pos = end
        if opcode == Opcode.FOOTER:
            f.seek(pos)
            if f.read(len(_MAGIC)) == _MAGIC:
                return pos + len(_MAGIC), True
            return pos, False
    return pos, False


def _records(stream: Any, complete: bool) -> Any:
    """The records of the prefix; without a footer the stream simply ends."""
    reader = StreamReader(stream)
    it = reader.records
    while True:
        try:
            record = next(it)
        except StopIteration:
            return
        except EndOfFile:
            if complete:
                raise
            return
        yield record


def _decode(records: Any, path: Path, complete: bool, size: int, valid: int) -> RunLog:
    channels: dict[int, Channel] = {}
    chunks: dict[int, list[bytes]] = {}
    params: list[ParamChange] = []
    timing: list[dict[str, Any]] = []
    metadata: dict[str, Any] = {}
    end: dict[str, Any] | None = None
    try:
        for record in records:
            if isinstance(record, Channel):
                channels[record.id] = record
                chunks.setdefault(record.id, [])
            elif isinstance(record, Message):
                topic = channels[record.channel_id].topic
                if topic == schema.PARAMS_TOPIC:
                    d = json.loads(record.data)
                    params.append(ParamChange(d["name"], d["version"], d["tick"], d.get("t"),
                                              d["value"], record.log_time))
                elif topic == schema.TIMING_TOPIC:
                    timing.append(json.loads(record.data))
                else:
                    chunks[record.channel_id].append(record.data)
            elif isinstance(record, Metadata):
                decoded = {k: json.loads(v) for k, v in record.metadata.items()}
                if record.name == schema.RUN_METADATA:
                    metadata = decoded
                elif record.name == schema.RUN_END_METADATA:
                    end = decoded
    except (McapError, KeyError, ValueError, struct.error) as exc:
        raise LogError(f"run log {path} is corrupt: {exc!r}") from None
    signals: dict[str, Signal] = {}
    fields: dict[str, tuple[str, ...]] = {}
    other: list[str] = []
    for cid, ch in channels.items():
        if not ch.topic.startswith(schema.SIGNAL_TOPIC_PREFIX):
            if ch.topic not in (schema.PARAMS_TOPIC, schema.TIMING_TOPIC):
                other.append(ch.topic)
            continue
        name = ch.topic[len(schema.SIGNAL_TOPIC_PREFIX):]
        try:
            names = tuple(json.loads(ch.metadata["fields"]))
            data = np.frombuffer(b"".join(chunks[cid]), dtype=schema.sample_dtype(len(names)))
        except (KeyError, ValueError) as exc:
            raise LogError(f"run log {path}: signal {name!r} is corrupt: {exc!r}") from None
        signals[name] = Signal(data["tick"].copy(), data["t"].copy(), data["values"].copy())
        fields[name] = names
    return RunLog(signals, fields, params, timing, metadata, end, complete, size, valid, other)
