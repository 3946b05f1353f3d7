"""Message authentication on the rig's link (issue 14, docs/link.md): nobody without the run's
key drives the motors.

Every message on a protected topic carries a tag: HMAC-SHA256 (the standard library's `hmac`)
over the Zenoh key and the whole frame, truncated to 128 bits and appended to it. The key is
random per run (32 bytes, `write_key`), in a 0600 file of the run directory that each node's
plan names. Since the frame's header holds the sender's id, sequence number (per sender and
topic), tick and stamp, none of them can be forged; a replayed frame is refused by its sequence
number (`brahma.wire.link.Inbox`), and a frame of another run fails its tag.

External Mode's topics ("ext/...") are not protected here: the host's clients hold no link key,
and External Mode checks its own token on every write (`brahma.hil.external`).
"""

from __future__ import annotations

import hmac
import os
import secrets
import stat
import threading
import time
from collections import deque
from collections.abc import Callable
from pathlib import Path
from typing import Any, TextIO

from brahma.errors import BrahmaError, ConfigError

TAG_BYTES = 16  # HMAC-SHA256 truncated to 128 bits
KEY_BYTES = 32
OPEN_PREFIXES = ("ext/",)  # External Mode: its own token


class AuthRefusedError(BrahmaError):
    """A message that is not the run's: `reason` is "unauthenticated" or "bad_mac"."""

    def __init__(self, reason: str, detail: str) -> None:
        super().__init__(f"{reason}: {detail}")
        self.reason = reason


class LinkAuth:
    """Signs and checks the frames of one run's link. `senders`: the node ids of the rig's plan
    (a frame from any other is refused; None: any id)."""

    def __init__(self, key: bytes, senders: frozenset[int] | None = None,
                 open_prefixes: tuple[str, ...] = OPEN_PREFIXES) -> None:
        if not isinstance(key, bytes) or len(key) != KEY_BYTES:
            raise ConfigError(f"link key: expected {KEY_BYTES} bytes, got "
                              f"{len(key) if isinstance(key, bytes) else type(key).__name__}")
        self._key = key
        self.senders = None if senders is None else frozenset(senders)
        self.open_prefixes = open_prefixes

    def protects(self, topic: str) -> bool:
        """Whether messages on `topic` (without the rig prefix) must carry a tag."""
        return not topic.startswith(self.open_prefixes)

    def _tag(self, key_expr: str, frame: bytes) -> bytes:
        return hmac.digest(self._key, key_expr.encode() + b"\0" + frame, "sha256")[:TAG_BYTES]

    def sign(self, key_expr: str, frame: bytes) -> bytes:
        """`frame` with its tag appended, for the Zenoh key `key_expr`."""
        return frame + self._tag(key_expr, frame)

    def check(self, key_expr: str, data: bytes) -> bytes:
        """The frame of a signed message; AuthRefusedError if it has no valid tag."""
        if len(data) <= TAG_BYTES:
            raise AuthRefusedError("unauthenticated", f"{len(data)} bytes: too short for a tag")
        frame, tag = data[:-TAG_BYTES], data[-TAG_BYTES:]
        if not hmac.compare_digest(tag, self._tag(key_expr, frame)):
            raise AuthRefusedError("bad_mac", "the tag does not match the run's key")
        return frame

    def allows(self, node_id: int) -> bool:
        return self.senders is None or node_id in self.senders


class Refusals:
    """The messages a link refused (module docstring): counts by reason, and the newest few
    with the sender's claimed id, for the node's log and console. Any thread."""

    def __init__(self, keep: int = 64) -> None:
        self._lock = threading.Lock()
        self.counts: dict[str, int] = {}
        self.total = 0
        self._recent: deque[dict[str, Any]] = deque(maxlen=keep)

    def add(self, reason: str, claimed: int | None, topic: str, text: str) -> None:
        with self._lock:
            self.counts[reason] = self.counts.get(reason, 0) + 1
            self.total += 1
            self._recent.append({"n": self.total, "reason": reason, "claimed_node": claimed,
                                 "topic": topic, "text": text})

    def since(self, n: int) -> list[dict[str, Any]]:
        """The kept refusals numbered above `n` (numbers count from 1), oldest first."""
        with self._lock:
            return [r for r in self._recent if r["n"] > n]

    def snapshot(self) -> dict[str, Any]:
        with self._lock:
            return {"total": self.total, "by_reason": dict(self.counts)}


class RefusalReporter:
    """Reports a link's refusals as they come (`poll` from the node's own thread): each one as
    a run-log event with the sender's claimed id (`record`), the first `lines` of them on `out`,
    then one line of counts at most every `every_s`, so a flood cannot flood the console."""

    def __init__(self, refusals: Refusals, prefix: str, out: TextIO,
                 record: Callable[[dict[str, Any]], None] | None = None, *, lines: int = 5,
                 every_s: float = 5.0) -> None:
        self.refusals, self.prefix, self.out, self.record = refusals, prefix, out, record
        self.lines, self.every_s = lines, every_s
        self.seen = 0  # the newest refusal number reported
        self._printed = 0
        self._unprinted = 0
        self._next_summary = 0.0

    def poll(self) -> None:
        new = self.refusals.since(self.seen)
        total = max(self.refusals.snapshot()["total"], self.seen)
        for r in new:
            if self.record is not None:
                self.record({"kind": "event", "source": "link", "event": "refused", **r})
            if self._printed < self.lines:
                self._printed += 1
                self._print(f"link refused a message on {r['topic']} (claimed sender "
                            f"{r['claimed_node']}): {r['text']}")
            else:
                self._unprinted += 1
        self._unprinted += total - self.seen - len(new)  # fell out of the kept ones
        self.seen = total
        now = time.monotonic()
        if self._unprinted and now >= self._next_summary:
            counts = self.refusals.snapshot()["by_reason"]
            self._print(f"link refused {self._unprinted} more message(s); so far by reason: "
                        f"{counts}")
            self._unprinted, self._next_summary = 0, now + self.every_s

    def _print(self, text: str) -> None:
        print(f"{self.prefix} WARNING {text}", file=self.out, flush=True)


def auth_from(key_file: Path | None, senders: tuple[int, ...] = ()) -> LinkAuth | None:
    """A node's auth from its plan: the run key file and the plan's node ids (None without a
    key file: an unauthenticated link, as a stand-alone node on its own bench)."""
    if key_file is None:
        return None
    return LinkAuth(read_key(key_file), frozenset(senders) or None)


def write_key(path: Path) -> bytes:
    """A new random run key, written as hex to `path` with mode 0600; returns it."""
    key = secrets.token_bytes(KEY_BYTES)
    fd = os.open(path, os.O_WRONLY | os.O_CREAT | os.O_TRUNC, 0o600)
    try:
        os.fchmod(fd, 0o600)
        os.write(fd, key.hex().encode() + b"\n")
    finally:
        os.close(fd)
    return key


def read_key(path: Path) -> bytes:
    """The run key in `path`; ConfigError if it is missing, malformed, or readable by others."""
    try:
        mode = os.stat(path).st_mode
        text = Path(path).read_text().strip()
    except OSError as e:
        raise ConfigError(f"link key file {path}: {e.strerror or e}") from None
    if mode & (stat.S_IRWXG | stat.S_IRWXO):
        raise ConfigError(f"link key file {path}: mode {stat.S_IMODE(mode):04o} lets others "
                          "read it; expected 0600")
    try:
        key = bytes.fromhex(text)
    except ValueError:
        key = b""
    if len(key) != KEY_BYTES:
        raise ConfigError(f"link key file {path}: expected {2 * KEY_BYTES} hex digits")
    return key
