"""The constant-memory MCAP writer: files that mcap's own readers (indexed and streaming) read
back exactly, and memory that does not grow with the number of chunks."""

import io
import tracemalloc

import pytest
from mcap.reader import NonSeekingReader, make_reader

from brahma.logs.mcap_stream import McapStreamWriter


class Sink(io.BytesIO):
    """A byte stream with the sink's `write`/`tell`/`flush`."""


def write(sink, chunks, per_chunk=5, compression="zstd"):
    w = McapStreamWriter(sink, compression=compression)
    w.start(profile="", library="test")
    w.add_metadata("run", {"rig": "sil"})
    a = w.register_channel("/a", "raw", w.register_schema("A", "raw", b""))
    b = w.register_channel("/b", "json", w.register_schema("B", "jsonschema", b"{}"),
                           {"k": "v"})
    for c in range(chunks):
        for i in range(per_chunk):
            t = c * per_chunk + i
            w.add_message(a if i % 2 else b, t, t.to_bytes(4, "little"), t)
        w.flush()
    w.add_metadata("end", {"n": str(chunks * per_chunk)})
    w.finish()
    return w


@pytest.mark.parametrize("compression", ["zstd", "lz4", ""])
def test_mcap_readers_read_it_back(compression):
    sink = Sink()
    write(sink, chunks=40, compression=compression)
    data = sink.getvalue()
    indexed = make_reader(io.BytesIO(data))  # seeks the summary and the chunk indexes
    summary = indexed.get_summary()
    assert summary.statistics.message_count == 200 and summary.statistics.chunk_count == 40
    assert len(summary.chunk_indexes) == 40
    assert {c.topic for c in summary.channels.values()} == {"/a", "/b"}
    got = [(ch.topic, m.log_time, int.from_bytes(m.data, "little"))
           for _, ch, m in indexed.iter_messages(log_time_order=False)]
    assert [t for _, t, _ in got] == list(range(200))
    assert all(v == t for _, t, v in got)
    assert [(ch, t) for ch, t, _ in got][:2] == [("/b", 0), ("/a", 1)]
    streamed = [m.log_time for _, _, m in
                NonSeekingReader(io.BytesIO(data), validate_crcs=True).iter_messages()]
    assert streamed == list(range(200))
    assert [m.name for m in indexed.iter_metadata()] == ["run", "end"]


def test_bad_compression_is_refused():
    with pytest.raises(ValueError, match="compression"):
        McapStreamWriter(Sink(), compression="gzip")


class NullSink:
    def __init__(self):
        self.n = 0

    def write(self, data):
        self.n += len(data)
        return len(data)

    def tell(self):
        return self.n

    def flush(self):
        pass


def test_memory_does_not_grow_with_chunks():
    """mcap's Writer keeps ~1 KB per chunk until finish; this one spools it to disk."""
    w = McapStreamWriter(NullSink())
    w.start()
    ids = [w.register_channel(f"/s{i}", "raw", 0) for i in range(20)]
    payload = bytes(200)

    def chunks(n, t0):
        for c in range(n):
            for i in ids:
                w.add_message(i, t0 + c, payload, t0 + c)
            w.flush()

    chunks(200, 0)  # warm-up
    tracemalloc.start()
    try:
        base = tracemalloc.get_traced_memory()[0]
        chunks(4000, 200)
        grown = tracemalloc.get_traced_memory()[0] - base
    finally:
        tracemalloc.stop()
    assert grown < 64 * 1024, f"{grown} bytes kept over 4000 chunks"
    w.finish()
