"""Boards whose channels are served by device nodes over the HIL link (spec §0 hybrid HIL, §7 H2,
H4): `DeviceDac` (an IP220) and `DeviceQuadrature` (an IP-Quadrature). They implement the same
ABCs as the simulated and the real boards, so the target cannot tell them apart; a device node
(`brahma device`, `brahma.hil.nodes.device`) on the other side plays the motor and its encoder.

It lives in `brahma.hil`, not with the other boards in `brahma.io`, because its wire is the
HIL link: `brahma.io` stays free of the layers above it.

Protocol (rig key prefix `brahma/<rig>/`; bodies of `brahma.wire.schema`):
  DAC_TOPIC "dac"                   target -> devices: DacOut with the whole IP220 image
                                    (16 codes); device K drives its motor from code K. Tick:
                                    the target's period index. A frame with a negative tick is a
                                    sync request: the device replies with its current reading
                                    and neither latches the codes nor advances.
  sensors_topic(K) "device/K/sensors"  device K -> target: SensorsIn((count,), (adc_code,)), the
                                    device's signed 24-bit counter and its current monitor code.
                                    Free-running mode: every device period, tick = the device's
                                    own tick. Lockstep: one reply per DAC frame, tick = the
                                    frame's tick, count = the encoder at the end of that period.
  heartbeat_topic(K), status_topic(K)  Heartbeat and Status (codes: `DeviceCode`).
  COMMAND_TOPIC "command"           Command START/STOP/RESET/ESTOP for a node id or BROADCAST.

Device channel K is the node's `--channel K`: its code in the DAC frame and its topics. By default
counter channel K is served by device K; a mapping (`channels` = {counter: device}) serves
another one (a device on DAC channel 6 counted on channel 2). Unserved counter channels read 0
(nothing connected). Activation zeroes the served counters at the device's
reading then (as the board does). The link carries no index pulses: index_mode must be "off".

Stale streams: every counter read checks whether a new sample arrived on the channel since the
previous read. After `stale_after` consecutive reads without one, and (`stale_after_s` > 0) at
least `stale_after_s` of wall time since the last one, the read raises `StaleStreamError` (and
`stale_channels` lists it) until samples flow again: the target's loop faults and its drivers
go to the safe state. Both, so that neither a burst of catch-up reads (a late target running
ticks faster than real time) nor a target too slow to make many reads hides or fakes a dead
device. In lockstep mode a read first waits up to
`sync_timeout_s` for the reply to the last DAC frame written (paired `DeviceDac`).
"""

from __future__ import annotations

import enum
import threading
import time
from collections.abc import Mapping
from types import MappingProxyType
from typing import Any, ClassVar

import numpy as np

from brahma.hil.defaults import ACTIVATE_TIMEOUT_S, DEVICE_MODES, STALE_AFTER, SYNC_TIMEOUT_S
from brahma.io.counter import to_register
from brahma.io.dac import DacBoard
from brahma.io.driver import LifecycleState
from brahma.io.errors import DriverConfigError, IoError
from brahma.io.quadrature import QuadratureBoard
from brahma.wire.link import Inbox, Link, LinkError
from brahma.wire.schema import DacOut, Heartbeat, Message, SensorsIn, Status

DAC_TOPIC = "dac"
COMMAND_TOPIC = "command"
SYNC_TICK = -1  # tick of a sync frame (read without advancing)
MODES = DEVICE_MODES  # declared once, in hil.defaults
_SYNC_RETRY_S = 0.05


def sensors_topic(channel: int) -> str:
    return f"device/{channel}/sensors"


def heartbeat_topic(channel: int) -> str:
    return f"device/{channel}/heartbeat"


def status_topic(channel: int) -> str:
    return f"device/{channel}/status"


class DeviceCode(enum.IntEnum):
    """Status codes a device node reports."""

    STARTED = 1
    WATCHDOG = 2  # no DAC frame for the watchdog time: amplifier disabled (0 V)
    RESUMED = 3  # DAC frames again after a watchdog trip
    BAD_FRAME = 4  # a DAC frame without this device's channel
    OVERRUN = 5  # the device's own loop missed periods
    ESTOP = 6
    RESET = 7
    MODEL_FAULT = 8  # the model's state is no longer finite: amplifier disabled


class DeviceLinkError(IoError):
    """The device link failed: no device answered, or a frame could not be sent."""


class StaleStreamError(IoError):
    """A served channel's counts stopped arriving (the device node died, hung or lost the link)."""


class DeviceDac(DacBoard):
    """An IP220 whose image goes to the device nodes: every write publishes one DacOut of all
    16 codes. Ticks: 0, 1, 2, ... per frame since activation, or the value of `set_tick`. Write
    once per period (a lockstep device advances one period per frame). The safe state (0 V) is
    published as a frame too; if the link is down, the devices' own watchdogs take over."""

    def __init__(self, link: Link, name: str | None = None) -> None:
        super().__init__(name or "device-IP220")
        self._link = link
        self._codes = np.full(self.n_channels, self.converter.zero_code, dtype=np.int64)
        self._next_tick = 0
        self.last_tick = SYNC_TICK  # tick of the last frame written (SYNC_TICK: none yet)

    def output_codes(self) -> np.ndarray:
        return self._codes.copy()

    def set_tick(self, tick: int) -> None:
        """The tick stamped on the next frame (then +1 per frame)."""
        self._next_tick = int(tick)

    def publish_sync(self) -> None:
        """Ask every device for its current reading (a frame with SYNC_TICK); allowed in any
        state, since it neither drives nor advances a device."""
        self._send(SYNC_TICK)

    def _send(self, tick: int) -> None:
        try:
            self._link.publish(DAC_TOPIC, DacOut(tuple(self._codes.tolist())), tick=tick)
        except LinkError as e:
            raise DeviceLinkError(f"{self.name}: cannot send the DAC frame: {e}") from None

    def _on_activate(self) -> None:
        self._codes[:] = self.converter.zero_code
        self._next_tick = 0
        self.last_tick = SYNC_TICK

    def _write_hw(self, channels: np.ndarray, codes: np.ndarray) -> None:
        self._codes[channels] = codes
        tick = self._next_tick
        self._send(tick)
        self.last_tick = tick
        self._next_tick = tick + 1

    def _apply_safe_state(self) -> None:
        self._codes[:] = self.converter.zero_code
        if self.state is not LifecycleState.ACTIVE or self._link.closed:
            return
        try:
            self._write_hw(np.arange(0), np.zeros(0, dtype=np.int64))
        except DeviceLinkError as e:
            self.last_fault = str(e)


def _channel_pairs(spec: Any) -> tuple[tuple[int, int], ...] | None:
    """(counter channel, device channel) pairs, sorted, or None if `spec` is malformed."""
    if isinstance(spec, int) and not isinstance(spec, bool):
        spec = (spec,)
    if isinstance(spec, Mapping):
        pairs = tuple(spec.items())
    elif isinstance(spec, list | tuple):
        pairs = tuple((c, c) for c in spec)
    else:
        return None
    ints = all(isinstance(v, int) and not isinstance(v, bool) for pair in pairs for v in pair)
    devices = [d for _, d in pairs]
    if not pairs or not ints or len(set(devices)) != len(devices):
        return None
    return tuple(sorted(pairs))


class _Channel:
    """One served counter channel: its inboxes and freshness bookkeeping."""

    def __init__(self, link: Link, channel: int, polled: bool) -> None:
        # a free-running device's 1 kHz stream is polled by the loop (no callback thread that
        # competes with it for the GIL); lockstep reads wait for the reply, woken by a callback
        self.arrived = threading.Event()
        self.sensors: Inbox = link.subscribe(
            sensors_topic(channel), SensorsIn, polled=polled,
            callback=None if polled else lambda _m: self.arrived.set())
        self.status: Inbox = link.subscribe(status_topic(channel), Status)
        self.heartbeat: Inbox = link.subscribe(heartbeat_topic(channel), Heartbeat,
                                               queue_size=1)
        self.zero = 0  # register value that reads 0
        self.unchanged = 0  # consecutive reads without a new sample
        self.fresh_at = time.monotonic()  # when a read last found a new sample

    def register(self) -> int:
        s = self.sensors.latest()
        return 0 if s is None else int(to_register(s.value.body.counts[0]))

    def arrival(self, timeout_s: float) -> bool:
        """Wait up to `timeout_s` for a sample after the last `fresh` (and `arrived.clear`)."""
        if self.sensors.polled:
            return self.sensors.wait(timeout_s) is not None
        return self.arrived.wait(timeout_s)

    def fresh(self) -> bool:
        """Whether a sample arrived since the last call (drains the queue)."""
        got = False
        while self.sensors.poll() is not None:
            got = True
        return got

    def wait_tick(self, tick: int, timeout_s: float) -> bool:
        """Wait until the latest sample's tick is >= `tick`."""
        deadline = time.monotonic() + timeout_s
        while True:
            s = self.sensors.latest()
            if s is not None and s.tick >= tick:
                return True
            self.arrived.clear()
            s = self.sensors.latest()
            if s is not None and s.tick >= tick:
                return True
            left = deadline - time.monotonic()
            if left <= 0 or not self.arrived.wait(left):
                return False


class DeviceQuadrature(QuadratureBoard):
    """An IP-Quadrature whose served channels count a device node's encoder (module doc).

    Configuration keys (besides slot and index_mode): channels (the served counter channels,
    each fed by the device node of the same --channel, default (0,); or a mapping counter
    channel -> device channel, e.g. {2: 6} for the device on DAC channel 6), mode
    ("free" | "lockstep"), stale_after (reads, default STALE_AFTER: 50), stale_after_s (wall
    time without a sample as well, default 0: reads only), sync_timeout_s (lockstep, default
    SYNC_TIMEOUT_S: 0.01), activate_timeout_s (default ACTIVATE_TIMEOUT_S: 10). Lockstep needs
    the paired `dac`.
    """

    param_defaults: ClassVar[Mapping[str, Any]] = MappingProxyType({
        **QuadratureBoard.param_defaults, "channels": (0,), "mode": "free",
        "stale_after": STALE_AFTER, "stale_after_s": 0.0, "sync_timeout_s": SYNC_TIMEOUT_S,
        "activate_timeout_s": ACTIVATE_TIMEOUT_S})

    def __init__(self, link: Link, dac: DeviceDac | None = None, name: str | None = None) -> None:
        super().__init__(name or "device-IP-Quadrature")
        self._link = link
        self._dac = dac
        self._served: dict[int, _Channel] = {}
        self._all: dict[int, _Channel] = {}  # every channel subscribed so far
        self._activating = False

    # --- configuration
    def _check_params(self, params: dict[str, Any]) -> dict[str, Any]:
        p = super()._check_params(params)
        if any(m != "off" for m in p["index_mode"]):
            raise DriverConfigError(f"{self.name}: the device link carries no index pulses; "
                                    f"index_mode must be 'off', got {params['index_mode']!r}")
        pairs = _channel_pairs(p["channels"])
        if pairs is None or any(not 0 <= c < self.n_channels or not 0 <= d < DacBoard.n_channels
                                for c, d in pairs):
            raise DriverConfigError(
                f"{self.name}: channels must be distinct counter channels in "
                f"0..{self.n_channels - 1} (each served by the device of the same channel), or "
                f"a mapping counter channel -> device channel (0..{DacBoard.n_channels - 1}), "
                f"got {p['channels']!r}")
        if p["mode"] not in MODES:
            raise DriverConfigError(f"{self.name}: mode must be one of {MODES}, "
                                    f"got {p['mode']!r}")
        if p["mode"] == "lockstep" and self._dac is None:
            raise DriverConfigError(f"{self.name}: lockstep mode needs the paired DeviceDac "
                                    f"(DeviceQuadrature(link, dac=...))")
        if not isinstance(p["stale_after"], int) or p["stale_after"] < 1:
            raise DriverConfigError(f"{self.name}: stale_after must be an int >= 1, "
                                    f"got {p['stale_after']!r}")
        for key in ("stale_after_s", "sync_timeout_s", "activate_timeout_s"):
            v = p[key]
            if not isinstance(v, int | float) or not 0 <= v < 3600:
                raise DriverConfigError(f"{self.name}: {key} must be seconds in 0..3600, "
                                        f"got {v!r}")
        return {**p, "channels": pairs}

    def _on_configure(self, params: Mapping[str, Any]) -> None:
        polled = params["mode"] == "free"
        for _, d in params["channels"]:
            if d in self._all and self._all[d].sensors.polled != polled:  # the mode changed
                raise DriverConfigError(f"{self.name}: device channel {d} was configured in "
                                        f"the other mode; use a new board to change it")
            if d not in self._all:
                self._all[d] = _Channel(self._link, d, polled)
        self._served = {c: self._all[d] for c, d in params["channels"]}

    # --- lifecycle
    def activate(self) -> None:
        self._activating = True  # the board's own first read is not a periodic read
        try:
            super().activate()
        finally:
            self._activating = False

    def _on_activate(self) -> None:
        """Wait for a first sample of every served channel (lockstep: ask with sync frames)."""
        lockstep = self.params["mode"] == "lockstep"
        for ch in self._served.values():
            ch.fresh()
            ch.arrived.clear()
        deadline = time.monotonic() + self.params["activate_timeout_s"]
        waiting = dict(self._served)
        while waiting:
            if lockstep:
                assert self._dac is not None
                self._dac.publish_sync()
            step_end = min(deadline, time.monotonic() + _SYNC_RETRY_S)
            for c, ch in list(waiting.items()):
                if ch.arrival(max(0.0, step_end - time.monotonic())):
                    del waiting[c]
            if waiting and time.monotonic() >= deadline:
                missing = ", ".join(map(str, sorted(waiting)))
                raise DeviceLinkError(
                    f"{self.name}: no counts from a device node on channel(s) {missing} within "
                    f"{self.params['activate_timeout_s']} s (is `brahma device --channel "
                    f"<K> --rig {self._link.config.rig}` running, connected and in "
                    f"{self.params['mode']} mode?)")
        for ch in self._served.values():
            ch.fresh()
            ch.zero = ch.register()
            ch.unchanged = 0
            ch.fresh_at = time.monotonic()

    # --- reads
    @property
    def stale_channels(self) -> tuple[int, ...]:
        """Served channels whose stream is stale now."""
        return tuple(c for c, ch in self._served.items() if self._stale(ch, time.monotonic()))

    def _stale(self, ch: _Channel, now: float) -> bool:
        p = self.params
        return ch.unchanged >= p.get("stale_after", 1) and \
            now - ch.fresh_at >= p.get("stale_after_s", 0.0)

    def latest_sensors(self, channel: int) -> Message | None:
        """The newest SensorsIn message of a served channel (with its ADC code), or None."""
        s = self._served[channel].sensors.latest() if channel in self._served else None
        return None if s is None else s.value

    def statuses(self, channel: int) -> list[Message]:
        """Status messages of a served channel's device since the last call, oldest first."""
        return self._served[channel].status.drain() if channel in self._served else []

    def heartbeat(self, channel: int) -> Message | None:
        s = self._served[channel].heartbeat.latest() if channel in self._served else None
        return None if s is None else s.value

    def _read_registers_hw(self, channels: np.ndarray) -> np.ndarray:
        out = np.zeros(channels.size, dtype=np.int64)
        if self._activating:
            for j, c in enumerate(channels.tolist()):
                ch = self._served.get(c)
                if ch is not None:
                    out[j] = to_register(ch.register() - ch.zero)
            return out
        p = self.params
        wait = p["mode"] == "lockstep" and p["sync_timeout_s"] > 0 and self._dac is not None \
            and self._dac.last_tick >= 0
        stale = []
        for j, c in enumerate(channels.tolist()):
            ch = self._served.get(c)
            if ch is None:
                continue
            if wait:
                ch.wait_tick(self._dac.last_tick, p["sync_timeout_s"])
            now = time.monotonic()
            if ch.fresh():
                ch.unchanged, ch.fresh_at = 0, now
            else:
                ch.unchanged += 1
            if self._stale(ch, now):
                stale.append(c)
            out[j] = to_register(ch.register() - ch.zero)
        if stale:
            self.last_fault = (f"{self.name}: stale counts on channel(s) "
                               f"{', '.join(map(str, stale))}: no new sample for "
                               f"{p['stale_after']} reads"
                               f"{self._stale_time_text()} (device node stopped or link lost)")
            raise StaleStreamError(self.last_fault)
        return out

    def _stale_time_text(self) -> str:
        s = self.params["stale_after_s"]
        return f" and {s * 1e3:g} ms" if s > 0 else ""

    def _reset_hw(self, channels: np.ndarray) -> None:
        for c in channels.tolist():
            if c in self._served:
                self._served[c].zero = self._served[c].register()

    def _read_index_hw(self, channels: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        return np.zeros(channels.size, dtype=bool), np.zeros(channels.size, dtype=np.int64)

    def _clear_index_hw(self, channels: np.ndarray) -> None:
        """No index pulses on the link."""
