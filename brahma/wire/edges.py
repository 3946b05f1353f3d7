"""A diagram's edges between nodes over the link (`brahma.blocks.remote.EdgeTransport`): an edge
is the topic "edge/<block>/<port>" of its source output, each sample a `Signal` message whose
header tick is the sample's stamp. Receivers are polled inboxes (no callback thread): the
reading task takes the samples in at its step."""

from __future__ import annotations

import numpy as np

from brahma.blocks.block import PortSpec
from brahma.blocks.remote import RemoteEdgeError
from brahma.wire.link import Inbox, Link
from brahma.wire.schema import Signal


class LinkEdgeSender:
    def __init__(self, link: Link, key: str, reliable: bool) -> None:
        self._link, self.key, self._reliable = link, key, reliable

    def send(self, value: np.ndarray, tick: int) -> None:
        self._link.publish(self.key, Signal(value), tick=tick, reliable=self._reliable)


class LinkEdgeReceiver:
    def __init__(self, inbox: Inbox, key: str) -> None:
        self.inbox, self.key = inbox, key
        self._rejected = 0

    def take(self, timeout_s: float) -> tuple[np.ndarray, int] | None:
        m = self.inbox.poll() if timeout_s <= 0 else self.inbox.wait(timeout_s)
        if m is None:
            errors = self.inbox.errors
            if sum(errors.values()) > self._rejected:  # never silent: a malformed sample
                self._rejected = sum(errors.values())
                raise RemoteEdgeError(f"edge {self.key}: rejected message(s) {errors}")
            return None
        return m.body.values, m.tick


class LinkEdges:
    """Senders and receivers of a node's cross-node edges on `link`. `reliable`: a sender waits
    for room rather than drop a sample (lockstep; real time drops, as the I/O frames do).
    `queue_size`: the samples a receiver keeps until its task takes them in."""

    def __init__(self, link: Link, *, reliable: bool = False, queue_size: int = 1024) -> None:
        self.link, self.reliable, self.queue_size = link, reliable, queue_size
        self.senders: list[LinkEdgeSender] = []
        self.receivers: list[LinkEdgeReceiver] = []

    def sender(self, key: str, spec: PortSpec) -> LinkEdgeSender:
        s = LinkEdgeSender(self.link, key, self.reliable)
        self.senders.append(s)
        return s

    def wait_for_readers(self, timeout_s: float) -> list[str]:
        """Wait until every sent edge has a subscriber; the keys that still have none."""
        return [s.key for s in self.senders
                if not self.link.wait_for_subscribers(s.key, timeout_s)]

    def receiver(self, key: str, spec: PortSpec) -> LinkEdgeReceiver:
        r = LinkEdgeReceiver(self.link.subscribe(key, Signal, polled=True,
                                                 queue_size=self.queue_size), key)
        self.receivers.append(r)
        return r
