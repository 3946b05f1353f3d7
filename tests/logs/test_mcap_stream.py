"""The constant-memory MCAP writer: files that mcap's own readers (indexed and streaming) read
back exactly, and memory that does not grow with the number of chunks."""

import io
import struct
import tracemalloc

import numpy as np
import pytest
from mcap.data_stream import ReadDataStream, RecordBuilder
from mcap.opcode import Opcode
from mcap.reader import NonSeekingReader, make_reader
from mcap.records import Chunk, Message, MessageIndex
from mcap.stream_reader import get_chunk_data_stream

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


SAMPLE = np.dtype([("tick", "<i8"), ("t", "<f8"), ("values", "<f8", (3,))])


def write_blocks(sink, chunk_size, compression, one_by_one=False):
    """Three channels in interleaved blocks: structured-array payloads with one log time per
    block (/a) or per message (/b), (N, 5) uint8 payloads (/c), and single JSON-ish messages
    of varying size (/d). Returns the expected (topic, log_time, payload) in writing order."""
    w = McapStreamWriter(sink, chunk_size=chunk_size, compression=compression)
    w.start(library="test")
    ids = {t: w.register_channel(t, "raw", w.register_schema(t, "raw", b"")) for t in "abcd"}
    rng = np.random.default_rng(5)
    expected, t0 = [], 1_000
    for k in range(120):
        n = int(rng.integers(1, 40))
        topic = "abc"[k % 3]
        if topic == "c":
            block = rng.integers(0, 256, (n, 5), dtype=np.uint8)
        else:
            block = np.zeros(n, SAMPLE)
            block["tick"] = np.arange(n) + k * 100
            block["values"] = rng.standard_normal((n, 3))
        times = t0 if topic == "a" else t0 + np.arange(n) * 5
        if one_by_one:
            for i in range(n):
                w.add_message(ids[topic], int(np.broadcast_to(times, n)[i]),
                              block[i].tobytes(), int(np.broadcast_to(times, n)[i]))
        else:
            w.add_messages(ids[topic], times, block)
        expected += [(topic, int(lt), row.tobytes())
                     for lt, row in zip(np.broadcast_to(times, n), block, strict=True)]
        t0 += 5 * n
        if k % 10 == 0:
            text = f'{{"k": {k}, "pad": "{"x" * k}"}}'.encode()
            w.add_message(ids["d"], t0, text, t0)
            expected.append(("d", t0, text))
        if k % 25 == 0:
            w.flush()
    w.finish()
    return expected


def read_chunk(f, chunk_index):
    """The chunk's records: [(offset in the uncompressed records, opcode, raw bytes)]."""
    f.seek(chunk_index.chunk_start_offset + 9)
    chunk = Chunk.read(ReadDataStream(f))
    stream, size = get_chunk_data_stream(chunk, validate_crc=True)
    out = []
    while stream.count < size:
        offset, opcode, length = stream.count, stream.read1(), stream.read8()
        out.append((offset, opcode, struct.pack("<BQ", opcode, length) + stream.read(length)))
    return out


@pytest.mark.parametrize("compression", ["", "zstd"])
def test_blocks_summary_and_message_indexes(compression):
    sink = Sink()
    expected = write_blocks(sink, chunk_size=1500, compression=compression)
    f = io.BytesIO(sink.getvalue())
    reader = make_reader(f, validate_crcs=True)
    summary = reader.get_summary()
    stats = summary.statistics
    topic_id = {c.topic: c.id for c in summary.channels.values()}
    assert stats.message_count == len(expected)
    assert stats.channel_message_counts == {
        topic_id[t]: sum(e[0] == t for e in expected) for t in "abcd"}
    assert stats.message_start_time == min(e[1] for e in expected)
    assert stats.message_end_time == max(e[1] for e in expected)
    assert stats.chunk_count == len(summary.chunk_indexes) > 20

    seen = []
    for ci in summary.chunk_indexes:
        messages = {}  # channel id -> [(log_time, offset)]
        for offset, opcode, raw in read_chunk(f, ci):
            if opcode != Opcode.MESSAGE:
                continue
            m = Message.read(ReadDataStream(io.BytesIO(raw[9:])), len(raw) - 9)
            builder = RecordBuilder()
            m.write(builder)
            assert builder.end() == raw  # byte for byte what mcap's own Message.write makes
            assert m.sequence == 0 and m.publish_time == m.log_time
            messages.setdefault(m.channel_id, []).append((m.log_time, offset))
            seen.append((m.channel_id, m.log_time, m.data))
        assert set(ci.message_index_offsets) == set(messages)
        for channel_id, index_offset in ci.message_index_offsets.items():
            f.seek(index_offset)
            assert f.read(1)[0] == Opcode.MESSAGE_INDEX
            f.seek(8, io.SEEK_CUR)
            index = MessageIndex.read(ReadDataStream(f))
            assert index.channel_id == channel_id and index.records == messages[channel_id]
        times = [t for entries in messages.values() for t, _ in entries]
        assert (ci.message_start_time, ci.message_end_time) == (min(times), max(times))
    assert seen == [(topic_id[t], lt, data) for t, lt, data in expected]

    for topic in "abcd":  # chunks picked through the chunk indexes' message index offsets
        got = [(m.log_time, m.data) for _, _, m in reader.iter_messages(topics=[topic])]
        assert got == [(lt, data) for t, lt, data in expected if t == topic]
    streamed = NonSeekingReader(io.BytesIO(sink.getvalue()), validate_crcs=True)
    assert [(c.topic, m.log_time, m.data) for _, c, m in
            streamed.iter_messages(log_time_order=False)] == expected


@pytest.mark.parametrize("compression", ["", "zstd"])
def test_a_block_is_the_same_bytes_as_its_messages_one_by_one(compression):
    blocks, singles = Sink(), Sink()
    big = 1 << 30  # chunks close at the same flushes only
    assert write_blocks(blocks, big, compression) == write_blocks(singles, big, compression,
                                                                  one_by_one=True)
    assert blocks.getvalue() == singles.getvalue()
