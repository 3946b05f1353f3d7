"""Link benchmark: round trips and one-way latency between two processes over loopback TCP,
and the schema's encode/decode cost.

    .venv/bin/python bench/bench_link.py [--seconds 10] [--max-rate-n 5000] [--flood-s 2]

The other process is `python -m helpers.link_peer` (a scripted device node: it answers each
DacOut with a SensorsIn in its Zenoh callback, and answers pings). Measured here:
- ping/pong round trip, at 250 Hz (one ping per 4 ms, none waited for) and at max rate (closed
  loop: the next ping when the pong is back);
- the controller's view: a 16-channel DacOut out, the peer's SensorsIn (4 counters, 16 ADC) back,
  at 250 Hz and at max rate (closed loop), and the one-way latency of the SensorsIn frames
  (send stamp to arrival, one host, CLOCK_MONOTONIC);
- a one-way flood of DacOut frames, open loop for --flood-s, counted on the peer's side;
- encode and decode time of typical messages.
Round trips are stamped where the reply is handled (a Python callback), as an application sees it.
"""

from __future__ import annotations

import argparse
import json
import os
import subprocess
import sys
import time
import timeit
from pathlib import Path

import numpy as np

from brahma.wire.auth import KEY_BYTES, LinkAuth
from brahma.wire.link import Link, free_local_port
from brahma.wire.schema import (
    Command,
    CommandCode,
    DacOut,
    Heartbeat,
    Message,
    NodeState,
    ParamWrite,
    SensorsIn,
    decode,
    encode,
)
from brahma.wire.stats import LatencyRecorder

ROOT = Path(__file__).resolve().parent.parent
PEER = 2
PERIOD_S = 0.004  # 250 Hz, the thesis's Ts = 4 ms (Appendix C)
CODES = tuple(range(0, 4096, 256))  # 16 DAC channels


def start_peer(my_port: int) -> subprocess.Popen[str]:
    env = dict(os.environ, PYTHONPATH=str(ROOT / "tests"))
    return subprocess.Popen(
        [sys.executable, "-m", "helpers.link_peer", "--node", str(PEER), "--rig", "bench",
         "--listen", f"tcp/127.0.0.1:{free_local_port()}",
         "--connect", f"tcp/127.0.0.1:{my_port}", "--idle-timeout-s", "600"],
        stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True, cwd=ROOT, env=env)


def at_rate(n: int, period_s: float, step) -> None:
    """Call step(k) for k < n at absolute times k * period_s from now."""
    t0 = time.monotonic()
    for k in range(n):
        delay = t0 + k * period_s - time.monotonic()
        if delay > 0:
            time.sleep(delay)
        step(k)


def since(rec: LatencyRecorder | None, count_before: int) -> np.ndarray:
    """The samples `rec` took after it had `count_before` samples."""
    if rec is None or rec.count == count_before:
        return np.zeros(0, dtype=np.int64)
    n = rec.count - count_before
    if n > rec.capacity:
        raise SystemExit(f"bench_link: {n} samples, the recorder keeps {rec.capacity}")
    return rec.samples_ns()[-n:]


def row(name: str, v_ns: np.ndarray, sent: int, extra: str = "") -> str:
    if len(v_ns) == 0:
        return f"{name:<40} {sent:>7} {0:>7}   (no samples) {extra}"
    p50, p99, p999 = np.percentile(v_ns, [50, 99, 99.9]) / 1e3
    return (f"{name:<40} {sent:>7} {len(v_ns):>7} {p50:>8.0f} {p99:>8.0f} {p999:>8.0f} "
            f"{v_ns.max() / 1e3:>8.0f}  {extra}")


def measure_link(args: argparse.Namespace) -> list[str]:
    port = free_local_port()
    link = Link.open(1, rig="bench", listen=[f"tcp/127.0.0.1:{port}"])
    echo_rtt = LatencyRecorder(1 << 17)
    sent_at: dict[int, int] = {}

    def on_echo(m: Message) -> None:  # in Zenoh's thread
        t = sent_at.pop(m.tick, None)
        if t is not None:
            echo_rtt.add(time.monotonic_ns() - t)

    sensors = link.subscribe("sensors", SensorsIn, callback=on_echo, queue_size=4)
    beats = link.subscribe("heartbeat", Heartbeat)
    peer = start_peer(port)
    lines: list[str] = []
    try:
        if not (link.wait_for_subscribers("dac", 30) and link.wait_for_subscribers("burst_in", 30)
                and link.wait_for_node(PEER, 30) and beats.wait(30) is not None):
            raise SystemExit("bench_link: the peer process did not come up")
        time.sleep(0.5)  # let the pongs of handshake pings that timed out land first
        n250 = int(args.seconds / PERIOD_S)

        def pings(name: str, n: int, closed_loop: bool) -> str:
            rec = link.rtt_ns(PEER)
            before = rec.count if rec else 0
            if closed_loop:
                for _ in range(n):
                    link.ping(PEER, timeout_s=1.0)
            else:
                at_rate(n, PERIOD_S, lambda k: link.send_ping(PEER, tick=k))
                time.sleep(0.2)
            return row(name, since(link.rtt_ns(PEER), before), n)

        def echoes(name: str, n: int, closed_loop: bool, tick0: int) -> str:
            before = echo_rtt.count

            def send(k: int) -> None:
                sent_at[tick0 + k] = time.monotonic_ns()
                link.publish("dac", DacOut(CODES), tick=tick0 + k)

            if closed_loop:
                for k in range(n):
                    send(k)
                    sensors.wait(1.0)
            else:
                at_rate(n, PERIOD_S, send)
                time.sleep(0.2)
            sensors.drain()
            return row(name, since(echo_rtt, before), n)

        lines.append(pings("ping/pong RTT, 250 Hz", n250, closed_loop=False))
        lines.append(pings("ping/pong RTT, max rate (closed loop)", args.max_rate_n, True))
        lines.append(echoes("DacOut -> SensorsIn RTT, 250 Hz", n250, False, 0))
        lines.append(echoes("DacOut -> SensorsIn RTT, max rate", args.max_rate_n, True, 10**6))
        st = sensors.stats(PEER)
        lines.append(row("SensorsIn one-way (both phases above)",
                         since(st.latency, 0) if st else np.zeros(0), st.received if st else 0,
                         f"lost {st.lost if st else '?'}"))

        t_end, flood = time.monotonic() + args.flood_s, 0
        while time.monotonic() < t_end:
            link.publish("burst_in", DacOut(CODES), tick=flood)
            flood += 1
        time.sleep(0.5)
        link.publish("command", Command(CommandCode.STOP, PEER), tick=0)
        out, err = peer.communicate(timeout=60)
        if peer.returncode != 0:
            raise SystemExit(f"bench_link: peer failed: {err[-2000:]}")
        s = json.loads(out.strip().splitlines()[-1])["received"]["burst_in"]["streams"].get(
            "1", {})
        lat = s.get("latency", {})
        cells = " ".join(f"{lat[k] * 1e6:>8.0f}" if lat.get(k) is not None else f"{'-':>8}"
                         for k in ("p50_s", "p99_s", "p999_s", "max_s"))
        lines.append(f"{'DacOut one-way flood, open loop':<40} {flood:>7} "
                     f"{s.get('delivered', 0):>7} {cells}  lost {s.get('lost')}, "
                     f"{flood / args.flood_s:.0f} msg/s offered")
    finally:
        link.close()
        if peer.poll() is None:
            peer.kill()
            peer.communicate()
    return lines


def _cost_us(f, n: int = 2000) -> float:
    """Best of 5 mean times of `f`, us."""
    return min(timeit.repeat(f, number=n, repeat=5)) / n * 1e6


def codec_costs() -> list[str]:
    cases = [
        ("DacOut, 16 ch", DacOut(CODES)),
        ("SensorsIn, 4 counters + 16 ADC", SensorsIn((1, -2, 3, 4), CODES)),
        ("Heartbeat", Heartbeat(NodeState.RUNNING)),
        ("ParamWrite, 12x36 float64", ParamWrite("servo/K", np.ones((12, 36)))),
    ]
    lines = []
    auth, key = LinkAuth(bytes(KEY_BYTES)), "brahma/bench/ctl/dac"
    for name, body in cases:
        m = Message(body, 1, 123, 456, time.monotonic_ns())
        data = encode(m)
        signed = auth.sign(key, data)
        enc, dec = _cost_us(lambda m=m: encode(m)), _cost_us(lambda d=data: decode(d))
        sign = _cost_us(lambda d=data: auth.sign(key, d))
        check = _cost_us(lambda d=signed: auth.check(key, d))
        lines.append(f"{name:<34} {len(data):>6} {enc:>10.1f} {dec:>10.1f} {sign:>8.1f} "
                     f"{check:>8.1f}")
    return lines


def main() -> int:
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    p.add_argument("--seconds", type=float, default=10.0, help="length of each 250 Hz phase")
    p.add_argument("--max-rate-n", type=int, default=5000, help="round trips per max-rate phase")
    p.add_argument("--flood-s", type=float, default=2.0)
    args = p.parse_args()
    print("link: Zenoh peer, TCP 127.0.0.1, two processes; times in us "
          "(stamps: CLOCK_MONOTONIC)\n")
    print(f"{'measure':<40} {'sent':>7} {'got':>7} {'p50':>8} {'p99':>8} {'p99.9':>8} "
          f"{'max':>8}")
    for line in measure_link(args):
        print(line)
    print(f"\n{'message':<34} {'bytes':>6} {'encode us':>10} {'decode us':>10} "
          f"{'sign us':>8} {'check us':>8}   (sign/check: HMAC-SHA256/128, brahma.wire.auth)")
    for line in codec_costs():
        print(line)
    return 0


if __name__ == "__main__":
    sys.exit(main())
