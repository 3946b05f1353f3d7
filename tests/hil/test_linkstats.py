"""Stream statistics: loss, duplicates, reordering, restarts, and latency summaries."""

import numpy as np
import pytest

from brahma.wire.stats import Arrival, LatencyRecorder, LinkStats

A = Arrival


def feed(stats, seqs, stamp=lambda s: 1000 * s, recv=lambda s: 1000 * s + 50):
    return [stats.record(s, stamp(s), recv(s)) for s in seqs]


def test_in_order_stream_has_no_loss():
    st = LinkStats()
    assert feed(st, range(5)) == [A.FIRST] + [A.IN_ORDER] * 4
    snap = st.snapshot()
    assert (snap["received"], snap["delivered"], snap["lost"], snap["last_seq"]) == (5, 5, 0, 4)


def test_gaps_duplicates_and_reordering_are_told_apart():
    st = LinkStats()
    arrivals = feed(st, [0, 1, 2, 5, 6, 7, 4, 6, 10, 11])
    assert arrivals == [A.FIRST, A.IN_ORDER, A.IN_ORDER, A.AFTER_GAP, A.IN_ORDER, A.IN_ORDER,
                        A.LATE, A.DUPLICATE, A.AFTER_GAP, A.IN_ORDER]
    snap = st.snapshot()
    assert snap["lost"] == 3  # 3, 8, 9
    assert snap["reordered"] == 1 and snap["duplicates"] == 1
    assert snap["received"] == 10 and snap["delivered"] == 9
    assert snap["last_seq"] == 11


def test_a_late_seq_arriving_twice_is_a_duplicate_the_second_time():
    st = LinkStats()
    assert feed(st, [0, 3, 1, 1]) == [A.FIRST, A.AFTER_GAP, A.LATE, A.DUPLICATE]
    assert st.lost == 1 and st.reordered == 1 and st.duplicates == 1


def test_first_message_sets_the_origin_without_counting_earlier_seqs_lost():
    st = LinkStats()
    feed(st, [100, 101])
    assert st.lost == 0


def test_seqs_older_than_the_window_are_stale_and_stay_lost():
    st = LinkStats(window=4)
    assert feed(st, [0, 2, 10]) == [A.FIRST, A.AFTER_GAP, A.AFTER_GAP]
    assert st.lost == 1 + 7
    assert st.record(1, 1000, 1050) == A.STALE  # 1 is below 10 - 4: forgotten
    assert st.record(7, 7000, 7050) == A.LATE  # within the window
    assert st.lost == 7 and st.stale == 1


def test_a_huge_gap_is_counted_without_remembering_every_seq():
    st = LinkStats(window=8)
    feed(st, [0, 10**9])
    assert st.lost == 10**9 - 1
    assert len(st._missing) <= 8


def test_a_sender_restart_is_detected_by_its_newer_stamp():
    st = LinkStats()
    feed(st, [0, 1, 2, 3])
    assert st.record(0, 10**9, 10**9 + 50) == A.RESTART
    assert st.record(1, 10**9 + 1000, 10**9 + 1050) == A.IN_ORDER
    assert st.restarts == 1 and st.lost == 0 and st.duplicates == 0


def test_duplicates_and_stale_messages_add_no_latency_sample():
    st = LinkStats()
    feed(st, [0, 1, 1, 1])
    assert st.latency.count == 2


def test_one_way_latency_is_arrival_minus_stamp():
    st = LinkStats()
    for s in range(100):
        st.record(s, 1_000_000 * s, 1_000_000 * s + 1000 * (s + 1))  # 1..100 us
    lat = st.snapshot()["latency"]
    assert lat["count"] == 100
    assert lat["min_s"] == pytest.approx(1e-6) and lat["max_s"] == pytest.approx(100e-6)
    assert lat["p50_s"] == pytest.approx(50.5e-6)
    assert lat["mean_s"] == pytest.approx(50.5e-6)


def test_latency_recorder_keeps_exact_extremes_beyond_its_ring():
    rec = LatencyRecorder(capacity=10)
    values = [5, 1, 9, 100, 3, *range(20, 40)]
    for v in values:
        rec.add(v)
    s = rec.summary()
    assert s["count"] == len(values)
    assert s["min_s"] == pytest.approx(1e-9) and s["max_s"] == pytest.approx(100e-9)
    np.testing.assert_array_equal(rec.samples_ns(), values[-10:])
    assert s["p50_s"] == pytest.approx(np.percentile(values[-10:], 50) * 1e-9)


def test_empty_summary_has_none_values():
    s = LatencyRecorder().summary()
    assert s["count"] == 0 and s["p99_s"] is None


def test_bad_sizes_are_refused():
    with pytest.raises(ValueError):
        LinkStats(window=0)
    with pytest.raises(ValueError):
        LatencyRecorder(capacity=0)


def test_snapshot_computes_the_percentiles_outside_the_writers_lock(monkeypatch):
    # the controller node's start-up watchdog trip: its report thread held this lock through
    # numpy's first percentile call (12-26 ms), and the servo thread's record() waited
    import brahma.wire.stats as stats_module

    s = LinkStats()
    for seq in range(10):
        s.record(seq, 1_000, 1_000 + 10 * seq)
    held = []
    real = stats_module.np.percentile

    def percentile(*args, **kwargs):
        held.append(s._lock.locked())
        return real(*args, **kwargs)

    monkeypatch.setattr(stats_module.np, "percentile", percentile)
    snap = s.snapshot()
    assert held == [False]
    assert snap["latency"]["count"] == 10 and snap["latency"]["max_s"] == pytest.approx(90e-9)
