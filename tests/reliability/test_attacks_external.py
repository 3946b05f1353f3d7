"""External Mode and the dashboard attacked by a local process without the token (issue 14),
against the real `brahma target --ext` (and a real `brahma dashboard` on it): a wrong-token
flood, half-open TCP connections, stream-slot exhaustion, a malformed token, a DNS-rebound page
and deeply nested JSON. Each shows no effect beyond what is allowed (host control answers, the
E-stop is acknowledged, the new client connects, the refusals say why and echo nothing) and
records its figures; the timings are recorded, never asserted (a loaded machine stretches them).
"""

import json
import os
import socket
import sys
import time

import pytest
import websockets.sync.client as ws_client
from reliability_rig import EXT_TOKEN

from brahma.hil.external.protocol import ExtOp, ReplyStatus, SetParams, decode_body, encode_body
from brahma.hil.external.server import LOG_LINES_PER_WINDOW, REQUEST_TOPIC, reply_topic
from brahma.hil.spawn import ReadyProcess
from brahma.host.client import ExternalModeClient, RejectedError
from brahma.wire.link import Link, free_local_port
from brahma.wire.schema import CommandCode, External, Message, NodeState, encode

DEADLINE_S = 20.0
FLOOD = 3000  # as in issue 14


def port_of(endpoint):
    return int(endpoint.rsplit(":", 1)[1])


def wait_counter(client, name, at_least, timeout_s=DEADLINE_S):
    deadline = time.monotonic() + timeout_s
    while (r := client.status()).counter(name) < at_least:
        assert time.monotonic() < deadline, f"counter {name} below {at_least}: {r.counters}"
        time.sleep(0.05)
    return r


def back_to_running(client):
    client.reset()
    client.start()
    assert client.status().state == NodeState.RUNNING


def test_a_wrong_token_flood_leaves_host_control_and_the_estop(ext_target, ext_client, record):
    before = ext_client.status()
    flood = Link.open(30999, connect=[ext_target.endpoint])
    try:
        assert flood.wait_for_subscribers(REQUEST_TOPIC, DEADLINE_S)
        body = encode_body(SetParams.of({"reference.omega": 1.0}, "wrong-token"))
        t0 = time.monotonic()
        for i in range(FLOOD):  # 50 claimed sender ids, as fast as the link takes them
            flood.publish_raw(REQUEST_TOPIC, encode(Message(
                body, 31000 + i % 50, i // 50, -1, time.monotonic_ns())))
        sent_s = time.monotonic() - t0
        t1 = time.monotonic()
        status = ext_client.status()  # host control, right behind the flood
        status_s = time.monotonic() - t1
        t2 = time.monotonic()
        ack = ext_client.estop()
        estop_s = time.monotonic() - t2
        set_ack = ext_client.set("reference.omega", 5.0)
    finally:
        flood.close()
    assert status.state == NodeState.RUNNING
    assert ack.status == ReplyStatus.OK and ack.tick >= status.tick
    assert ext_client.status().state == NodeState.ESTOP
    assert set_ack.status == ReplyStatus.OK
    after = wait_counter(ext_client, "auth_rejected", before.counter("auth_rejected") + FLOOD)
    throttled = after.counter("throttled") - before.counter("throttled")
    assert throttled > 0  # answers beyond the budget were not sent
    back_to_running(ext_client)
    lines = [ln for ln in ext_target.stderr().splitlines() if "from node 31" in ln]
    assert len(lines) <= 2 * LOG_LINES_PER_WINDOW  # the log holds a flood at bay
    record("access", f"External Mode: {FLOOD} wrong-token writes in {sent_s:.2f} s from 50 "
           "claimed ids", expected="host control answers; E-stop acknowledged; refusals "
           "counted, answered and logged within the budget",
           detection=f"{FLOOD} counted as auth_rejected, {throttled} answers withheld "
           f"(budget), {len(lines)} log lines", data_lost="none",
           state=f"status answered in {status_s * 1e3:.0f} ms, E-stop acked in "
           f"{estop_s * 1e3:.0f} ms, a write in the same flood applied (before: one log "
           "line per refusal, the queue full, 'server busy'; E-stop 0.16-0.22 s here, "
           "1.4-1.8 s in issue 14)", status_s=status_s, estop_s=estop_s)


def test_half_open_connections_do_not_lock_out_a_new_client(ext_target, record):
    n = 200
    socks = [socket.create_connection(("127.0.0.1", port_of(ext_target.endpoint)))
             for _ in range(n)]
    try:
        t0 = time.monotonic()
        with ExternalModeClient.connect(ext_target.endpoint, token=EXT_TOKEN,
                                        timeout_s=DEADLINE_S) as c:
            connect_s = time.monotonic() - t0
            assert c.status().state == NodeState.RUNNING
        closed, t1 = 0, time.monotonic()
        for s in socks:  # the listener drops every unfinished handshake
            s.settimeout(max(0.1, DEADLINE_S - (time.monotonic() - t1)))
            try:
                closed += s.recv(1) == b""
            except ConnectionResetError:
                closed += 1
            except TimeoutError:
                pass
        dropped_s = time.monotonic() - t0
    finally:
        for s in socks:
            s.close()
    assert closed == n
    record("access", f"External Mode: {n} half-open TCP connections", expected="a new "
           "client connects; the half-open ones are dropped", detection=f"{closed} of {n} "
           f"closed by the target within {dropped_s:.1f} s", data_lost="none",
           state=f"new client connected in {connect_s:.2f} s (before: locked out 10.5 s, "
           "Zenoh's 10 s accept timeout)", n=n, connect_s=connect_s,
           dropped_s=dropped_s)


def test_unauthenticated_streams_cannot_take_every_slot(ext_target, monkeypatch, record):
    monkeypatch.delenv("BRAHMA_TOKEN", raising=False)
    anon = [ExternalModeClient.connect(ext_target.endpoint, token="", timeout_s=DEADLINE_S)
            for _ in range(8)]
    try:
        granted, refused = 0, []
        for c in anon:
            try:
                c.stream(["dac_code"], sample_hz=10)
                granted += 1
            except RejectedError as e:
                refused.append(e.ack)
        with ExternalModeClient.connect(ext_target.endpoint, token=EXT_TOKEN,
                                        timeout_s=DEADLINE_S) as admin:
            with admin.stream(["dac_code"], sample_hz=50) as s:
                assert s.get(DEADLINE_S) is not None
    finally:
        for c in anon:
            c.close()
    assert 0 < granted < 8 and len(refused) == 8 - granted
    assert all(a.status == ReplyStatus.REFUSED and "token holders" in a.text for a in refused)
    record("access", "External Mode: 8 stream requests without the token",
           expected="a token holder still gets a stream", detection=f"{granted} granted, "
           f"{len(refused)} refused (slots held for token holders)", data_lost="none",
           state="the admin's stream delivered (before: 8 of 8 granted, the admin refused)",
           n=8)


def test_a_malformed_token_is_not_echoed(ext_target, ext_client, record):
    secret = "EVIL-TOKEN-7f3a"
    link = Link.open(30998, connect=[ext_target.endpoint])
    replies = link.subscribe(reply_topic(30998), External)
    texts = []
    try:
        assert link.wait_for_subscribers(REQUEST_TOPIC, DEADLINE_S)
        for op, raw in ((ExtOp.COMMAND, secret.encode() + b"\x01"),
                        (ExtOp.COMMAND, secret.encode() + b"\xff\xfe"),
                        (ExtOp.GET_STATUS, secret.encode() + b"\x01")):  # a read's token
            head = bytes([CommandCode.STOP]) if op == ExtOp.COMMAND else b""
            link.publish(REQUEST_TOPIC, External(op, head + bytes([len(raw)]) + raw), tick=-1)
            m = replies.wait(DEADLINE_S)
            assert m is not None, "no answer"
            texts.append(decode_body(m.body).text)
    finally:
        link.close()
    assert all("token" in t and "EVIL" not in t for t in texts), texts
    assert ext_client.status().state == NodeState.RUNNING
    assert "EVIL" not in ext_target.stderr()
    record("access", "External Mode: a malformed token (control character, bad UTF-8)",
           expected="refused with a reason; the token's text in no reply and no log",
           detection="; ".join(dict.fromkeys(texts)), data_lost="none", state="RUNNING "
           "(before: the token echoed into the reply and target.err)", n=len(texts))


@pytest.fixture(scope="module")
def dash(ext_target):
    """`brahma dashboard` on the module's target, its token in its environment."""
    port = free_local_port()
    with ReadyProcess([sys.executable, "-m", "brahma.host.cli", "dashboard", "--connect",
                       ext_target.endpoint, "--port", str(port)],
                      env=dict(os.environ, BRAHMA_TOKEN=EXT_TOKEN)) as proc:
        yield port, proc


def http_status(port, path, host, extra=""):
    """The status line's code of a GET with this Host header (raw: any header can be set)."""
    with socket.create_connection(("127.0.0.1", port), timeout=DEADLINE_S) as s:
        s.sendall(f"GET {path} HTTP/1.1\r\nHost: {host}\r\n{extra}Connection: close\r\n\r\n"
                  .encode())
        head = s.recv(4096).decode(errors="replace")
    return int(head.split(" ", 2)[1]), head


def test_a_dns_rebound_page_reads_nothing(dash, record):
    port, _ = dash
    evil = f"evil.example:{port}"
    upgrade = ("Upgrade: websocket\r\nConnection: Upgrade\r\nSec-WebSocket-Version: 13\r\n"
               f"Sec-WebSocket-Key: dGhlIHNhbXBsZSBub25jZQ==\r\nOrigin: http://{evil}\r\n")
    codes = {p: http_status(port, p, evil)[0] for p in ("/", "/api/state")}
    ws_code, _ = http_status(port, "/ws", evil, upgrade)
    ok, _ = http_status(port, "/api/state", f"127.0.0.1:{port}")
    assert codes == {"/": 421, "/api/state": 421} and ws_code in (403, 421) and ok == 200
    record("access", "dashboard: a DNS-rebound page (Host and Origin evil.example)",
           expected="no page, no state, no socket", detection=f"HTTP {codes['/']} for the "
           f"page and the state, {ws_code} for the socket", data_lost="none",
           state="the dashboard serves its own host (before: the socket open, live data read)")


def test_deeply_nested_json_is_refused_with_a_reason(dash, record):
    port, _ = dash
    with ws_client.connect(f"ws://127.0.0.1:{port}/ws", max_size=None) as ws:
        assert json.loads(ws.recv(DEADLINE_S))["type"] == "init"
        ws.send("[" * 100_000 + "]" * 100_000)
        deadline = time.monotonic() + DEADLINE_S
        while (m := json.loads(ws.recv(DEADLINE_S)))["type"] != "reply":
            assert time.monotonic() < deadline
        ws.send(json.dumps({"op": "nope", "id": 1}))  # the socket still serves
        while (m2 := json.loads(ws.recv(DEADLINE_S)))["type"] != "reply":
            pass
    assert not m["ok"] and "nested deeper" in m["text"]
    assert m2["text"] == "unknown op 'nope'"
    record("access", "dashboard: JSON nested 100000 deep", expected="refused with a reason, "
           "the socket goes on", detection=m["text"], data_lost="none",
           state="serving (before: an uncaught RecursionError)")


def test_idle_connections_to_the_dashboard_hold_no_slot(dash, record):
    # uvicorn keeps a connection that never sends a request (no timeout before the first
    # request), but it holds only a file descriptor: the event loop serves the others
    port, _ = dash
    n = 200
    socks = [socket.create_connection(("127.0.0.1", port)) for _ in range(n)]
    try:
        t0 = time.monotonic()
        code, _ = http_status(port, "/api/state", f"127.0.0.1:{port}")
        served_s = time.monotonic() - t0
    finally:
        for s in socks:
            s.close()
    assert code == 200
    record("access", f"dashboard: {n} idle TCP connections", expected="a new page is served",
           detection=f"HTTP {code} in {served_s * 1e3:.0f} ms", data_lost="none",
           state="serving (idle connections hold a file descriptor each, no slot)", n=n)


def test_the_token_is_in_no_command_line_and_no_world_readable_file_of_a_run(tmp_path,
                                                                              record):
    """A real `brahma run` (sil rig, with its dashboard): while it runs, no process's command
    line holds the token; after it, every file of the run directory that holds it is 0600, and
    summary.json and report.html hold none."""
    import stat
    import subprocess

    token = "run-secret-Qx7-token"
    run_dir = tmp_path / "run"
    proc = subprocess.Popen([sys.executable, "-m", "brahma.host.cli", "run", "--rig", "sil",
                             "--duration", "4", "--no-rt", "--out", str(run_dir),
                             "--token", token],
                            stdout=subprocess.DEVNULL, stderr=subprocess.PIPE, text=True)
    seen, looked = [], set()
    try:
        while proc.poll() is None:  # every process of the machine, as a local user sees them
            for pid in os.listdir("/proc"):
                if not pid.isdigit() or int(pid) == proc.pid:
                    continue  # the test's own `brahma run --token` is this test's choice
                try:
                    cmd = open(f"/proc/{pid}/cmdline", "rb").read()
                except OSError:
                    continue
                looked.update(role for role in (b"brahma.hil.nodes.target",
                                                b"brahma.host.node_command") if role in cmd)
                if token.encode() in cmd:
                    seen.append(cmd.replace(b"\0", b" ").decode(errors="replace"))
            time.sleep(0.1)
        err = proc.stderr.read()
    finally:
        if proc.poll() is None:
            proc.kill()
        proc.wait()
    assert len(looked) == 2, f"did not see the target and the dashboard: {err[-2000:]}"
    assert seen == []
    holders = {p.name: stat.S_IMODE(p.stat().st_mode) for p in run_dir.iterdir()
               if p.is_file() and token.encode() in p.read_bytes()}
    assert holders and all(mode == 0o600 for mode in holders.values()), holders
    for name in ("summary.json", "report.html", "plan.json"):
        assert not (run_dir / name).exists() or name not in holders, name
    assert (run_dir / "summary.json").is_file()
    record("access", "the token of a `brahma run` (sil rig with its dashboard)",
           expected="on no command line; only in files of mode 0600; not in summary.json, "
           "report.html or plan.json", detection="the target's and the dashboard's "
           f"command lines without it; files holding it: {sorted(holders)} (0600)",
           data_lost="none", state="the dashboard gets it in its environment")
