"""A scripted remote node for the link's tests and benchmarks, run in its own process:

    python -m helpers.link_peer --node 2 --rig test --listen tcp/127.0.0.1:7448 \\
        --connect tcp/127.0.0.1:7447 --burst 0,1,crc,3

It plays a device node: each DacOut on `dac` is answered at once (in Zenoh's thread) by a
SensorsIn on `sensors` with the same tick (`echo_sensors`). It publishes a Heartbeat on
`heartbeat` every period, READY once its own publishers have subscribers. Commands on `command`:
RESET sends the `--burst` script on `burst` (sequence numbers as given, or damaged messages by
name, see `damaged`); STOP prints the link snapshot as one JSON line on stdout, closes the link
and exits 0. Without any command for `--idle-timeout-s` it exits 2, so no orphan stays behind.
"""

from __future__ import annotations

import argparse
import json
import struct
import sys
import time
from collections.abc import Sequence

from brahma.io.codes import IP_BIPOLAR_10V_12BIT
from brahma.wire.link import Link
from brahma.wire.schema import (
    ADC_MAX_CODE,
    HEADER_BYTES,
    MAGIC,
    SCHEMA_VERSION,
    Command,
    CommandCode,
    DacOut,
    Heartbeat,
    Kind,
    Message,
    NodeState,
    SensorsIn,
    encode,
    frame,
)

TOPICS_OUT = ("sensors", "burst", "heartbeat")
DAMAGE = ("bad_magic", "bad_version", "crc", "truncated", "extended", "unknown_kind",
          "out_of_range")


def echo_sensors(dac: DacOut) -> SensorsIn:
    """The peer's answer to a DAC frame: counts = code - 2048 (the 0 V code) per channel, ADC =
    the codes."""
    zero = IP_BIPOLAR_10V_12BIT.zero_code
    return SensorsIn(tuple(c - zero for c in dac.codes), dac.codes)


def burst_message(seq: int, node_id: int, base_ns: int) -> bytes:
    """A valid SensorsIn of the burst: tick = seq, stamped as if sent in sequence order."""
    return encode(Message(SensorsIn((seq,), (seq % (ADC_MAX_CODE + 1),)), node_id, seq, seq,
                          base_ns + 1000 * seq))


def damaged(how: str, node_id: int = 0) -> bytes:
    """A message with one named defect; decoding it fails with the Reason of the same name
    (truncated -> TRUNCATED, extended -> LENGTH_MISMATCH, crc -> CRC_MISMATCH)."""
    good = burst_message(0, node_id, 0)
    if how == "bad_magic":
        return b"XXXX" + good[len(MAGIC):]
    if how == "bad_version":
        return frame(Kind.SENSORS_IN, good[HEADER_BYTES:], node_id=node_id,
                     version=SCHEMA_VERSION + 1)
    if how == "crc":
        return good[:-1] + bytes([good[-1] ^ 0x01])
    if how == "truncated":
        return good[:-3]
    if how == "extended":
        return good + b"\x00"
    if how == "unknown_kind":
        return frame(200, b"", node_id=node_id)
    if how == "out_of_range":
        return frame(Kind.DAC_OUT, struct.pack("<HH", 1, ADC_MAX_CODE + 1), node_id=node_id)
    raise ValueError(f"unknown damage {how!r}; expected one of {', '.join(DAMAGE)}")


def send_burst(link: Link, script: Sequence[str]) -> None:
    base = time.monotonic_ns()
    for token in script:
        data = damaged(token, link.node_id) if token in DAMAGE else burst_message(
            int(token), link.node_id, base)
        link.publish_raw("burst", data)


def run(args: argparse.Namespace) -> int:
    link = Link.open(args.node, rig=args.rig, listen=args.listen, connect=args.connect)
    try:
        dac = link.subscribe("dac", DacOut, callback=lambda m: link.publish(
            "sensors", echo_sensors(m.body), tick=m.tick))
        commands = link.subscribe("command", Command)
        link.subscribe("burst_in")
        last_command = time.monotonic()
        state = NodeState.INIT
        beat = 0
        while True:
            ready = all(link.wait_for_subscribers(t, timeout_s=0) for t in TOPICS_OUT)
            if state == NodeState.INIT and ready:
                state = NodeState.READY
            link.publish("heartbeat", Heartbeat(state), tick=beat)
            beat += 1
            while (m := commands.poll()) is not None:
                last_command = time.monotonic()
                if m.body.target_node not in (link.node_id, 0xFFFF):
                    continue
                if m.body.command == CommandCode.RESET:
                    send_burst(link, args.burst)
                elif m.body.command == CommandCode.START:
                    state = NodeState.RUNNING
                elif m.body.command in (CommandCode.STOP, CommandCode.ESTOP):
                    snap = link.snapshot()
                    snap["dac_latest_tick"] = (s.tick if (s := dac.latest()) else None)
                    print(json.dumps(snap), flush=True)
                    return 0
            if time.monotonic() - last_command > args.idle_timeout_s:
                print(f"linkpeer: no command for {args.idle_timeout_s} s, exiting",
                      file=sys.stderr)
                return 2
            time.sleep(args.heartbeat_s)
    finally:
        link.close()


def main(argv: Sequence[str] | None = None) -> int:
    p = argparse.ArgumentParser(prog="python -m helpers.link_peer", description=__doc__,
                                formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--node", type=int, required=True)
    p.add_argument("--rig", default="default")
    p.add_argument("--listen", action="append", default=[])
    p.add_argument("--connect", action="append", default=[])
    p.add_argument("--burst", type=lambda s: [t for t in s.split(",") if t], default=[])
    p.add_argument("--heartbeat-s", type=float, default=0.02)
    p.add_argument("--idle-timeout-s", type=float, default=60.0)
    return run(p.parse_args(argv))


if __name__ == "__main__":
    sys.exit(main())
