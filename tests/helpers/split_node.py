"""One node's part of `helpers.split_diagram`'s diagram, in its own process over the link:

    python -m helpers.split_node --node a --rig r --listen tcp/127.0.0.1:7447 \\
        --connect tcp/127.0.0.1:7448 --ticks 400 --out a.npz [--lockstep | --realtime]

It builds its part (`DiagramBuilder.build(node=...)` with `brahma.wire.edges.LinkEdges`), waits
until the other node subscribes to every edge it sends, runs on the executive, and writes its
taps (ticks, values) and the lag of every received edge to `--out`. Exit 0 if the run completed.
"""

from __future__ import annotations

import argparse
import json
import sys
from collections.abc import Sequence

import numpy as np

from brahma.blocks.runner import run_diagram
from brahma.rt import ExecutiveConfig, RtSettings, RunStatus
from brahma.wire.edges import LinkEdges
from brahma.wire.link import Link
from helpers.split_diagram import example_builder

NODE_IDS = {"a": 1, "b": 2}


def main(argv: Sequence[str] | None = None) -> int:
    p = argparse.ArgumentParser(prog="helpers.split_node")
    p.add_argument("--node", choices=sorted(NODE_IDS), required=True)
    p.add_argument("--rig", required=True)
    p.add_argument("--listen", required=True)
    p.add_argument("--connect", required=True)
    p.add_argument("--ticks", type=int, default=400)
    p.add_argument("--out", required=True)
    p.add_argument("--realtime", action="store_true", help="1 kHz, newest sample (else lockstep)")
    a = p.parse_args(argv)
    link = Link.open(NODE_IDS[a.node], rig=a.rig, listen=[a.listen], connect=[a.connect])
    try:
        edges = LinkEdges(link, reliable=not a.realtime)
        diagram = example_builder().build(node=a.node, edges=edges,
                                          wait_s=0.0 if a.realtime else 10.0)
        missing = edges.wait_for_readers(20.0)
        if missing:
            print(f"no reader for {missing}", file=sys.stderr)
            return 3
        link.wait_for_peers(1, 20.0)
        config = ExecutiveConfig(base_rate_hz=diagram.base_rate_hz, realtime=a.realtime,
                                 rt=RtSettings.none())
        result = run_diagram(diagram, config, a.ticks)
        if result.status is not RunStatus.COMPLETED:
            print(f"run {result.status.value}: {result.fault}", file=sys.stderr)
            return 1
        out: dict[str, np.ndarray] = {}
        for name in diagram.taps.names():
            r = diagram.taps[name].read_since(0)
            out[f"{name}.ticks"], out[f"{name}.values"] = r.ticks, r.values
        lags = {f"{e.key} -> {e.dst}": e.lag_summary().histogram for e in diagram.received}
        out["lags"] = np.array(json.dumps(lags))
        np.savez(a.out, **out)
        return 0
    finally:
        link.close()


if __name__ == "__main__":
    sys.exit(main())
