"""Fuzz the message decoder with generated inputs and count what happened to them.

    .venv/bin/python bench/bench_fuzz_schema.py [--n 100000] [--seed 1]

Inputs, in equal shares: random bytes; random bytes behind a valid magic and version; valid
messages with bit flips, truncations, extensions or overwritten bytes; and valid messages whose
payload was mutated and then framed again with a correct length and CRC (so the kinds' own
parsers must catch the damage). `decode` must return a message or raise MessageError: anything
else is "unhandled". An accepted input must re-encode to the same bytes ("not canonical").
Exit status 1 if either count is not 0.
"""

from __future__ import annotations

import argparse
import random
import sys
import time
from collections import Counter
from collections.abc import Callable

import numpy as np

from brahma.wire import schema as sch


def valid_messages(rng: random.Random, n: int) -> list[sch.Message]:
    """`n` valid messages of every kind with random contents."""
    def text(k: int) -> str:
        return "x" + "".join(rng.choice("abcXYZ09 _-/é") for _ in range(rng.randint(0, k)))

    makers: list[Callable[[], sch.Body]] = [
        lambda: sch.DacOut([rng.randint(0, 4095) for _ in range(rng.randint(0, 32))]),
        lambda: sch.SensorsIn([rng.randint(sch.COUNT_MIN, sch.COUNT_MAX)
                               for _ in range(rng.randint(0, 12))],
                              [rng.randint(0, 4095) for _ in range(rng.randint(0, 16))]),
        lambda: sch.Heartbeat(rng.choice(list(sch.NodeState))),
        lambda: sch.Command(rng.choice(list(sch.CommandCode)), rng.randint(0, 0xFFFF)),
        lambda: sch.ParamWrite(text(20), np.array([rng.uniform(-1e3, 1e3)
                                                   for _ in range(rng.randint(0, 12))])),
        lambda: sch.ParamWrite(text(8), np.arange(rng.randint(0, 6), dtype=np.int32)),
        lambda: sch.ParamWrite(text(8), rng.random() < 0.5),
        lambda: sch.ParamWrite(text(8), text(30)),
        lambda: sch.ParamAck(rng.randint(0, 2**64 - 1), rng.choice(list(sch.AckStatus)),
                             text(10), text(40)),
        lambda: sch.Status(rng.choice(list(sch.Severity)), rng.choice(list(sch.NodeState)),
                           rng.randint(0, 0xFFFF), text(60)),
        lambda: sch.Ping(rng.randint(0, 0xFFFF)),
        lambda: sch.Pong(rng.randint(0, 0xFFFE), rng.randint(0, 2**64 - 1),
                         rng.randint(-(2**63), 2**63 - 1)),
    ]
    if hasattr(sch, "External"):
        makers.append(lambda: sch.External(rng.randint(0, 255), rng.randbytes(rng.randint(0, 40))))
    return [sch.Message(rng.choice(makers)(), rng.randint(0, 0xFFFE), rng.randint(0, 2**64 - 1),
                        rng.randint(-(2**63), 2**63 - 1), rng.randint(-(2**63), 2**63 - 1),
                        rng.choice([0, sch.FLAG_SIMULATED])) for _ in range(n)]


def mutate(rng: random.Random, data: bytes) -> bytes:
    b = bytearray(data)
    op = rng.randrange(4)
    if op == 0:
        for _ in range(rng.randint(1, 4)):
            i = rng.randrange(len(b) * 8)
            b[i // 8] ^= 1 << (i % 8)
    elif op == 1:
        del b[rng.randrange(len(b)):]
    elif op == 2:
        b += rng.randbytes(rng.randint(1, 32))
    else:
        i = rng.randrange(len(b))
        b[i:i + rng.randint(1, 4)] = rng.randbytes(rng.randint(1, 4))
    return bytes(b)


def reseal(rng: random.Random, m: sch.Message) -> bytes:
    payload = bytearray(m.body.pack())
    for _ in range(rng.randint(1, 3)):
        if payload and rng.random() < 0.6:
            i = rng.randrange(len(payload))
            payload[i] = rng.randrange(256)
        elif payload and rng.random() < 0.5:
            del payload[rng.randrange(len(payload)):]
        else:
            payload += rng.randbytes(rng.randint(1, 8))
    kind = m.kind if rng.random() < 0.8 else rng.randrange(256)
    return sch.frame(kind, bytes(payload), node_id=m.node_id, seq=m.seq, tick=m.tick,
                     stamp_ns=m.stamp_ns, flags=m.flags)


def main() -> int:
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    p.add_argument("--n", type=int, default=100_000)
    p.add_argument("--seed", type=int, default=1)
    args = p.parse_args()
    rng = random.Random(args.seed)
    corpus = valid_messages(rng, 2000)
    encoded = [sch.encode(m) for m in corpus]
    head = sch.MAGIC + bytes([sch.SCHEMA_VERSION])
    sources: list[tuple[str, Callable[[], bytes]]] = [
        ("random bytes", lambda: rng.randbytes(rng.randint(0, 200))),
        ("random after magic+version", lambda: head + rng.randbytes(rng.randint(0, 200))),
        ("mutated valid message", lambda: mutate(rng, rng.choice(encoded))),
        ("resealed payload mutation", lambda: reseal(rng, rng.choice(corpus))),
    ]
    outcomes: Counter[str] = Counter()
    by_source: dict[str, Counter[str]] = {name: Counter() for name, _ in sources}
    unhandled: list[str] = []
    not_canonical = 0
    t0 = time.perf_counter()
    for i in range(args.n):
        name, make = sources[i % len(sources)]
        data = make()
        try:
            m = sch.decode(data)
        except sch.MessageError as e:
            outcome = e.reason.value
        except Exception as e:  # the bug this script looks for
            outcome = "UNHANDLED"
            if len(unhandled) < 5:
                unhandled.append(f"{type(e).__name__}: {e} for {data.hex()}")
        else:
            outcome = "accepted"
            not_canonical += sch.encode(m) != data
        outcomes[outcome] += 1
        by_source[name][outcome] += 1
    took = time.perf_counter() - t0

    print(f"schema v{sch.SCHEMA_VERSION} decoder fuzz: {args.n} inputs, seed {args.seed}, "
          f"{took:.1f} s ({took / args.n * 1e6:.1f} us per input incl. generation)\n")
    print(f"{'outcome':<18}{'count':>8}   " + "  ".join(f"{n[:22]:>22}" for n in by_source))
    for outcome, count in outcomes.most_common():
        row = "  ".join(f"{by_source[n][outcome]:>22}" for n in by_source)
        print(f"{outcome:<18}{count:>8}   {row}")
    print(f"\nunhandled: {outcomes['UNHANDLED']}")
    print(f"not canonical: {not_canonical}")
    for line in unhandled:
        print("  " + line)
    return 1 if outcomes["UNHANDLED"] or not_canonical else 0


if __name__ == "__main__":
    sys.exit(main())
