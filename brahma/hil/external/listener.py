"""The External Mode server's own listener, hardened against half-open connections (issue 14).

Zenoh accepts at most `accept_pending` connections that have not finished its handshake, each
for up to `accept_timeout`; with its defaults (100, 10 s) 200 idle TCP connections lock new
clients out for 10 s. Here a connection has `ACCEPT_TIMEOUT_MS` to finish its handshake (a
loopback handshake takes milliseconds) and `ACCEPT_PENDING` may wait at once, so a lockout
needs that many connections every few seconds (the process's file descriptors bound it too).

    link = Link(ListenerConfig(0, listen=("tcp/127.0.0.1:7450",)))
"""

from __future__ import annotations

from dataclasses import dataclass

import zenoh

from brahma.wire.link import LinkConfig

ACCEPT_TIMEOUT_MS = 3000
ACCEPT_PENDING = 512


@dataclass(frozen=True)
class ListenerConfig(LinkConfig):
    """A `LinkConfig` whose listener drops unfinished handshakes sooner and holds more."""

    accept_timeout_ms: int = ACCEPT_TIMEOUT_MS
    accept_pending: int = ACCEPT_PENDING

    def zenoh_config(self) -> zenoh.Config:
        cfg = super().zenoh_config()
        cfg.insert_json5("transport/unicast/accept_timeout", str(int(self.accept_timeout_ms)))
        cfg.insert_json5("transport/unicast/accept_pending", str(int(self.accept_pending)))
        return cfg
