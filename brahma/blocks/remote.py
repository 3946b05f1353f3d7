"""Edges between nodes. A diagram whose blocks are assigned to nodes (`DiagramBuilder.add(...,
node=...)`) is built once per node (`build(node=..., edges=...)`): each node runs its own blocks;
an edge from one of its blocks to another node's is sent after the writer's step, an edge from
another node's block is received into a mailbox before the reader's task reads it. The same
diagram then runs in one process (every edge a mailbox) or split across nodes by the rig file.

The transport is the caller's (`EdgeTransport`: the link's `brahma.wire.edges.LinkEdges` over
Zenoh, or an in-memory one in a test); an edge's key is "edge/<block>/<port>" of its source.

Two ways to read a received edge:
    latest   (real time) the newest sample received so far; the reader's lag is measured, as
             for a mailbox between tasks (`Diagram.edge_lag`);
    lockstep (`wait_s` > 0) the sample the reader would see in one process: at reader tick k,
             the writer's step at s = its last tick <= k (k - 1 if the writer's task comes
             after the reader's in the diagram's order), stamped s (+ the writer's divisor for
             an `at_end` output); it waits up to `wait_s` for it. A missing sample raises
             `RemoteEdgeError`, so a split run equals the one-process run sample for sample.
"""

from __future__ import annotations

from collections.abc import Callable
from typing import Protocol

import numpy as np

from brahma.blocks.block import PortRef, PortSpec
from brahma.errors import BrahmaError
from brahma.rt.ports import LagSummary, Mailbox


class RemoteEdgeError(BrahmaError):
    """A received edge cannot give the reader what it needs (lost, late, or malformed)."""


class EdgeSender(Protocol):
    def send(self, value: np.ndarray, tick: int) -> None: ...


class EdgeReceiver(Protocol):
    def take(self, timeout_s: float) -> tuple[np.ndarray, int] | None:
        """The next sample received (value, stamped tick) in arrival order, waiting up to
        `timeout_s`; None if none came."""
        ...


class EdgeTransport(Protocol):
    def sender(self, key: str, spec: PortSpec) -> EdgeSender: ...

    def receiver(self, key: str, spec: PortSpec) -> EdgeReceiver: ...


def edge_key(src: PortRef) -> str:
    """The transport key of the edges leaving output `src`."""
    return f"edge/{src.block.name}/{src.spec.name}"


class SendingEdge:
    """A mailbox's `write` face over a sender: the diagram writes it after the writer's step."""

    def __init__(self, sender: EdgeSender) -> None:
        self._sender = sender

    def write(self, value: np.ndarray, tick: int) -> None:
        self._sender.send(value, tick)


class ReceivingEdge:
    """Fills `box` from a receiver before the reading task reads it (module docstring). The
    box's initial value is stamped -1: no sample carries that stamp."""

    def __init__(self, key: str, dst: str, spec: PortSpec, receiver: EdgeReceiver,
                 box: Mailbox, *, expected: Callable[[int], int] | None = None,
                 wait_s: float = 0.0) -> None:
        self.key, self.dst, self._spec = key, dst, spec
        self._receiver, self._box = receiver, box
        self._expected, self._wait_s = expected, float(wait_s)
        self.received = 0

    def _check(self, value: np.ndarray, tick: int) -> None:
        if value.shape != (self._spec.size,) or value.dtype != np.dtype(self._spec.dtype):
            raise RemoteEdgeError(f"edge {self.key}: expected {self._spec.size} x "
                                  f"{self._spec.dtype}, received {value.dtype} of shape "
                                  f"{value.shape} (tick {tick})")

    def pump(self, tick: int) -> None:
        """Take in what arrived: the newest (latest) or the sample tick `tick` reads."""
        if self._expected is None:
            newest = None
            while (s := self._receiver.take(0.0)) is not None:
                newest = s
            if newest is not None:
                self._put(*newest)
            return
        want = self._expected(tick)
        have = self._box.read()
        if want < 0 or (have is not None and have.tick == want):
            return  # before the writer's first step (the initial value), or already in
        while True:
            s = self._receiver.take(self._wait_s)
            if s is None:
                raise RemoteEdgeError(f"edge {self.key}: no sample stamped {want} within "
                                      f"{self._wait_s:g} s (reader tick {tick})")
            if s[1] == want:
                self._put(*s)
                return
            if s[1] > want:
                raise RemoteEdgeError(f"edge {self.key}: the sample stamped {want} was lost "
                                      f"(received {s[1]} next; reader tick {tick})")

    def lag_summary(self) -> LagSummary | None:
        """Reader tick minus the stamp of the sample read, over the reads so far."""
        return self._box.lag_summary()

    def _put(self, value: np.ndarray, tick: int) -> None:
        self._check(value, tick)
        self._box.write(value, tick)
        self.received += 1


def lockstep_stamp(writer_divisor: int, offset: int, writer_first: bool) -> Callable[[int], int]:
    """At reader tick k, the stamp of the sample one process would show (module docstring);
    negative before the writer's first step."""
    d = writer_divisor

    def expected(k: int) -> int:
        last = k if writer_first else k - 1
        if last < 0:
            return -1
        return (last // d) * d + offset

    return expected
