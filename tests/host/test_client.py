"""The External Mode client against the demo target in its own process: listing, live changes
at tick boundaries, rejections, access control, decimated streams, E-stop, run control and the
eigenvalue-set gain upload."""

import time

import numpy as np
import pytest
from helpers.demo_target import U_MAX, motor_model

from brahma.control.augmented import augment_model, closed_loop
from brahma.control.linear_model import make_linear_model, save_linear_model
from brahma.errors import ConfigError
from brahma.hil.external.protocol import ReplyStatus
from brahma.host.client import ExternalModeClient, RejectedError
from brahma.wire.schema import MessageError, NodeState, Reason


def voltage_law(kp, e):
    """The demo controller's P law, computed the same way (so equality is exact)."""
    return np.clip(kp * e, -U_MAX, U_MAX)


def test_lists_parameters_and_signals(fresh, defaults):
    params = {p.name: p for p in fresh.params()}
    assert set(params) == set(defaults)
    kp = params["kp"]
    assert (kp.kind, kp.shape, kp.range, kp.unit) == ("float", (), (0.0, 20.0), "V/rad")
    assert kp.python_value() == 0.85 and kp.version >= 1
    assert params["K"].shape == (1, 3)
    np.testing.assert_array_equal(params["K"].value, defaults["K"])
    assert params["mode"].choices == ("p", "servo")
    assert [p.name for p in fresh.params(["kp", "mode"])] == ["kp", "mode"]
    rates = {s.name: s.rate_hz for s in fresh.signals()}
    assert rates == {"speed": 1000.0, "torque": 1000.0, "reference": 250.0, "position": 250.0,
                     "error": 250.0, "voltage": 250.0}
    with pytest.raises(RejectedError, match="no parameter named") as e:
        fresh.params(["nope"])
    assert e.value.ack.status == ReplyStatus.UNKNOWN_NAME


def test_a_valid_set_takes_effect_exactly_at_the_acked_tick(fresh, collect_stream):
    v0 = fresh.param("kp").version
    with fresh.stream(["error", "voltage"], sample_hz=250) as s:
        pre = collect_stream(s, lambda got: len(got.get("voltage", ((),))[0]) >= 10)
        ack = fresh.set("kp", 2.0)
        got = collect_stream(s, lambda got: got["voltage"][0][-1] >= ack.tick + 40, prior=pre)
    assert ack.status == ReplyStatus.OK and ack.tick > 0
    assert dict(ack.versions) == {"kp": v0 + 1}
    assert fresh.get("kp") == 2.0 and fresh.param("kp").version == v0 + 1
    (k, e), (k2, u) = got["error"], got["voltage"]
    assert np.array_equal(k, k2)
    new = k >= ack.tick
    assert new.any() and (~new).any()
    np.testing.assert_array_equal(u[~new], voltage_law(0.85, e[~new]))
    np.testing.assert_array_equal(u[new], voltage_law(2.0, e[new]))


def test_set_many_is_all_or_nothing(fresh):
    before = {p.name: p.version for p in fresh.params()}
    ack = fresh.set_many({"kp": 1.5, "ref_amplitude": 3.0})
    assert dict(ack.versions) == {"kp": before["kp"] + 1,
                                  "ref_amplitude": before["ref_amplitude"] + 1}
    with pytest.raises(RejectedError, match=r"ref_amplitude.*outside the range") as e:
        fresh.set_many({"kp": 1.0, "ref_amplitude": 999.0})
    assert e.value.ack.status == ReplyStatus.BAD_VALUE
    assert fresh.get("kp") == 1.5 and fresh.get("ref_amplitude") == 3.0
    assert fresh.param("kp").version == before["kp"] + 1


def test_invalid_values_are_rejected_with_the_reason_and_the_loop_goes_on(fresh):
    before = fresh.status()
    versions = {p.name: p.version for p in fresh.params()}
    cases = [("kp", [1.0, 2.0], ReplyStatus.BAD_VALUE, "got shape (2,)"),
             ("kp", "fast", ReplyStatus.BAD_VALUE, "got str"),
             ("kp", 25.0, ReplyStatus.BAD_VALUE, "outside the range [0.0, 20.0]"),
             ("kp", True, ReplyStatus.BAD_VALUE, "got dtype bool"),
             ("mode", "pid", ReplyStatus.BAD_VALUE, "'pid' is not a valid choice"),
             ("K", [[1.0, 2.0]], ReplyStatus.BAD_VALUE, "got shape (1, 2)"),
             ("K", [[1.0, 2.0, 1e6]], ReplyStatus.BAD_VALUE, "outside the range"),
             ("gain", 1.0, ReplyStatus.UNKNOWN_NAME, "no parameter named ['gain']")]
    for name, value, status, words in cases:
        with pytest.raises(RejectedError) as e:
            fresh.set(name, value)
        assert e.value.ack.status == status and words in e.value.ack.text, (name, value)
    with pytest.raises(MessageError) as e:  # NaN never leaves the host
        fresh.set("kp", float("nan"))
    assert e.value.reason == Reason.NON_FINITE
    after = fresh.status()
    assert after.state == NodeState.RUNNING and after.tick > before.tick
    assert after.counter("writes_rejected") - before.counter("writes_rejected") == len(cases)
    assert {p.name: p.version for p in fresh.params()} == versions


def test_writes_and_commands_need_the_token(fresh, target, collect_stream):
    before = fresh.status().counter("auth_rejected")
    attempts = 0
    for token in (None, "", "wrong-token", target.token + "x"):
        with ExternalModeClient.connect(target.endpoint, token=token or "") as c:
            assert c.get("kp") == 0.85  # reads are open
            for call in (lambda c=c: c.set("kp", 3.0), c.estop, c.stop, c.start, c.reset,
                         lambda c=c: c.set_many({"kp": 1.0})):
                with pytest.raises(RejectedError) as e:
                    call()
                assert e.value.ack.status == ReplyStatus.UNAUTHORIZED
                attempts += 1
    assert fresh.status().counter("auth_rejected") - before == attempts
    assert fresh.get("kp") == 0.85
    status = fresh.status()
    assert status.state == NodeState.RUNNING
    with fresh.stream(["voltage"], sample_hz=250) as s:  # the refused E-stops did nothing
        got = collect_stream(s, lambda got: len(got["voltage"][0]) >= 20)
    assert np.count_nonzero(got["voltage"][1]) >= 15


def test_the_stream_is_decimated_to_the_requested_rate(fresh, collect_stream):
    with fresh.stream(["speed", "voltage"], sample_hz=50) as s:  # one sample per 20 ticks
        got = collect_stream(s, lambda got: len(got) == 2 and all(
            k[-1] - k[0] >= 1000 for k, _ in got.values()))
        shared = s.get(5.0)
    assert shared is not None and {b.name for b in shared.blocks} <= {"speed", "voltage"}
    for name, (k, _) in got.items():
        buckets = k // 20
        assert np.all(np.diff(buckets) >= 1), name  # at most one sample per 20 ticks
        span = buckets[-1] - buckets[0] + 1
        assert len(k) <= span and len(k) >= 0.5 * span, (name, len(k), span)
    k_speed = got["speed"][0]  # the plant runs every tick: samples on the bucket starts
    assert np.mean(k_speed % 20 == 0) > 0.5


def test_estop_zeroes_the_voltage_from_the_next_controller_step(fresh, collect_stream):
    with fresh.stream(["voltage"], sample_hz=250) as s:
        pre = collect_stream(s, lambda got: np.count_nonzero(got["voltage"][1]) >= 10)
        ack = fresh.estop()
        got = collect_stream(s, lambda got: got["voltage"][0][-1] >= ack.tick + 40, prior=pre)
    k, u = got["voltage"]
    after = k > ack.tick
    assert np.count_nonzero(u[~after][-10:]) >= 5  # it was driving before
    assert after.sum() >= 5 and np.all(u[after] == 0.0)
    i = int(np.argmax(after))
    first, prev = int(k[i]), int(k[i - 1])
    # the first controller step after the acked tick already outputs 0; it is due within one
    # controller period (4 ticks) unless the loop skipped activations (a gap in the stream)
    assert first - ack.tick <= 4 or first - prev > 4, (ack.tick, prev, first)
    assert fresh.status().state == NodeState.ESTOP
    fresh.stop()
    with pytest.raises(RejectedError, match="E-stop is latched") as e:
        fresh.start()
    assert e.value.ack.status == ReplyStatus.REFUSED
    fresh.reset()
    assert fresh.status().state == NodeState.STOPPED
    fresh.start()
    assert fresh.status().state == NodeState.RUNNING


def test_run_control_and_writes_while_stopped(fresh):
    stop = fresh.stop()
    s1 = fresh.status()
    assert s1.state == NodeState.STOPPED and s1.tick == stop.tick
    v = fresh.param("kp").version
    queued = fresh.set("kp", 1.25)
    assert queued.status == ReplyStatus.QUEUED and queued.tick == -1
    assert fresh.get("kp") == 0.85 and fresh.status().tick == stop.tick  # not ticking
    assert fresh.start().tick == 0
    deadline = time.monotonic() + 10.0
    while fresh.status().tick < 1:  # the boundary of tick 0 applies the queued change
        assert time.monotonic() < deadline
        time.sleep(0.005)
    assert fresh.get("kp") == 1.25 and fresh.param("kp").version == v + 1
    assert fresh.status().state == NodeState.RUNNING
    with pytest.raises(RejectedError, match="already running"):
        fresh.start()


def test_upload_gains_for_an_eigenvalue_set(fresh, tmp_path):
    model = motor_model()
    path = tmp_path / "motor.npz"
    save_linear_model(path, model)
    v = fresh.param("K").version
    up = fresh.upload_gains_for_eigs(path, "-10,-12,-15")
    assert up.ack.status == ReplyStatus.OK and dict(up.ack.versions) == {"K": v + 1}
    K = fresh.get("K")
    np.testing.assert_array_equal(K, up.design.K)
    eigs = np.sort(np.linalg.eigvals(closed_loop(augment_model(model), K)).real)
    np.testing.assert_allclose(eigs, [-15, -12, -10], rtol=1e-9)
    fresh.set("mode", "servo")  # the servo runs with the new K and stays bounded
    assert fresh.status().state == NodeState.RUNNING
    two = make_linear_model(np.eye(2) * -1.0, np.eye(2))  # 2 inputs: K would be 2 x 4
    save_linear_model(tmp_path / "two.npz", two)
    with pytest.raises(ConfigError, match=r"shape \(2, 4\).*shape \(1, 3\)"):
        fresh.upload_gains_for_eigs(tmp_path / "two.npz", "-1,-2,-3,-4")
    np.testing.assert_array_equal(fresh.get("K"), up.design.K)
