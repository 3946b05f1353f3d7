"""Test harness: a device node in its own process, and this process as the target side (a link,
optionally a FaultyLink, and the device boards), as a target would drive it."""

import json
import sys
import time
from pathlib import Path

from helpers import wait_until
from helpers.device_process import DeviceNodeProcess

from brahma.wire.faults import FaultyLink
from brahma.wire.link import Link, free_local_port

DEADLINE_S = 20.0
FAULT_DEVICE = Path(__file__).with_name("fault_device.py")
DEVICE_NODE = 11
EXT_TOKEN = "reliability-ext-token"  # the session's `brahma target --ext` (conftest)


class DeviceProcess(DeviceNodeProcess):
    """A device node process (channel 0, free mode: `DeviceNode`, as `brahma device` runs it,
    started by fault_device.py, which skips the CLI's 4 s start) connected to this side's
    link on `rig`. `faults`: a spec for this side's publishers (the DAC frames and commands it
    sends); `device_faults`: a spec for the device's own publishers (counts, heartbeats,
    statuses)."""

    def __init__(self, rig, *, faults=None, device_faults=None, stale_after=20,
                 watchdog_s=0.1):
        port = free_local_port()
        listen = [f"tcp/127.0.0.1:{port}"]
        link = (Link.open(1, rig=rig, listen=listen) if faults is None
                else FaultyLink.open(1, faults=faults, rig=rig, listen=listen))
        self.summary = None
        self.rig = rig
        self.endpoint = f"tcp/127.0.0.1:{free_local_port()}"  # the device's own, for others
        super().__init__(
            link,
            [sys.executable, str(FAULT_DEVICE), "--node-id", str(DEVICE_NODE), "--connect",
             listen[0], "--listen", self.endpoint, "--rig", rig, "--inject",
             device_faults or "none", "--watchdog-s", str(watchdog_s)],
            {"mode": "free", "activate_timeout_s": DEADLINE_S, "stale_after": stale_after})

    def drive(self, volts, seconds, period_s=2e-3, read=True):
        """Write `volts` every period for `seconds` (and read the counter), as a target loop."""
        end = time.monotonic() + seconds
        while time.monotonic() < end:
            self.dac.write(volts, 0)
            if read:
                self.quad.read_counts(0)
            time.sleep(period_s)

    def stop(self):
        """STOP; the node's JSON summary (None if it was killed or did not answer).
        Idempotent: a second call returns the first one's answer."""
        if self.link.closed:
            return self.summary
        out = self.stop_process(DEADLINE_S)
        lines = (out or "").strip().splitlines()
        self.summary = json.loads(lines[-1]) if lines else None
        return self.summary


def wait_for(condition, timeout_s=DEADLINE_S, period_s=0.005):
    """Poll until `condition()` holds; False after the timeout."""
    return wait_until(condition, timeout_s, period_s)
