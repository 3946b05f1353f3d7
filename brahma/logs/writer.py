"""`RunLogWriter`: records a run into an MCAP file (format in `brahma.logs.schema`) from a
real-time loop without blocking it.

The caller's methods only check their arguments, pack the message and put it on a queue
(about a microsecond); a background thread owns the MCAP writer. Every `flush_interval_s`
(default 50 ms) the thread closes the current chunk and hands everything to the OS in one
write, so a `kill -9` of the process loses at most the last flush interval (plus the thread's
scheduling delay), and what is on disk ends on a record boundary except if the kill hits that
write. No fsync: a crash of the process is covered, a crash of the OS is not.

If the thread falls behind by more than `max_pending` messages, `overflow="drop"` (the
default, for real-time loops) drops new samples (counted in `dropped` and in the
`brahma.run_end` metadata) instead of growing the queue; `overflow="block"` (for offline runs
faster than real time) makes `write_sample` wait for the thread instead.
The thread yields the GIL every 16 messages, so a loop waking up usually waits for it no longer
than 16 messages' work or one chunk flush, rather than an interpreter switch interval (5 ms);
`bench/bench_logs_write.py` measures the caller's cost.
"""

from __future__ import annotations

import json
import math
import os
import queue
import struct
import threading
import time
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from brahma import __version__
from brahma.logs import schema
from brahma.logs.errors import LogError
from brahma.logs.mcap_stream import McapStreamWriter
from brahma.rt.threads import NamedThread

_COMPRESSION = {"zstd": "zstd", "lz4": "lz4", "none": ""}
_SAMPLE, _JSON, _REGISTER, _CLOSE = range(4)


@dataclass(frozen=True)
class SignalHandle:
    """Returned by `add_signal`; pass it (or the name) to `write_sample`."""

    name: str
    fields: tuple[str, ...]
    index: int  # registration order, the writer thread's channel slot


class _AppendSink:
    """The byte stream given to mcap's Writer: buffers in memory, one `os.write` per flush."""

    def __init__(self, path: Path) -> None:
        self._fd = os.open(path, os.O_WRONLY | os.O_CREAT | os.O_TRUNC, 0o644)
        self._buf = bytearray()
        self._written = 0

    def write(self, data: bytes) -> int:
        self._buf += data
        return len(data)

    def tell(self) -> int:
        return self._written + len(self._buf)

    def flush(self) -> None:
        with memoryview(self._buf) as view:
            done = 0
            while done < len(view):
                done += os.write(self._fd, view[done:])
        self._written += len(self._buf)
        self._buf.clear()

    def close(self) -> None:
        self.flush()
        os.close(self._fd)


def _json_text(value: Any, what: str) -> str:
    try:
        return json.dumps(value, allow_nan=False, default=_json_default)
    except (TypeError, ValueError) as exc:
        raise LogError(f"{what}: not representable as JSON ({exc})") from None


def _json_default(value: Any) -> Any:
    if isinstance(value, np.ndarray):
        return value.tolist()
    if isinstance(value, np.generic):
        return value.item()
    raise TypeError(f"{type(value).__name__} is not JSON serializable")


class RunLogWriter:
    """Writes a run log. Use as a context manager, or call `close()`.

    `metadata`: run metadata (JSON-able values), stored in the `brahma.run` metadata record.
    """

    def __init__(self, path: str | Path, metadata: Mapping[str, Any] | None = None, *,
                 flush_interval_s: float = 0.05, max_pending: int = 100_000,
                 overflow: str = "drop", compression: str = "zstd") -> None:
        if not (flush_interval_s > 0 and math.isfinite(flush_interval_s)):
            raise LogError(f"flush_interval_s must be > 0, got {flush_interval_s!r}")
        if not (isinstance(max_pending, int) and max_pending >= 1):
            raise LogError(f"max_pending must be an int >= 1, got {max_pending!r}")
        if overflow not in ("drop", "block"):
            raise LogError(f"overflow must be 'drop' or 'block', got {overflow!r}")
        if compression not in _COMPRESSION:
            raise LogError(f"compression must be one of {sorted(_COMPRESSION)}, "
                           f"got {compression!r}")
        run_meta = {str(k): _json_text(v, f"metadata {k!r}") for k, v in
                    (metadata or {}).items()}
        self.path = Path(path)
        self.flush_interval_s = float(flush_interval_s)
        self.max_pending = max_pending
        self._block = overflow == "block"
        self.dropped = 0
        self._signals: dict[str, SignalHandle] = {}
        self._queue: queue.SimpleQueue = queue.SimpleQueue()
        self._error: BaseException | None = None
        self._closed = False
        self._lock = threading.Lock()
        try:
            self._sink = _AppendSink(self.path)
        except OSError as exc:
            raise LogError(f"cannot create run log {self.path}: {exc}") from None
        self._mcap = McapStreamWriter(self._sink, chunk_size=4 * 1024 * 1024,
                                      compression=_COMPRESSION[compression])
        self._mcap.start(profile="", library=f"brahma {__version__}")
        self._mcap.add_metadata(schema.RUN_METADATA, run_meta)
        self._params_channel = self._json_channel(schema.PARAMS_TOPIC, schema.PARAMS_SCHEMA,
                                                  "brahma_param_change")
        self._timing_channel = self._json_channel(schema.TIMING_TOPIC, schema.TIMING_SCHEMA,
                                                  "brahma_timing")
        self._mcap.flush()
        self._thread = NamedThread(target=self._run, name=f"RunLogWriter({self.path.name})",
                                        daemon=True)
        self._thread.start()

    # -- caller side (the real-time loop) -------------------------------------------------------
    def add_signal(self, name: str, fields: Sequence[str] | int) -> SignalHandle:
        """Register a tapped signal with named float fields (or n fields named v0..v{n-1})."""
        self._check_open()
        names = tuple(f"v{i}" for i in range(fields)) if isinstance(fields, int) \
            else tuple(fields)
        schema.check_signal(name, names)
        with self._lock:  # the index must match the order the thread sees registrations in
            if name in self._signals:
                raise LogError(f"signal {name!r} is already registered")
            handle = SignalHandle(name, names, len(self._signals))
            self._signals[name] = handle
            self._queue.put((_REGISTER, handle))
        return handle

    def write_sample(self, signal: SignalHandle | str, tick: int, t: float,
                     values: Any) -> bool:
        """Queue one sample; False if it was dropped because the writer is behind (see
        `overflow`)."""
        self._check_open()
        handle = signal if isinstance(signal, SignalHandle) else self._signal(signal)
        try:
            arr = np.atleast_1d(np.asarray(values, dtype="<f8"))
        except (TypeError, ValueError) as exc:
            raise LogError(f"signal {handle.name!r}: values must be numbers ({exc})") from None
        if arr.shape != (len(handle.fields),):
            raise LogError(f"signal {handle.name!r}: expected {len(handle.fields)} values "
                           f"{handle.fields}, got shape {np.shape(values)}")
        try:
            payload = schema.SAMPLE_HEADER.pack(tick, t) + arr.tobytes()
        except struct.error as exc:
            raise LogError(f"signal {handle.name!r}: tick must be an int64 and t a float "
                           f"({exc})") from None
        if self._queue.qsize() >= self.max_pending:
            if not self._block:
                with self._lock:
                    self.dropped += 1
                return False
            while self._queue.qsize() >= self.max_pending:
                self._check_open()  # a dead writer thread would never drain the queue
                time.sleep(1e-4)
        self._queue.put((_SAMPLE, handle.index, time.time_ns(), payload))
        return True

    def write_param(self, name: str, version: int, tick: int, value: Any,
                    t: float | None = None) -> None:
        """Record a parameter change (the parameter server's name, version, tick, new value)."""
        self._check_open()
        if not isinstance(name, str) or not name:
            raise LogError(f"parameter name must be a non-empty str, got {name!r}")
        for what, v in (("version", version), ("tick", tick)):
            if isinstance(v, bool) or not isinstance(v, int | np.integer):
                raise LogError(f"parameter {name!r}: {what} must be an int, got {v!r}")
        doc = {"name": name, "version": int(version), "tick": int(tick),
               "t": None if t is None else float(t), "value": value}
        text = _json_text(doc, f"parameter {name!r}")
        self._queue.put((_JSON, self._params_channel, time.time_ns(), text.encode()))

    def write_timing(self, stats: Mapping[str, Any]) -> None:
        """Record a snapshot of timing statistics (a JSON-able mapping)."""
        self._check_open()
        if not isinstance(stats, Mapping):
            raise LogError(f"timing statistics must be a mapping, got {type(stats).__name__}")
        text = _json_text(dict(stats), "timing statistics")
        self._queue.put((_JSON, self._timing_channel, time.time_ns(), text.encode()))

    def close(self) -> None:
        """Drain the queue, write the summary and footer, close the file. Idempotent."""
        if self._closed:
            return
        self._closed = True
        self._queue.put((_CLOSE, self.dropped))
        self._thread.join()
        if self._error is not None:
            raise LogError(f"run log {self.path}: writer thread failed: {self._error!r}")

    def __enter__(self) -> RunLogWriter:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()

    def _signal(self, name: str) -> SignalHandle:
        try:
            return self._signals[name]
        except KeyError:
            raise LogError(f"unknown signal {name!r}; registered: "
                           f"{', '.join(self._signals) or 'none'}") from None

    def _check_open(self) -> None:
        if self._closed:
            raise LogError(f"run log {self.path} is closed")
        if self._error is not None:
            raise LogError(f"run log {self.path}: writer thread failed: {self._error!r}")

    # -- writer thread --------------------------------------------------------------------------
    def _json_channel(self, topic: str, schema_data: bytes, schema_name: str) -> int:
        sid = self._mcap.register_schema(schema_name, "jsonschema", schema_data)
        return self._mcap.register_channel(topic, "json", sid)

    def _run(self) -> None:
        channels: list[int] = []  # mcap channel id per signal index
        written = 0
        try:
            next_flush = time.monotonic() + self.flush_interval_s
            while True:
                timeout = next_flush - time.monotonic()
                try:
                    item = self._queue.get(timeout=timeout) if timeout > 0 \
                        else self._queue.get_nowait()
                except queue.Empty:
                    item = None
                if item is not None:
                    if item[0] == _CLOSE:
                        self._finish(written, dropped=item[1])
                        return
                    written += self._handle(item, channels)
                    if written % 16 == 0:  # hand the GIL to the loop at a point we choose
                        time.sleep(0)
                now = time.monotonic()
                if now >= next_flush:
                    self._mcap.flush()  # closes the chunk, then the sink's one os.write
                    next_flush = now + self.flush_interval_s
        except BaseException as exc:  # the caller sees it on its next call or at close
            self._error = exc
            self._mcap.close_spool()
            try:
                self._sink.close()
            except OSError:
                pass

    def _handle(self, item: tuple, channels: list[int]) -> int:
        """Write one queued item; 1 if it was a signal sample."""
        if item[0] == _REGISTER:
            channels.append(self._register(item[1]))
            return 0
        _, channel, log_ns, payload = item
        if item[0] == _SAMPLE:
            self._mcap.add_message(channels[channel], log_ns, payload, log_ns)
            return 1
        self._mcap.add_message(channel, log_ns, payload, log_ns)
        return 0

    def _register(self, handle: SignalHandle) -> int:
        sid = self._mcap.register_schema(f"brahma_signal/{handle.name}", "ros1msg",
                                         schema.signal_schema(handle.fields))
        return self._mcap.register_channel(
            schema.SIGNAL_TOPIC_PREFIX + handle.name, "ros1", sid,
            {"fields": json.dumps(list(handle.fields))})

    def _finish(self, written: int, dropped: int) -> None:
        self._mcap.flush()  # the last chunk first, so run_end is never ahead of the data
        self._mcap.add_metadata(schema.RUN_END_METADATA, {
            "samples_written": json.dumps(written), "samples_dropped": json.dumps(dropped),
            "closed_unix_ns": json.dumps(time.time_ns())})
        self._mcap.finish()
        self._sink.close()

