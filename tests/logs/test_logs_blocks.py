"""Block writes (`RunLogWriter.write_samples`, `LogPump.drain`): the same file contents as one
call per sample, read back by the project's reader and by the mcap library; overflow counts
samples."""

import io
import threading
import time

import numpy as np
import pytest
from mcap.reader import make_reader

from brahma.hil.logpump import LogPump
from brahma.logs import LogError, RunLogWriter, read_log
from brahma.logs.schema import SAMPLE_HEADER
from brahma.rt.taps import TapSet

RNG = np.random.default_rng(11)
FIELDS = {"plant/theta": ("a", "b", "c"), "u": ("v0",), "link/q": ("x", "y")}
N = {"plant/theta": 900, "u": 450, "link/q": 700}
DATA = {name: (np.arange(n, dtype=np.int64) * 3 - 7,  # ticks, times, values
               np.arange(n) * 1e-3 + 0.25,
               RNG.standard_normal((n, len(FIELDS[name]))) * 1e3)
        for name, n in N.items()}
DATA["plant/theta"][2][4] = [np.nan, np.inf, -0.0]


def blocks(seed=3):
    """(signal, start, stop) blocks of random sizes covering every signal, interleaved."""
    rng = np.random.default_rng(seed)
    cursor, out = dict.fromkeys(N, 0), []
    while any(cursor[s] < N[s] for s in N):
        name = rng.choice([s for s in N if cursor[s] < N[s]])
        stop = min(N[name], cursor[name] + int(rng.integers(1, 60)))
        out.append((name, cursor[name], stop))
        cursor[name] = stop
    return out


def write_log(path, block_writes, compression):
    # 3 kB chunks: many chunks, some closing in the middle of a block's neighbours
    with RunLogWriter(path, {"run": 1}, compression=compression, chunk_size=3000) as w:
        handles = {name: w.add_signal(name, FIELDS[name]) for name in N}
        for name, a, b in blocks():
            ticks, times, values = (x[a:b] for x in DATA[name])
            if block_writes:
                values = values[:, 0] if name == "u" else values  # (N,) for one field
                assert w.write_samples(handles[name], ticks, times, values) == b - a
            else:
                for i in range(b - a):
                    assert w.write_sample(name, int(ticks[i]), float(times[i]), values[i])
            if a == 0:
                w.write_param("k", 1, int(ticks[0]), name)  # JSON messages in between
    return path


def payloads(name, a=0, b=None):
    ticks, times, values = (x[a:b] for x in DATA[name])
    return [SAMPLE_HEADER.pack(int(k), float(t)) + v.astype("<f8").tobytes()
            for k, t, v in zip(ticks, times, values, strict=True)]


@pytest.mark.parametrize("compression", ["none", "zstd"])
def test_block_and_single_writes_read_back_the_same(tmp_path, compression):
    single = write_log(tmp_path / "single.mcap", False, compression)
    block = write_log(tmp_path / "block.mcap", True, compression)
    logs = [read_log(single), read_log(block)]
    for log in logs:
        assert log.complete and log.fields == FIELDS
        assert log.end["samples_written"] == sum(N.values()) and log.end["samples_dropped"] == 0
        assert [p.value for p in log.params] == [name for name, a, _ in blocks() if a == 0]
        for name, (ticks, times, values) in DATA.items():
            sig = log.signals[name]
            assert np.array_equal(sig.ticks, ticks) and np.array_equal(sig.t, times)
            assert np.array_equal(sig.values, values, equal_nan=True)
        assert np.signbit(log.signals["plant/theta"].values[4, 2])
    by_lib = []
    for path in (single, block):
        with open(path, "rb") as f:
            reader = make_reader(f, validate_crcs=True)
            summary = reader.get_summary()
            assert summary.statistics.chunk_count == len(summary.chunk_indexes) > 10
            got = {}
            for _, channel, message in reader.iter_messages():  # log-time order
                got.setdefault(channel.topic, []).append(message.data)
            by_lib.append(got)
    assert by_lib[0] == by_lib[1]
    for name in N:
        assert by_lib[1]["/signal/" + name] == payloads(name)


def test_write_samples_checks_its_arguments(tmp_path):
    with RunLogWriter(tmp_path / "r.mcap") as w:
        sig = w.add_signal("x", ["a", "b"])
        one = w.add_signal("s", 1)
        ok = np.zeros((3, 2))
        with pytest.raises(LogError, match="expected 2 values"):
            w.write_samples(sig, [0, 1, 2], [0.0, 0.1, 0.2], np.zeros((3, 3)))
        with pytest.raises(LogError, match="expected 2 values"):
            w.write_samples(sig, [0, 1, 2], [0.0, 0.1], ok)
        with pytest.raises(LogError, match="expected 2 values"):
            w.write_samples(sig, 0, 0.0, [1.0, 2.0])  # scalars: use write_sample
        with pytest.raises(LogError, match="tick must be an int64"):
            w.write_samples(sig, [0.0, 1.0, 2.0], [0.0, 0.1, 0.2], ok)
        with pytest.raises(LogError, match="tick must be an int64"):
            w.write_samples(sig, np.array([0, 1, 2**63], dtype=np.uint64), [0.0] * 3, ok)
        with pytest.raises(LogError, match="tick must be an int64"):
            w.write_samples(sig, [0, 1, 2], ["a", "b", "c"], ok)
        with pytest.raises(LogError, match="values must be numbers"):
            w.write_samples(sig, [0, 1, 2], [0.0] * 3, [["a", "b"]] * 3)
        with pytest.raises(LogError, match="unknown signal 'y'"):
            w.write_samples("y", [0], [0.0], [[1.0, 2.0]])
        assert w.write_samples(sig, [], [], np.zeros((0, 2))) == 0
        assert w.write_samples(one, np.arange(4), np.arange(4), np.arange(4.0)) == 4
        assert w.write_samples(one, np.arange(4, 6), [1, 2], [[7.0], [8.0]]) == 2
    with pytest.raises(LogError, match="closed"):
        w.write_samples(sig, [0], [0.0], [[1.0, 2.0]])
    log = read_log(tmp_path / "r.mcap")
    assert log.signals["x"].ticks.size == 0
    assert log.signals["s"].ticks.tolist() == list(range(6))
    assert log.signals["s"].values[:, 0].tolist() == [0.0, 1.0, 2.0, 3.0, 7.0, 8.0]


def stall(w):
    """Hold the writer thread inside its next block until the returned event is set, so
    nothing queued leaves the queue meanwhile."""
    gate = threading.Event()
    add = w._mcap.add_messages

    def held(*args, **kw):
        gate.wait(10)
        return add(*args, **kw)

    w._mcap.add_messages = held
    return gate


def test_drop_counts_samples_not_blocks(tmp_path):
    path = tmp_path / "r.mcap"
    with RunLogWriter(path, max_pending=10) as w:
        sig = w.add_signal("x", 1)
        gate = stall(w)
        assert w.write_samples(sig, np.arange(4), np.zeros(4), np.arange(4.0)) == 4
        # 6 more samples fit, whatever the number of queued blocks; the block's tail drops
        assert w.write_samples(sig, np.arange(4, 29), np.zeros(25), np.arange(4.0, 29)) == 6
        assert w.dropped == 19
        assert not w.write_sample(sig, 29, 0.0, 29.0)
        assert w.write_samples(sig, np.arange(30, 35), np.zeros(5), np.arange(30.0, 35)) == 0
        assert w.dropped == 25
        gate.set()
        deadline = time.monotonic() + 10
        while not w.write_sample(sig, 35, 0.0, 35.0):  # room again once the thread catches up
            assert time.monotonic() < deadline
            time.sleep(1e-3)
        dropped_before = w.dropped
    log = read_log(path)
    assert log.signals["x"].ticks.tolist() == [*range(10), 35]
    assert log.end["samples_written"] == 11
    assert log.end["samples_dropped"] == w.dropped == dropped_before


def test_block_overflow_waits_and_keeps_everything(tmp_path):
    path = tmp_path / "r.mcap"
    with RunLogWriter(path, max_pending=7, overflow="block") as w:
        sig = w.add_signal("x", 1)
        gate = stall(w)
        kept = []
        writer = threading.Thread(target=lambda: kept.append(
            w.write_samples(sig, np.arange(100), np.zeros(100), np.arange(100.0))))
        writer.start()
        writer.join(0.3)
        assert writer.is_alive()  # waiting for room: only 7 samples may be pending
        gate.set()
        writer.join(10)
        assert kept == [100] and w.dropped == 0
    assert read_log(path).signals["x"].ticks.tolist() == list(range(100))


def test_pump_drains_each_tap_as_one_block(tmp_path):
    taps = TapSet()
    q = taps.add("q", (2,), capacity=64)
    u = taps.add("u", capacity=16)
    path = tmp_path / "r.mcap"
    writer = RunLogWriter(path, max_pending=10_000)
    calls = []
    write_samples = writer.write_samples
    writer.write_samples = lambda *a: calls.append(len(a[1])) or write_samples(*a)
    pump = LogPump(taps, writer, None, 1e-3, fields={"q": ("x", "y")})
    tick = 0
    for burst in (10, 0, 40, 25):  # u's ring holds 16: the 40 and 25 bursts lose some
        for _ in range(burst):
            q.write(tick, tick * 1e-3, [tick, -tick])
            u.write(tick, tick * 1e-3, 0.5 * tick)
            tick += 1
        assert pump.drain(yield_gil=True) == burst + min(burst, 16)
    writer.close()
    assert calls == [10, 10, 40, 16, 25, 16]  # one call per tap and drain
    assert pump.samples == {"q": 75, "u": 10 + 16 + 16} and pump.dropped == 0
    assert pump.lost == {"q": 0, "u": 24 + 9}
    log = read_log(path)
    assert log.fields == {"q": ("x", "y"), "u": ("v0",)}
    assert log.signals["q"].ticks.tolist() == list(range(75))
    assert np.array_equal(log.signals["q"].values[:, 1], -np.arange(75.0))
    u_ticks = [*range(10), *range(34, 50), *range(59, 75)]
    assert log.signals["u"].ticks.tolist() == u_ticks
    assert np.array_equal(log.signals["u"].values[:, 0], 0.5 * np.array(u_ticks))


def test_pump_counts_dropped_samples(tmp_path):
    taps = TapSet()
    x = taps.add("x", capacity=100)
    path = tmp_path / "r.mcap"
    writer = RunLogWriter(path, max_pending=30)
    gate = stall(writer)
    pump = LogPump(taps, writer, None, 1e-3)
    for i in range(50):
        x.write(i, i * 1e-3, float(i))
    assert pump.drain() == 50
    assert pump.dropped == writer.dropped == 20 and pump.samples == {"x": 50}
    gate.set()
    writer.close()
    log = read_log(path)
    assert log.signals["x"].ticks.tolist() == list(range(30))
    assert log.end["samples_dropped"] == 20


def test_library_reads_a_block_log_by_topic(tmp_path):
    path = write_log(tmp_path / "block.mcap", True, "zstd")
    with open(path, "rb") as f:
        data = f.read()
    reader = make_reader(io.BytesIO(data))
    got = [m.data for _, _, m in reader.iter_messages(topics=["/signal/u"])]
    assert got == payloads("u")
    log_times = [m.log_time for _, _, m in reader.iter_messages(topics=["/signal/link/q"])]
    assert log_times == sorted(log_times) and len(set(log_times)) < len(log_times)


def test_long_blocks_reach_the_writer_thread_in_pieces(tmp_path):
    """The writer thread yields the GIL between queue items; a long block must not become
    one long stretch of GIL time."""
    path = tmp_path / "r.mcap"
    with RunLogWriter(path) as w:
        sig = w.add_signal("x", 2)
        sizes = []
        add = w._mcap.add_messages
        w._mcap.add_messages = lambda cid, t, data, *a: sizes.append(len(data)) or add(
            cid, t, data, *a)
        ticks = np.arange(1000)
        assert w.write_samples(sig, ticks, ticks * 1e-3, np.c_[ticks, -ticks]) == 1000
    assert sizes == [256, 256, 256, 232]
    x = read_log(path).signals["x"]
    assert x.ticks.tolist() == list(range(1000)) and x.values[:, 1].tolist() == list(-ticks)
