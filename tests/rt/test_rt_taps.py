"""Signal taps: decimation, cursors, loss reporting, one writer with concurrent readers."""

from __future__ import annotations

import threading
import tracemalloc

import numpy as np
import pytest

from brahma.rt import Tap, TapSet


def test_decimation_and_cursor():
    tap = Tap("theta", decimation=3, capacity=100)
    for k in range(30):
        tap.write(k, k * 1e-3, 10.0 * k)
    r = tap.read_since(0)
    assert r.ticks.tolist() == list(range(0, 30, 3))
    assert r.times.tolist() == [k * 1e-3 for k in range(0, 30, 3)]
    assert r.values.tolist() == [10.0 * k for k in range(0, 30, 3)]
    assert (r.cursor, r.lost, len(r)) == (10, 0, 10) and tap.count == 10
    again = tap.read_since(r.cursor)
    assert len(again) == 0 and again.cursor == 10 and again.lost == 0
    tap.write(30, 0.03, 300.0)  # the 31st write: 30 % 3 == 0, kept
    tap.write(31, 0.031, 310.0)
    new = tap.read_since(r.cursor)
    assert new.ticks.tolist() == [30] and new.cursor == 11


def test_vector_tap_and_shape_check():
    tap = Tap("x", shape=(3,), capacity=8)
    tap.write(0, 0.0, np.array([1.0, 2.0, 3.0]))
    tap.write(1, 0.001, [4.0, 5.0, 6.0])
    r = tap.read_since(0)
    assert r.values.shape == (2, 3) and r.values[1].tolist() == [4.0, 5.0, 6.0]
    with pytest.raises(ValueError, match=r"tap 'x': value of shape \(2,\), expected \(3,\)"):
        tap.write(2, 0.002, [1.0, 2.0])
    with pytest.raises(ValueError, match="scalar"):
        Tap("m", shape=(2, 2))


def test_loss_is_reported_when_a_reader_falls_behind():
    tap = Tap("u", capacity=8)
    for k in range(20):
        tap.write(k, k * 1e-3, float(k))
    r = tap.read_since(0)
    assert r.ticks.tolist() == list(range(12, 20)) and r.lost == 12 and r.cursor == 20
    for k in range(20, 23):
        tap.write(k, k * 1e-3, float(k))
    r2 = tap.read_since(r.cursor)
    assert r2.ticks.tolist() == [20, 21, 22] and r2.lost == 0
    # independent readers: a second cursor starting at 0 sees only the last 8
    r3 = tap.read_since(0)
    assert r3.ticks.tolist() == list(range(15, 23)) and r3.lost == 15
    with pytest.raises(ValueError, match="ahead"):
        tap.read_since(99)


def test_write_does_not_allocate():
    tap = Tap("x", shape=(4,), decimation=2, capacity=1000)
    v = np.arange(4.0)
    for k in range(2000):  # warm up: fill the ring once
        tap.write(k, k * 1e-3, v)
    tracemalloc.start()
    try:
        before = tracemalloc.get_traced_memory()[0]
        for k in range(2000, 22000):
            tap.write(k, k * 1e-3, v)
        after = tracemalloc.get_traced_memory()[0]
    finally:
        tracemalloc.stop()
    assert after - before < 1024  # 10 000 kept samples would be >= 400 kB if they allocated


def test_one_writer_several_readers_concurrently():
    total = 60_000
    tap = Tap("x", shape=(3,), capacity=256)
    stop = threading.Event()
    reads: list[list] = [[], []]

    def writer():
        for k in range(total):
            tap.write(k, k * 1e-3, np.full(3, float(k)))
        stop.set()

    def reader(out):
        cursor = 0
        while True:
            finished = stop.is_set()
            r = tap.read_since(cursor)
            out.append((cursor, r))
            cursor = r.cursor
            if finished:
                break

    threads = [threading.Thread(target=reader, args=(reads[i],)) for i in range(2)]
    threads.append(threading.Thread(target=writer))
    for th in threads:
        th.start()
    for th in threads:
        th.join(60)
    for out in reads:
        got = lost = 0
        prev_last = -1
        for cursor, r in out:
            # samples are whole (never half-overwritten) and in order
            assert np.array_equal(r.values, np.repeat(r.ticks[:, None], 3, axis=1).astype(float))
            assert np.array_equal(r.times, r.ticks * 1e-3)
            if len(r):
                # with decimation 1 the sample index is the tick: the first sample returned is
                # exactly the cursor plus what was lost
                assert r.ticks[0] == cursor + r.lost and r.ticks[0] > prev_last
                assert np.all(np.diff(r.ticks) == 1)
                prev_last = int(r.ticks[-1])
            got += len(r)
            lost += r.lost
        assert got + lost == total and out[-1][1].cursor == total


def test_tapset():
    taps = TapSet()
    taps.add("theta", shape=(4,), decimation=2)
    assert "theta" in taps and taps.names() == ["theta"] and taps["theta"].decimation == 2
    with pytest.raises(ValueError, match="already"):
        taps.add("theta")
    with pytest.raises(KeyError, match="no tap named 'u'"):
        taps["u"]
