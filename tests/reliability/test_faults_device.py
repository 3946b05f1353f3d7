"""Link faults between the target side (this process: the device boards) and a device node
process (`brahma device`, or fault_device.py for faults on the device's own messages).

Case by case, the expected detection and safe state:
  DAC frames lost 1 / 10 / 50 %   the device's LinkStats count every lost frame; the device
                                  holds the last code (zero-order hold) and its watchdog does
                                  not trip while no gap reaches watchdog_s
  every DAC frame lost            the device's watchdog trips after watchdog_s: amplifier off
                                  (0 V), WATCHDOG reported; frames again: RESUMED
  counts lost 10 / 50 %           the target's LinkStats count them; reads stay fresh (never
                                  200 reads in a row without a sample)
  device node frozen (SIGSTOP)    the target's counter read raises StaleStreamError after
                                  stale_after reads; its DAC goes to the safe state (0 V frame)
"""

import time

import numpy as np
import pytest
from reliability_rig import DEADLINE_S, DeviceProcess, wait_for

from brahma.hil.device_board import DAC_TOPIC, DeviceCode, StaleStreamError
from brahma.io.driver import LifecycleState
from brahma.wire.faults import FaultSpec, decide, paused, topic_rng

PERIOD_S = 2e-3  # this side writes a DAC frame and reads the counter every 2 ms


def dropped_seqs(spec, topic, n):
    """The sequence numbers among the first n messages of a topic that the spec drops."""
    rng = topic_rng(spec, topic)
    return [k for k in range(n) if decide(spec, rng).drop]


def longest_run(seqs):
    best = run = 0
    for a, b in zip([-2, *seqs], seqs, strict=False):
        run = run + 1 if b == a + 1 else 1
        best = max(best, run)
    return best


@pytest.mark.parametrize("p", [0.01, 0.1, 0.5])
def test_lost_dac_frames_are_counted_and_the_device_holds_the_last_code(p, record):
    spec = FaultSpec(drop=p, seed=3, topics=(DAC_TOPIC,))
    # watchdog 0.5 s: far above the longest gap the loss makes (tens of ms), and above what a
    # loaded machine's scheduling adds to it
    dev = DeviceProcess(f"loss{int(p * 100)}", faults=spec, watchdog_s=0.5).activate()
    try:
        start = dev.quad.latest_sensors(0)
        deadline = time.monotonic() + DEADLINE_S
        while (dev.link.faults_snapshot()["topics"].get(DAC_TOPIC, {}).get("messages", 0) < 250
               and time.monotonic() < deadline):  # 250 frames, however loaded the machine is
            dev.drive(2.0, 0.05, PERIOD_S)
        end = dev.quad.latest_sensors(0)
        injected = dev.link.faults_snapshot()["topics"][DAC_TOPIC]
    finally:
        summary = dev.stop()
    stream = summary["link"]["received"][DAC_TOPIC]["streams"]["1"]
    dropped, sent = injected["dropped"], injected["messages"]
    assert sent >= 250 and dropped >= (1 if p >= 0.1 else 0)
    drops = dropped_seqs(spec, DAC_TOPIC, sent)
    assert len(drops) == dropped
    gap_frames = longest_run(drops)
    first = min(set(range(sent)) - set(drops))  # LinkStats counts gaps after the first frame
    visible = sum(first < k < stream["last_seq"] for k in drops)  # ...and before the newest
    # detected: every dropped frame counted (plus the stream's own congestion drops, if any)
    assert visible <= stream["lost"] <= visible + 0.2 * sent
    assert stream["delivered"] <= sent - dropped  # (the last ones may land after the STOP)
    assert gap_frames * PERIOD_S < 0.05  # so no gap comes near the 0.5 s watchdog...
    assert summary["watchdog_trips"] == 0  # ...and it did not trip
    assert end.body.counts[0] - start.body.counts[0] > 500  # the motor kept turning
    record("fault", f"DAC frames lost {p:.0%} (target -> device)",
           expected="counted by the device; the last code held; no watchdog trip (gaps "
                    "far below its 0.5 s)",
           detection=f"{stream['lost']} lost counted = the {visible} dropped between the "
                     f"first and the newest frame ({dropped} injected of {sent})",
           data_lost=f"{dropped} frames (longest gap {gap_frames} frames)",
           state="running (no watchdog trip)", n=sent)


def test_losing_every_dac_frame_trips_the_device_watchdog_to_0_volts(record):
    dev = DeviceProcess("lossall", faults="topics=dac", watchdog_s=0.1).activate()
    try:
        dev.drive(3.0, 0.3, PERIOD_S)
        dev.quad.statuses(0)
        t_cut = time.monotonic()
        dev.link.set_faults("drop=1,topics=dac")
        codes = []
        while DeviceCode.WATCHDOG not in codes:
            assert time.monotonic() - t_cut < DEADLINE_S, "no watchdog report"
            dev.drive(3.0, 0.004, PERIOD_S)  # still commanded, never delivered
            codes += [m.body.code for m in dev.quad.statuses(0)]
        detected_s = time.monotonic() - t_cut
        rest = dev.quad.latest_sensors(0)
        assert wait_for(lambda: dev.quad.latest_sensors(0).tick > rest.tick + 300)
        dev.drive(3.0, 0.2, PERIOD_S)
        coasted = dev.quad.latest_sensors(0)
        dev.drive(3.0, 0.1, PERIOD_S)
        assert dev.quad.latest_sensors(0).body.counts == coasted.body.counts  # at rest: 0 V
        assert dev.quad.heartbeat(0).body.state.name == "READY"  # amplifier disabled
        dev.link.set_faults("topics=dac")
        dev.drive(3.0, 0.1, PERIOD_S)
        assert DeviceCode.RESUMED in [m.body.code for m in dev.quad.statuses(0)]
    finally:
        summary = dev.stop()
    assert summary["watchdog_trips"] >= 1  # (a loaded machine may add one before the cut)
    assert detected_s >= 0.1
    record("fault", "every DAC frame lost (target -> device)",
           expected="device watchdog (0.1 s): amplifier off, 0 V; resumes with frames",
           detection=f"WATCHDOG reported {detected_s * 1e3:.0f} ms after the cut "
                     "(watchdog 100 ms)",
           data_lost="the frames of the cut", state="0 V (READY), then RESUMED")


@pytest.mark.parametrize("p", [0.1, 0.5])
def test_lost_counts_are_counted_and_the_reads_stay_fresh(p, record):
    spec = f"drop={p},seed=5,topics=device/*/sensors"
    # stale after 200 empty reads (>= 0.4 s): a loaded 2-core machine can deschedule the node
    # for 100 ms; the loss alone would need 200 lost samples in a row (~1e-60 at 50 %)
    dev = DeviceProcess(f"sloss{int(p * 100)}", device_faults=spec, stale_after=200)
    dev.activate()
    try:
        dev.drive(2.0, 1.0, PERIOD_S)  # every read had a new sample within 200 reads
        stats = dev.quad._served[0].sensors.stats(11).snapshot()
        assert dev.quad.stale_channels == ()
    finally:
        summary = dev.stop()
    topic = "device/0/sensors"
    injected = summary["faults"]["topics"][topic]
    # the target counts every drop between the first sample it got and the newest one at its
    # snapshot (the device went on publishing until STOP)
    drops = dropped_seqs(FaultSpec.parse(spec), topic, injected["messages"])
    assert len(drops) == injected["dropped"]
    first = min(set(range(injected["messages"])) - set(drops))
    visible = sum(first < k < stats["last_seq"] for k in drops)
    # every injected drop counted; beyond them, the stream's own congestion drops (its QoS
    # drops rather than waits, by design), a few on a loaded machine
    assert visible <= stats["lost"] <= visible + 0.2 * injected["messages"]
    own = stats["lost"] - visible
    record("fault", f"counts lost {p:.0%} (device -> target)",
           expected="counted by the target; reads stay fresh (stale after 200 empty reads)",
           detection=f"{stats['lost']} lost counted = the {visible} injected drops the "
                     f"target could see + {own} dropped by the stream's congestion control "
                     f"({injected['dropped']} injected of {injected['messages']})",
           data_lost=f"{injected['dropped']} samples", state="running, never stale",
           n=injected["messages"])


def test_a_frozen_device_node_is_a_stale_stream_and_the_dac_goes_to_0_volts(record):
    dev = DeviceProcess("frozen", stale_after=20).activate()
    try:
        dev.drive(3.0, 0.3, PERIOD_S)
        reads = 0
        with paused(dev.proc):
            with pytest.raises(StaleStreamError, match=r"stale counts on channel\(s\) 0"):
                while True:
                    dev.dac.write(3.0, 0)
                    dev.quad.read_counts(0)
                    reads += 1
                    time.sleep(PERIOD_S)
            dev.dac.fault("stale counts")  # what the target's safe state does
            assert dev.dac.state is LifecycleState.CONFIGURED and dev.dac.last_fault
            assert np.all(dev.dac.output_codes() == 2048)
        # resumed: the newest frame it finds is the safe state's 0 V
        assert wait_for(lambda: dev.quad.latest_sensors(0) is not None)
        first = dev.quad.latest_sensors(0)
        assert wait_for(lambda: dev.quad.latest_sensors(0).tick > first.tick + 400)
        a = dev.quad.latest_sensors(0)
        assert wait_for(lambda: dev.quad.latest_sensors(0).tick > a.tick + 100)
        assert dev.quad.latest_sensors(0).body.counts == a.body.counts  # at rest
    finally:
        summary = dev.stop()
    assert summary is not None
    assert 20 <= reads <= 21  # detected at the stale_after-th read without a sample
    record("fault", "device node frozen (SIGSTOP) while driven",
           expected="stale stream after stale_after = 20 reads; DAC to 0 V",
           detection=f"StaleStreamError at read {reads} (~{reads * PERIOD_S * 1e3:.0f} ms)",
           data_lost="the counts of the pause", state="DAC fault state (0 V); the node "
           "comes to rest after SIGCONT")
