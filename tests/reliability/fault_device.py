"""Child process of the reliability tests: a device node as `brahma device` runs it (free mode,
channel 0, unit bench-1, `DeviceNode`), with faults injected on its own publishers ("none":
none), until STOP; then its summary and what was injected as one JSON line on stdout. (The
`brahma` CLI takes ~4 s to start: it imports every subcommand; this takes ~1 s.)

    python fault_device.py --connect tcp/127.0.0.1:PORT --rig RIG --inject SPEC [--node-id 11]
        [--listen tcp/127.0.0.1:PORT2]
"""

import argparse
import json
import sys
import threading

from brahma.hil.nodes.device import DeviceNode, NodeConfig
from brahma.io.sim import bench_motor as dm
from brahma.wire.faults import FaultyLink


def main() -> int:
    p = argparse.ArgumentParser()
    p.add_argument("--connect", required=True)
    p.add_argument("--listen", default=None, help="also listen here (for a third node)")
    p.add_argument("--rig", required=True)
    p.add_argument("--inject", default="none")
    p.add_argument("--node-id", type=int, default=11)
    p.add_argument("--watchdog-s", type=float, default=0.1)
    args = p.parse_args()
    model, seed = dm.build_named("bench-1", seed=1)
    listen = [args.listen] if args.listen else []
    config = NodeConfig(args.node_id, 0, rig=args.rig, connect=(args.connect,),
                        listen=tuple(listen), watchdog_s=args.watchdog_s, idle_timeout_s=60.0)
    link = FaultyLink.open(args.node_id, faults=args.inject, rig=args.rig,
                           connect=[args.connect], listen=listen, simulated=True)
    node = DeviceNode(model, dm.initial_state(model, seed), config, link=link)
    try:
        code = node.run(threading.Event())
        print(json.dumps({**node.summary(), "faults": link.faults_snapshot()}), flush=True)
        return code
    finally:
        link.close()


if __name__ == "__main__":
    sys.exit(main())
