"""`RunLogWriter`: records a run into an MCAP file (format in `brahma.logs.schema`) from a
real-time loop without blocking it.

The caller's methods only check their arguments, pack the samples and put them on a queue; a
background thread owns the MCAP writer. Samples travel in blocks: `write_samples` takes N
samples of one signal (ticks, times, values arrays), checks them once and queues them as one
numpy array of packed samples (queue items of at most 256), which the thread appends to the
open chunk as N MCAP messages with a few numpy operations (`McapStreamWriter.add_messages`).
`write_sample` queues a 1-sample block, packed with `struct`. Per sample, blocks of 20 cost
the caller and the thread together about a tenth of the CPU of one `write_sample` per sample,
blocks of 200 under a thirtieth (`bench/bench_logs_write.py`), nearly all of it holding the
GIL: code that shares the interpreter with a real-time loop should write blocks, as the log
pump does. Every sample of a block has the same log time (one `time.time_ns()` per call).

Every `flush_interval_s` (default 50 ms) the thread closes the current chunk and hands
everything to the OS in one write, so a `kill -9` of the process loses at most the last flush
interval (plus the thread's scheduling delay), and what is on disk ends on a record boundary
except if the kill hits that write. No fsync: a crash of the process is covered, a crash of the
OS is not.

If the thread falls behind by more than `max_pending` samples (queued, not yet in a chunk),
`overflow="drop"` (the default, for real-time loops) drops new samples instead of growing the
queue: a block keeps as many of its first samples as fit and drops the rest, counted in
`dropped` (samples) and in the `brahma.run_end` metadata; `write_samples` returns how many it
kept. `overflow="block"` (for offline runs faster than real time) makes the call wait for the
thread instead, queueing the block in pieces as room frees up.
The thread yields the GIL as soon as it has written 16 samples since it last did (so after
every item of 16 samples or more), so a loop waking up usually waits for it no longer than one
item's work (256 samples: about 0.1 ms) or one chunk flush, rather than an interpreter switch
interval (5 ms); `bench/bench_logs_write.py` measures the caller's cost and the thread's CPU
per sample.
"""

from __future__ import annotations

import functools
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
_YIELD_EVERY = 16  # samples the writer thread handles between two voluntary GIL releases
_ITEM_MAX = 256  # samples per queue item: the thread's longest stretch without yielding
_INT64_MAX = np.iinfo(np.int64).max
_sample_dtype = functools.lru_cache(maxsize=None)(schema.sample_dtype)


@dataclass(frozen=True)
class SignalHandle:
    """Returned by `add_signal`; pass it (or the name) to `write_samples`/`write_sample`."""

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


def _float_values(handle: SignalHandle, values: Any) -> np.ndarray:
    try:
        return np.asarray(values, dtype="<f8")
    except (TypeError, ValueError) as exc:
        raise LogError(f"signal {handle.name!r}: values must be numbers ({exc})") from None


def _shape_error(handle: SignalHandle, got: str) -> LogError:
    return LogError(f"signal {handle.name!r}: expected {len(handle.fields)} values "
                    f"{handle.fields} per sample and one tick and time each, got {got}")


def _time_error(handle: SignalHandle, detail: str) -> LogError:
    return LogError(f"signal {handle.name!r}: tick must be an int64 and t a float ({detail})")


def _json_default(value: Any) -> Any:
    if isinstance(value, np.ndarray):
        return value.tolist()
    if isinstance(value, np.generic):
        return value.item()
    raise TypeError(f"{type(value).__name__} is not JSON serializable")


class RunLogWriter:
    """Writes a run log. Use as a context manager, or call `close()`.

    `metadata`: run metadata (JSON-able values), stored in the `brahma.run` metadata record.
    `chunk_size`: uncompressed bytes after which a chunk closes before the next flush.
    """

    def __init__(self, path: str | Path, metadata: Mapping[str, Any] | None = None, *,
                 flush_interval_s: float = 0.05, max_pending: int = 100_000,
                 overflow: str = "drop", compression: str = "zstd",
                 chunk_size: int = 4 * 1024 * 1024) -> None:
        if not (flush_interval_s > 0 and math.isfinite(flush_interval_s)):
            raise LogError(f"flush_interval_s must be > 0, got {flush_interval_s!r}")
        if not (isinstance(max_pending, int) and max_pending >= 1):
            raise LogError(f"max_pending must be an int >= 1, got {max_pending!r}")
        if not (isinstance(chunk_size, int) and chunk_size >= 1):
            raise LogError(f"chunk_size must be an int >= 1, got {chunk_size!r}")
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
        self.dropped = 0  # samples
        self._queued = 0  # samples queued so far (under _lock)
        self._done = 0  # samples the thread has written to the chunk (only the thread writes it)
        self._signals: dict[str, SignalHandle] = {}
        self._queue: queue.SimpleQueue = queue.SimpleQueue()
        self._error: BaseException | None = None
        self._closed = False
        self._lock = threading.Lock()
        try:
            self._sink = _AppendSink(self.path)
        except OSError as exc:
            raise LogError(f"cannot create run log {self.path}: {exc}") from None
        self._mcap = McapStreamWriter(self._sink, chunk_size=chunk_size,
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
        """Queue one sample: a 1-sample block (`write_samples`), packed with `struct`, which
        costs the caller less than the block's array checks; False if it was dropped because
        the writer is behind (see `overflow`)."""
        self._check_open()
        handle = signal if isinstance(signal, SignalHandle) else self._signal(signal)
        arr = np.atleast_1d(_float_values(handle, values))
        if arr.shape != (len(handle.fields),):
            raise _shape_error(handle, f"values {np.shape(values)}")
        try:
            payload = schema.SAMPLE_HEADER.pack(tick, t) + arr.tobytes()
        except struct.error as exc:
            raise _time_error(handle, str(exc)) from None
        return self._enqueue(handle.index, time.time_ns(), payload, 1) == 1

    def write_samples(self, signal: SignalHandle | str, ticks: Any, times: Any,
                      values: Any) -> int:
        """Queue N samples of one signal: `ticks` (N ints), `times` (N floats, s), `values`
        (N x n_fields numbers; N numbers for a one-field signal). Returns how many were kept:
        all of them, or the first ones if the writer is behind (see `overflow`)."""
        self._check_open()
        handle = signal if isinstance(signal, SignalHandle) else self._signal(signal)
        ticks, times = np.asarray(ticks), np.asarray(times)
        n, n_fields = len(ticks) if ticks.ndim == 1 else -1, len(handle.fields)
        if n == 0 and times.shape == (0,):  # nothing to write ([] is a float array)
            return 0
        if ticks.dtype.kind not in "iu" or times.dtype.kind not in "iuf" or \
                (ticks.dtype.kind == "u" and n > 0 and ticks.max() > _INT64_MAX):
            raise _time_error(handle, f"got {ticks.dtype} ticks and {times.dtype} times")
        arr = _float_values(handle, values)
        if n_fields == 1 and arr.ndim == 1:
            arr = arr.reshape(-1, 1)
        if n < 0 or times.shape != (n,) or arr.shape != (n, n_fields):
            raise _shape_error(handle, f"ticks {ticks.shape}, times {times.shape}, values "
                                       f"{np.shape(values)}")
        block = np.empty(n, _sample_dtype(n_fields))  # the packed payloads, one per row
        block["tick"], block["t"], block["values"] = ticks, times, arr
        return self._enqueue(handle.index, time.time_ns(), block, n)

    def _enqueue(self, index: int, log_ns: int, block: np.ndarray | bytes, n: int) -> int:
        """Queue what fits of the n samples under `max_pending`, in items of at most _ITEM_MAX
        samples; drop the rest, or wait for room (overflow). `block`: the packed samples, an
        array of n rows or the bytes of one."""
        kept = 0
        while kept < n:
            with self._lock:
                room = self.max_pending - self._queued + self._done
                if room > 0:
                    k = min(room, n - kept, _ITEM_MAX)
                    self._queued += k
                    self._queue.put((_SAMPLE, index, log_ns,
                                     block if k == n else block[kept:kept + k], k))
                    kept += k
                    continue
                if not self._block:
                    self.dropped += n - kept
                    return kept
            self._check_open()  # a dead writer thread would never drain the queue
            time.sleep(1e-4)
        return kept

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

    @property
    def closed(self) -> bool:
        return self._closed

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

    @property
    def error(self) -> BaseException | None:
        """What stopped the writer thread (then nothing more is written), or None."""
        return self._error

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
        since_yield = 0  # samples written since the thread last yielded the GIL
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
                    n = self._handle(item, channels)
                    written += n
                    self._done = written  # frees room for the caller (see _enqueue)
                    since_yield += n
                    if since_yield >= _YIELD_EVERY:  # hand the GIL to the loop at a
                        time.sleep(0)  # point we choose
                        since_yield = 0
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
        """Write one queued item; the number of signal samples it held."""
        if item[0] == _REGISTER:
            channels.append(self._register(item[1]))
            return 0
        kind, channel, log_ns, payload = item[:4]
        if kind == _SAMPLE:  # (_SAMPLE, signal index, log time, samples, how many)
            self._mcap.add_messages(channels[channel], log_ns, payload)
            return item[4]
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

