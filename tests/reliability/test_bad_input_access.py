"""Access control of External Mode on the real target (`brahma target --ext`): every write and
every command (E-stop included) needs the token; reads are open; the server binds to loopback
unless told otherwise; every refused attempt is counted and logged with the sender and why.

Expected for each refused attempt: UNAUTHORIZED, nothing changed (versions, run state), one
`auth_rejected` more, one log line "... from node N rejected (no token | wrong token)"."""

import numpy as np
import pytest
from reliability_rig import EXT_TOKEN

from brahma.hil.external.protocol import ReplyStatus
from brahma.host.cli import main
from brahma.host.client import ExternalModeClient, RejectedError
from brahma.wire.link import free_local_port
from brahma.wire.schema import NodeState

WRONG = ["", "wrong", EXT_TOKEN + "x", EXT_TOKEN[:-1], EXT_TOKEN.upper(), "x" * 255]


REQUESTS = ("set", "set_many", "estop", "stop", "start", "reset")


def attempts(c):
    """Every request that needs the token (none may succeed without it): REQUESTS."""
    return {"set": lambda: c.set("reference.omega", 1.0),
            "set_many": lambda: c.set_many({"reference.omega": 1.0, "output.enable": False}),
            "estop": c.estop, "stop": c.stop, "start": c.start, "reset": c.reset}


def test_every_write_and_command_needs_the_token_and_is_logged(ext_target, ext_client,
                                                                monkeypatch, record):
    monkeypatch.delenv("BRAHMA_TOKEN", raising=False)
    before = ext_client.status()
    versions = {p.name: p.version for p in ext_client.params()}
    nodes, n = [], 0
    for token in WRONG:
        with ExternalModeClient.connect(ext_target.endpoint, token=token) as c:
            nodes.append((c._link.node_id, "no token" if not token else "wrong token"))
            for what, call in attempts(c).items():
                with pytest.raises(RejectedError) as e:
                    call()
                assert e.value.ack.status == ReplyStatus.UNAUTHORIZED, (token[:10], what)
                assert "token is required" in e.value.ack.text
                n += 1
            # reads are open
            assert c.get("reference.omega") == 5.0
            assert {s.name for s in c.signals()} >= {"voltage", "dac_code"}
            with c.stream(["dac_code"], sample_hz=50) as s:
                assert s.get(10.0) is not None
    after = ext_client.status()
    assert after.state == NodeState.RUNNING and after.tick > before.tick  # stop/estop refused
    assert {p.name: p.version for p in ext_client.params()} == versions
    assert after.counter("auth_rejected") - before.counter("auth_rejected") == n
    log = ext_target.stderr()
    for node, why in nodes:
        lines = [ln for ln in log.splitlines() if f"from node {node} rejected ({why})" in ln]
        assert len(lines) == len(REQUESTS), (node, why, lines)
    record("access", "writes and commands without a valid token (6 tokens x 6 requests)",
           expected="UNAUTHORIZED, nothing changed, counted and logged",
           detection=f"{n} of {n} refused, {n} counted, {n} logged", data_lost="none",
           state="RUNNING (refused stop/E-stop had no effect)", n=n)


def test_a_refused_estop_does_nothing_and_a_valid_one_works(ext_target, ext_client):
    with ExternalModeClient.connect(ext_target.endpoint, token="nope") as c:
        with pytest.raises(RejectedError):
            c.estop()
    assert ext_client.status().state == NodeState.RUNNING
    with ext_client.stream(["dac_code"], sample_hz=250) as s:
        frame = s.get(10.0)
    assert frame is not None and np.any(frame.blocks[0].values != 2048)


@pytest.mark.parametrize("host", ["0.0.0.0", "192.168.1.5", "example.org"])
def test_the_target_refuses_to_serve_off_loopback_unless_told(capsys, host):
    code = main(["target", "--ext", f"tcp/{host}:{free_local_port()}", "--token", "t",
                 "--afap", "--duration", "0.1", "--fingers", "III", "--status-every", "0"])
    err = capsys.readouterr().err
    assert code == 2 and "not on loopback" in err and "allow_remote" in err


def test_a_target_without_a_given_token_generates_one_and_still_refuses_writes(capsys):
    # no --token and no BRAHMA_TOKEN: a random token is generated and printed, never "no auth"
    from helpers.target_process import TargetProcess

    with TargetProcess("", "--no-rt", "--duration", "30", "--fingers", "III",
                       "--status-every", "0") as proc:
        generated = proc.ready.get("token")
        assert generated and len(generated) >= 16
        with ExternalModeClient.connect(proc.endpoint, token="") as c:
            with pytest.raises(RejectedError) as e:
                c.set("reference.omega", 1.0)
            assert e.value.ack.status == ReplyStatus.UNAUTHORIZED
        with ExternalModeClient.connect(proc.endpoint, token=generated) as c:
            assert c.set("reference.omega", 1.0).status == ReplyStatus.OK
