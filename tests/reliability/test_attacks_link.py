"""A rogue peer against a real `brahma run` (issue 14 item 1): a process on the same machine that
knows the rig's documented schema and endpoints but not the run's key connects to the target's
and the controller node's Zenoh endpoints while the classical rig runs, and sends DAC frames
(as the controller, far-future ticks and sequence numbers), fake sensor frames, STOP, a
sign-flipped K, and sensor frames it captured from the target, replayed. The run is as fast as
possible, each tick waiting for its command, so it is deterministic: the outputs of the attacked
run equal a clean run's sample for sample, the controller ended only at the run's own STOP, and
every refusal is counted and reported (console, run logs, summary)."""

from __future__ import annotations

import json
import subprocess
import sys
import threading
import time
from pathlib import Path

import numpy as np
import pytest
import zenoh
from reliability_rig import wait_for

from brahma.logs import read_log
from brahma.wire.schema import (
    BROADCAST,
    Command,
    CommandCode,
    DacOut,
    Message,
    ParamWrite,
    SensorsIn,
    encode,
)

DURATION_S = "4"
SIGNALS = ("voltage", "dac_code", "joint_angle", "reference")


def brahma_run(out: Path) -> subprocess.Popen:
    return subprocess.Popen(
        [sys.executable, "-m", "brahma.host.cli", "run", "--rig", "classical", "--headless",
         "--duration", DURATION_S, "--no-rt", "--afap", "--out", str(out), "--token", "t"],
        stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)


def rogue_session(endpoint: str) -> zenoh.Session:
    cfg = zenoh.Config()
    cfg.insert_json5("mode", json.dumps("peer"))
    cfg.insert_json5("scouting/multicast/enabled", "false")
    cfg.insert_json5("connect/endpoints", json.dumps([endpoint]))
    return zenoh.open(cfg)


def forged(body, node_id: int, seq: int, tick: int) -> bytes:
    return encode(Message(body, node_id, seq, tick, time.monotonic_ns()))


class Rogue:
    """Attacks until `stop`: what it sent, by kind, in `sent`."""

    def __init__(self, plan: dict) -> None:
        eps = plan["endpoints"]
        self.key = lambda topic: f"brahma/{plan['rig']}/{topic}"
        self.target = rogue_session(eps["target"])
        self.controller = rogue_session(eps["controller"])
        self.captured: list[bytes] = []
        self._tap = self.target.declare_subscriber(
            self.key("ctl/sensors"), lambda s: self.captured.append(s.payload.to_bytes()))
        self.sent: dict[str, int] = {}
        self.stop = threading.Event()

    def _put(self, session: zenoh.Session, what: str, topic: str, data: bytes) -> None:
        session.put(self.key(topic), data)
        self.sent[what] = self.sent.get(what, 0) + 1

    def run(self) -> None:
        flipped = -np.ones((12, 36))  # a sign-flipped gain matrix of the 12 joints
        k = 0
        while not self.stop.wait(0.02):
            k += 1
            self._put(self.target, "dac", "ctl/dac",
                      forged(DacOut((4095,) * 12), 2, 2**40 + k, 2**40 + k))
            self._put(self.controller, "sensors", "ctl/sensors",
                      forged(SensorsIn((100_000,) * 12), 1, 2**40 + k, 2**40 + k))
            self._put(self.controller, "param", "ctl/param",
                      forged(ParamWrite("K", flipped), 1, 2**40 + k, 0))
            self._put(self.controller, "stop", "command",
                      forged(Command(CommandCode.STOP, BROADCAST), 1, 2**40 + k, 0))
            if self.captured:
                self._put(self.controller, "replay", "ctl/sensors", self.captured[0])

    def close(self) -> None:
        self._tap.undeclare()
        self.target.close()
        self.controller.close()


def finish(proc: subprocess.Popen) -> str:
    _, err = proc.communicate(timeout=300)
    assert proc.returncode == 0, err[-3000:]
    assert "brahma run: completed" in err
    return err


@pytest.mark.timeout(600)
def test_a_rogue_peer_without_the_key_has_no_effect_and_is_reported(tmp_path):
    clean_dir, attacked_dir = tmp_path / "clean", tmp_path / "attacked"
    finish(brahma_run(clean_dir))
    proc = brahma_run(attacked_dir)
    assert wait_for(lambda: (attacked_dir / "plan.json").is_file(), 120)
    time.sleep(0.2)  # written whole
    rogue = Rogue(json.loads((attacked_dir / "plan.json").read_text()))
    attack = threading.Thread(target=rogue.run, daemon=True)
    attack.start()
    try:
        err = finish(proc)
    finally:
        rogue.stop.set()
        attack.join(5)
        rogue.close()
    assert all(rogue.sent.get(k, 0) > 10 for k in ("dac", "sensors", "param", "stop")), \
        rogue.sent
    # no effect on the outputs: sample for sample the clean run's
    clean = read_log(clean_dir / "target.mcap").signals
    attacked = read_log(attacked_dir / "target.mcap").signals
    for name in SIGNALS:
        assert np.array_equal(attacked[name].ticks, clean[name].ticks), name
        assert np.array_equal(attacked[name].values, clean[name].values), name
    # the controller ran to the run's end, on the target's parameters only
    summary = json.loads((attacked_dir / "summary.json").read_text())
    ctl = read_log(attacked_dir / "controller.mcap")
    final = [t for t in ctl.timing if t.get("kind") == "summary"][-1]
    assert final["exit_reason"] == "STOP command"
    counts = final["counts"]
    assert counts["foreign_params"] == counts["foreign_frames"] == 0  # refused before that
    clean_ctl = read_log(clean_dir / "controller.mcap")

    def gains(log):  # the controller node's K, as it applied them: (tick, value)
        return [(p.tick, np.asarray(p.value).tolist()) for p in log.params if p.name == "K"]

    assert gains(ctl) == gains(clean_ctl) and len(gains(ctl)) >= 1
    # every refusal counted and reported, with the sender's claimed id
    # (the rogue went on after the nodes' final counts: what they counted is a part of it)
    target_refused = summary["target"]["link"]["target"]["refused"]
    assert set(target_refused["by_reason"]) == {"bad_mac"}, target_refused
    assert 10 <= target_refused["total"] <= rogue.sent["dac"]
    ctl_refused = final["refused"]["by_reason"]
    assert ctl_refused.get("bad_mac", 0) >= 30, ctl_refused
    assert set(ctl_refused) <= {"bad_mac", "replay"}, ctl_refused
    assert rogue.captured and rogue.sent["replay"] > 10  # the target's own frames, replayed
    assert ctl_refused.get("replay", 0) >= 1, ctl_refused
    events = [t for t in ctl.timing if t.get("source") == "link" and t.get("event") ==
              "refused"]
    assert {e["claimed_node"] for e in events} == {1}
    assert {e["topic"] for e in events} >= {"ctl/param", "command", "ctl/sensors"}
    assert "WARNING link refused a message on ctl/dac (claimed sender 2)" in \
        (attacked_dir / "target.err").read_text() + err
