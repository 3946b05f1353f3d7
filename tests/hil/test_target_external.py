"""External Mode on the real target: `brahma target --ext` as a subprocess, driven by the
`ExternalModeClient`: listing, the token, a reference change and a gain upload taking effect
at their acked ticks (seen in the streamed signals), E-stop (every output after the acked tick
plus one controller period exactly 0 V / code 2048) with reset and start, and stop with the
run log holding the changes and the E-stop record. Plus the run control in process (AFAP)."""

from __future__ import annotations

import sys
import time

import numpy as np
import pytest
from helpers.target_process import TargetProcess

from brahma.errors import ConfigError
from brahma.hil.external.protocol import ReplyStatus
from brahma.hil.external.server import RunControlError
from brahma.hil.external.target_control import HOLD_TAP, TargetControl
from brahma.hil.scenario import EQ_4_17_STEPS, REFERENCE_KINDS, Scenario
from brahma.hil.spawn import ReadyProcess
from brahma.hil.target import CONTROLLER_TAPS, PLANT_TAPS, Target, TargetOptions
from brahma.hil.target_params import param_specs
from brahma.host.cli import main
from brahma.host.client import ExternalModeClient, RejectedError
from brahma.logs import read_log
from brahma.rt import RtSettings
from brahma.wire.link import free_local_port
from brahma.wire.schema import NodeState

TOKEN = "target-ext-test-token"
ZERO_CODE = 2048  # IP220 12-bit offset binary at 0 V
TS = 0.004  # the controller period (s): every 4th tick of 1 kHz
U_MAX = 10.0


@pytest.fixture(scope="module")
def run(tmp_path_factory):
    log = tmp_path_factory.mktemp("ext") / "run.mcap"
    with TargetProcess(TOKEN, "--no-rt", "--duration", "40", "--log", str(log),
                       "--status-every", "0") as proc:
        yield proc, log


@pytest.fixture(scope="module")
def client(run):
    c = ExternalModeClient.connect(run[0].endpoint, token=TOKEN, timeout_s=10.0)
    deadline = time.monotonic() + 20.0
    while c.status().tick < 700:  # past the step of Eq. 4.17 at t0 = 0.5 s
        assert time.monotonic() < deadline, "the target does not tick"
        time.sleep(0.05)
    yield c
    c.close()


@pytest.fixture(scope="module")
def model(tmp_path_factory):
    path = tmp_path_factory.mktemp("model") / "fingers.npz"
    assert main(["linearize", "--fingers", "III,IV,V", "--out", str(path)]) == 0
    return path


class Recorder:
    """Samples of a stream per signal, gathered until each has reached a tick."""

    def __init__(self, stream) -> None:
        self.stream = stream
        self.parts = {n: [] for n in stream.names}
        self.lost = 0

    def last(self, name: str) -> int:
        return int(self.parts[name][-1][0][-1]) if self.parts[name] else -1

    def until(self, tick: int, timeout_s: float = 20.0) -> Recorder:
        deadline = time.monotonic() + timeout_s
        while min(self.last(n) for n in self.parts) < tick:
            left = deadline - time.monotonic()
            assert left > 0, f"the stream did not reach tick {tick}: {self.stream.names}"
            frame = self.stream.get(left)
            assert frame is not None, "the stream ended"
            for b in frame.blocks:
                self.parts[b.name].append((b.ticks, b.values))
                self.lost += b.lost
        return self

    def __getitem__(self, name: str) -> tuple[np.ndarray, np.ndarray]:
        ticks, values = zip(*self.parts[name], strict=True)
        return np.concatenate(ticks), np.concatenate(values)


def test_lists_the_targets_parameters_signals_and_timing(client):
    params = {p.name: p for p in client.params()}
    assert list(params) == list(param_specs(12))
    assert (params["K"].kind, params["K"].shape) == ("float", (12, 36))
    assert params["reference.kind"].choices == REFERENCE_KINDS
    assert params["reference.amplitude"].value.tolist() == list(EQ_4_17_STEPS)
    assert params["output.enable"].python_value() is True
    signals = {s.name: (s.shape, s.rate_hz) for s in client.signals()}
    assert signals == {**{n: ((12,), 1000.0) for n in PLANT_TAPS},
                       **{n: ((12,), 250.0) for n in CONTROLLER_TAPS}, HOLD_TAP: ((), 250.0)}
    st = client.status()
    assert (st.state, st.text) == (NodeState.RUNNING, "outputs live")
    tasks = {t.name: t for t in st.tasks}
    assert {n: t.rate_hz for n, t in tasks.items()} == {"plant": 1000.0, "controller": 250.0}
    assert tasks["plant"].runs > 4 * (tasks["controller"].runs - 2) > 0
    assert 0 < tasks["controller"].exec_mean_s <= tasks["controller"].exec_max_s


def test_writes_and_commands_need_the_token(run, client, monkeypatch):
    monkeypatch.delenv("BRAHMA_TOKEN", raising=False)
    version = client.param("reference.omega").version
    refused = client.status().counters
    for token in ("not-the-token", None):
        with ExternalModeClient.connect(run[0].endpoint, token=token) as other:
            for attempt in (lambda: other.set("reference.omega", 1.0), other.estop):
                with pytest.raises(RejectedError) as e:
                    attempt()
                assert e.value.ack.status == ReplyStatus.UNAUTHORIZED
            assert other.get("reference.omega") == 5.0  # reads are open
    assert client.param("reference.omega").version == version
    st = client.status()
    assert st.state == NodeState.RUNNING
    assert dict(st.counters)["auth_rejected"] == dict(refused)["auth_rejected"] + 4


def test_a_reference_change_takes_effect_at_the_acked_tick(client):
    old = np.array(EQ_4_17_STEPS)
    new = 0.8 * old
    with client.stream(["reference"], sample_hz=250) as s:
        rec = Recorder(s).until(client.status().tick)
        ack = client.set("reference.amplitude", new)
        rec.until(ack.tick + 200)
    assert ack.status == ReplyStatus.OK
    k, ref = rec["reference"]
    before, after = k < ack.tick, k >= ack.tick
    assert before.sum() >= 1 and after.sum() >= 40
    assert np.all(ref[before] == old) and np.all(ref[after] == new)


def increment_residual(K: np.ndarray, k, theta, error, u) -> tuple[np.ndarray, np.ndarray]:
    """For each controller sample k with samples at k - 4 and k + 4 and the command inside
    ±10 V at k and k + 4: u(k+4) - u(k) - K1 (x(k+4) - x(k)) - K2 Ts e(k), which is 0 for the
    gain K in use (Eq. 4.7, u = K1 x + K2 z, forward-Euler z(k+4) = z(k) + Ts e(k); x = [theta;
    omega], omega the backward difference of Appendix C). Returns (ticks k, max |residual|)."""
    m = theta.shape[1]
    K1, K2 = K[:, :2 * m], K[:, 2 * m:]
    i = np.arange(1, len(k) - 1)
    i = i[(k[i] - k[i - 1] == 4) & (k[i + 1] - k[i] == 4)
          & np.all(np.abs(u[i]) < U_MAX, axis=1) & np.all(np.abs(u[i + 1]) < U_MAX, axis=1)]
    omega = np.full_like(theta, np.nan)
    omega[1:] = (theta[1:] - theta[:-1]) / TS
    x = np.hstack([theta, omega])
    r = u[i + 1] - u[i] - (x[i + 1] - x[i]) @ K1.T - (error[i] * TS) @ K2.T
    return k[i], np.max(np.abs(r), axis=1)


def test_an_uploaded_gain_drives_the_servo_from_its_tick(client, model):
    K_old = client.get("K")
    names = ["measured_angle", "error", "command"]
    with client.stream(names, sample_hz=250) as s:
        rec = Recorder(s).until(client.status().tick + 40)
        up = client.upload_gains_for_eigs(model, "set1")  # -20, -30, -40 (nominal -40..-60)
        move = client.set("reference.amplitude", 0.6 * np.array(EQ_4_17_STEPS))
        rec.until(move.tick + 1200)
    assert up.ack.status == ReplyStatus.OK and move.tick >= up.ack.tick
    K_new = client.get("K")
    np.testing.assert_array_equal(K_new, up.design.K)
    assert not np.allclose(K_new, K_old)
    (k, theta), (_, e), (_, u) = (rec[n] for n in names)
    assert rec.lost == 0
    kk, r_new = increment_residual(K_new, k, theta, e, u)
    _, r_old = increment_residual(K_old, k, theta, e, u)
    after = kk >= up.ack.tick + 4  # k - 4 and k both from the new gain's tick on
    assert after.sum() >= 30
    assert np.max(r_new[after]) < 1e-8  # volts: only rounding
    assert np.median(r_old[after]) > 1e-3  # the old gain does not explain the commands
    before = kk + 4 < up.ack.tick
    if before.any():  # the samples streamed before the upload follow the old gain
        assert np.max(r_old[before]) < 1e-8


def test_estop_latches_the_outputs_at_zero_until_reset_and_start(client):
    names = ["voltage", "dac_code", HOLD_TAP]
    with client.stream(names, sample_hz=1000) as s:
        live_until = client.status().tick
        rec = Recorder(s).until(live_until + 20)
        stop = client.estop()
        rec.until(stop.tick + 300)
        st = client.status()
        assert st.state == NodeState.ESTOP and f"latched at tick {stop.tick}" in st.text
        # the loop ticks on with the outputs latched: a write applies at the next boundary
        # (a step reference: its period and duty do not move anything)
        latched_write = client.set("reference.period", 3.0)
        with pytest.raises(RejectedError, match="reset first") as e:
            client.start()
        assert e.value.ack.status == ReplyStatus.REFUSED
        reset = client.reset()
        rec.until(reset.tick + 100)
        assert client.status().state == NodeState.READY
        held_write = client.set("reference.duty", 0.25)
        start = client.start()
        rec.until(start.tick + 400)
    assert client.status().state == NodeState.RUNNING
    assert stop.tick < reset.tick < start.tick
    for write, after in ((latched_write, stop.tick), (held_write, reset.tick)):
        assert write.status == ReplyStatus.OK and after < write.tick <= start.tick
    assert (client.get("reference.period"), client.get("reference.duty")) == (3.0, 0.25)
    (kv, v), (kd, d), (kh, h) = (rec[n] for n in names)
    assert rec.lost == 0
    assert np.any(v[kv <= live_until] != 0.0) and np.all(h[kh <= live_until] == 0)
    held = (kv > stop.tick + 4) & (kv <= start.tick)  # one controller period after the ack
    assert held.sum() >= 380 and np.all(v[held] == 0.0)
    assert np.all(d[(kd > stop.tick) & (kd <= start.tick)] == ZERO_CODE)
    assert np.all(h[(kh > stop.tick) & (kh <= reset.tick)] == 1)
    assert np.all(h[(kh > reset.tick) & (kh <= start.tick)] == 2)
    assert np.all(h[kh > start.tick] == 0)  # live again: the servo drives the DAC
    assert np.any(d[kd > start.tick] != ZERO_CODE) and np.any(v[kv > start.tick + 4] != 0.0)


def test_stop_ends_the_run_and_the_log_has_the_changes_and_the_estop(run, client):
    proc, path = run
    write = client.set("reference.omega", 2.5)
    estop = client.estop()
    while client.status().tick < estop.tick + 40:
        time.sleep(0.01)
    stop = client.stop()
    assert stop.status == ReplyStatus.OK and stop.tick >= estop.tick
    assert proc.proc.wait(20.0) == 0
    assert "brahma target: stopped after" in proc.output()
    log = read_log(path)
    assert log.complete and log.end is not None
    omega = [p for p in log.params if p.name == "reference.omega"]
    assert [(p.version, p.tick, p.value) for p in omega] == [
        (0, 0, 5.0), (dict(write.versions)["reference.omega"], write.tick, 2.5)]
    assert any(p.name == "K" and p.version > 0 for p in log.params)  # the upload, if it ran
    events = [r for r in log.timing if r.get("kind") == "event"]
    estops = [r for r in events if r["event"] == "estop"]
    assert (estops[-1]["tick"], estops[-1]["outputs"]) == (estop.tick, "estop")
    assert events[-1]["event"] == "stop"
    hold = log.signals[HOLD_TAP]
    assert np.all(hold.values[hold.ticks > estop.tick, 0] == 1)
    volts = log.signals["voltage"]
    late = volts.ticks > estop.tick + 4
    assert late.sum() >= 35 and np.all(volts.values[late] == 0.0)
    assert volts.ticks[-1] == stop.tick + 1  # the safe state's sample after the last tick
    assert log.end["samples_dropped"] == 0 and len(volts.ticks) == volts.ticks[-1] + 1
    assert log.metadata["taps"][HOLD_TAP]["unit"] == "state"
    assert [r["status"] for r in log.timing if r.get("kind") == "summary"] == ["stopped"]


def test_run_control_in_process():
    """As fast as possible, one finger: an E-stop before the run holds every step at 0 V;
    start is refused while latched and every command but E-stop after the end."""
    control = TargetControl()
    target = Target(Scenario(fingers="III", t0=0.0),  # the step at once: the servo would move
                    TargetOptions(realtime=False, status_every_s=0), task_wrapper=control.wrap)
    assert control.status().state == NodeState.READY
    assert control.estop() == -1
    with pytest.raises(RunControlError, match="reset first"):
        control.start()
    result = control.run(duration_s=0.2)
    assert result.ok and result.run.ticks == 200
    codes = target.taps["dac_code"].read_since(0)
    assert len(codes) == 51 and codes.ticks[-1] == 200  # 50 steps, then the safe state's
    assert np.all(codes.values == ZERO_CODE)
    assert np.all(target.taps["voltage"].read_since(0).values == 0.0)
    assert np.all(target.taps[HOLD_TAP].read_since(0).values == 1.0)
    st = control.status()
    assert st.state == NodeState.ESTOP and st.tick == 199
    assert {t.name: t.runs for t in st.tasks} == {"controller": 50, "plant": 200}
    for command in (control.start, control.reset):
        with pytest.raises(RunControlError, match="the run has ended"):
            command()
    assert control.stop() == 199
    with pytest.raises(ConfigError, match="serves one Target"):
        Target(Scenario(fingers="III"), TargetOptions(realtime=False), task_wrapper=control.wrap)


def test_a_generated_token_is_printed_and_works(monkeypatch):
    monkeypatch.delenv("BRAHMA_TOKEN", raising=False)
    endpoint = f"tcp/127.0.0.1:{free_local_port()}"
    with ReadyProcess([sys.executable, "-m", "brahma.host.cli", "target", "--ext", endpoint,
                       "--no-rt", "--duration", "4", "--fingers", "III",
                       "--status-every", "0"]) as proc:
        token = proc.ready["token"]
        assert proc.ready["ext"] == endpoint and len(token) >= 20
        with ExternalModeClient.connect(endpoint, token=token) as c:
            assert c.set("reference.omega", 2.0).status == ReplyStatus.OK
        with ExternalModeClient.connect(endpoint, token="") as c, \
                pytest.raises(RejectedError, match="unauthorized"):
            c.set("reference.omega", 3.0)
        assert proc.proc.wait(20.0) == 0
        assert f"generated token {token}" in proc.stderr()


@pytest.mark.parametrize(("args", "message"), [
    (["--token", "x"], "--token and --allow-remote go with --ext"),
    (["--ext", "tcp/192.0.2.1:7450"], "is not on loopback"),
    (["--ext", "udp:7450"], "listen endpoint 'udp:7450': expected 'tcp/<host>:<port>'"),
])
def test_bad_external_mode_options_are_refused(args, message, capsys):
    assert main(["target", "--no-rt", "--duration", "1", "--fingers", "III", *args]) == 2
    assert message in capsys.readouterr().err


def test_after_the_run_the_status_does_not_say_the_outputs_are_live():
    control = TargetControl()
    target = Target(Scenario(fingers="III"), TargetOptions(realtime=False, rt=RtSettings.none(),
                                                         status_every_s=0),
                    task_wrapper=control.wrap)
    assert "outputs live" in control.status().text
    control.run(duration_s=0.05)
    text = control.status().text
    assert "outputs live" not in text and "outputs at 0 V (the run ended)" in text
    assert "run completed after 50 ticks" in text
    assert np.all(target.taps["voltage"].read_since(0).values[-1] == 0.0)  # the safe state


def test_a_guards_0_volt_hold_shows_in_the_status_not_outputs_live():
    holds: set[str] = set()
    control = TargetControl(holds=lambda: holds)
    Target(Scenario(fingers="III"), TargetOptions(realtime=False, rt=RtSettings.none(),
                                                  status_every_s=0), task_wrapper=control.wrap)
    assert control.status().text == "outputs live"
    holds.add("lag")
    text = control.status().text
    assert "outputs live" not in text and text.startswith("outputs at 0 V: real time lost")
    holds.update({"watchdog", "estop"})  # the E-stop has its own state and text
    assert control.status().text == ("outputs at 0 V: real time lost (the target runs behind "
                                     "by more than the max lag), watchdog (no command from "
                                     "the controller node in time)")
    holds.clear()
    assert control.status().text == "outputs live"
