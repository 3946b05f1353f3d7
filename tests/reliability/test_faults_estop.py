"""E-stop from the host (External Mode client) on the running `brahma target --ext`, repeated
(3 times here, 20 with the bench's --full).

Expected: the ack names a tick k; every DAC pin is at 0 V from the first controller step after
k on, so within one controller period (4 ticks at 1 kHz / 250 Hz), and stays there until RESET
and START; then the servo drives again."""

import time

import numpy as np

from brahma.wire.schema import NodeState

DIVISOR = 4  # controller ticks per base tick


def samples_until(stream, tick, timeout_s=20.0):
    """(ticks, values) of the streamed voltage until a sample at or after `tick`."""
    parts = []
    deadline = time.monotonic() + timeout_s
    while not parts or parts[-1][0][-1] < tick:
        left = deadline - time.monotonic()
        assert left > 0, f"the stream did not reach tick {tick}"
        frame = stream.get(left)
        assert frame is not None, "the stream ended"
        parts += [(b.ticks, b.values) for b in frame.blocks if b.name == "voltage"]
    return np.concatenate([p[0] for p in parts]), np.concatenate([p[1] for p in parts])


def test_estop_zeroes_every_output_within_one_controller_period(ext_client, repeats, record):
    c = ext_client
    n = repeats(3, 20)
    detect_ticks, ack_ms = [], []
    for _ in range(n):
        assert c.status().state == NodeState.RUNNING
        with c.stream(["voltage"], sample_hz=1000) as s:
            k0, v0 = samples_until(s, c.status().tick + 20)
            assert np.any(v0 != 0.0)  # driving before
            t0 = time.monotonic()
            ack = c.estop()
            ack_ms.append((time.monotonic() - t0) * 1e3)
            k, v = samples_until(s, ack.tick + 200)
        k, v = np.concatenate([k0, k]), np.concatenate([v0, v])
        after = k > ack.tick
        zero = np.all(v == 0.0, axis=1)
        first = int(k[after][np.argmax(zero[after])])
        assert np.all(zero[k >= first]), "0 V once, and held until reset"
        assert first - ack.tick <= DIVISOR, (ack.tick, first)
        detect_ticks.append(first - ack.tick)
        assert c.status().state == NodeState.ESTOP
        c.reset()
        c.start()
    assert c.status().state == NodeState.RUNNING
    record("fault", "E-stop from the host (External Mode)",
           expected="all outputs 0 V within one controller period (4 ticks) of the ack",
           detection=f"0 V after {max(detect_ticks)} ticks at most (median "
                     f"{np.median(detect_ticks):.0f}); ack round trip median "
                     f"{np.median(ack_ms):.1f} ms, max {max(ack_ms):.1f} ms",
           data_lost="none", state="0 V latched until RESET, then START", n=n)
