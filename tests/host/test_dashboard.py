"""The dashboard server (in process, through Starlette's test client) on the demo target
process: the page and its assets, the WebSocket's init/data/params/reply messages, and the token
check on every change."""

import re
import time
import warnings

import numpy as np
import pytest

with warnings.catch_warnings():  # starlette's notice about httpx, the test client's transport
    warnings.simplefilter("ignore")
    from starlette.testclient import TestClient
    from starlette.websockets import WebSocketDisconnect

from helpers.demo_target import motor_model

from brahma.control.linear_model import save_linear_model
from brahma.errors import ConfigError
from brahma.host.client import ExternalModeClient
from brahma.host.dashboard import (
    LOOPBACK_NAMES,
    MAX_DEPTH,
    MAX_MESSAGE_BYTES,
    DashboardHub,
    PageMessageError,
    Scope,
    check_host,
    create_app,
    host_name,
    parse_message,
)

HOSTS = (*LOOPBACK_NAMES, "testserver")  # the test client's base URL is http://testserver


@pytest.fixture
def dashboard(fresh, target, tmp_path):
    save_linear_model(tmp_path / "motor.npz", motor_model())
    client = ExternalModeClient.connect(target.endpoint, token=target.token)
    hub = DashboardHub(client, token=target.token, model=tmp_path / "motor.npz",
                       update_hz=20, sample_hz=50)
    with TestClient(create_app(hub, HOSTS)) as http:
        yield http, hub
    client.close()


def receive_until(ws, kind, timeout_s=10.0, where=lambda m: True):
    deadline = time.monotonic() + timeout_s
    while time.monotonic() < deadline:
        m = ws.receive_json()
        if m["type"] == kind and where(m):
            return m
    raise AssertionError(f"no {kind!r} message in {timeout_s} s")


def test_the_page_and_its_assets_are_served(dashboard):
    http, _ = dashboard
    page = http.get("/")
    assert page.status_code == 200 and "<canvas" not in page.text and 'id="points"' in page.text
    for asset, words in (("/static/dashboard.js", "getContext"),
                         ("/static/dashboard.css", "#estop")):
        r = http.get(asset)
        assert r.status_code == 200 and words in r.text
    for asset in ("/", "/static/dashboard.js", "/static/dashboard.css"):  # nothing from outside
        assert not re.search(r"(https?:)?//[\w.-]+\.[a-z]{2,}", http.get(asset).text), asset


def test_the_socket_streams_samples_and_reports(dashboard):
    http, _ = dashboard
    with http.websocket_connect("/ws") as ws:
        init = ws.receive_json()
        assert init["type"] == "init" and init["writable"] is True
        assert [s["title"] for s in init["scopes"]][:2] == ["reference and response", "error"]
        params = {p["name"]: p for p in init["params"]}
        assert params["kp"]["value"] == 0.85 and params["kp"]["range"] == [0.0, 20.0]
        K = params["K"]
        assert K["shape"] == [1, 3] and K["norm"] == pytest.approx(np.linalg.norm(K["value"]))
        assert init["eigs"] == {"enabled": True, "param": "K", "model": "motor.npz"}
        seen, report = set(), None
        deadline = time.monotonic() + 10.0
        while (len(seen) < 5 or report is None) and time.monotonic() < deadline:
            m = receive_until(ws, "data")
            seen |= set(m["samples"])
            report = report or m["report"]
            for s in m["samples"].values():
                assert len(s["k"]) == len(s["t"]) == len(s["v"])
                assert np.all(np.diff(np.array(s["k"]) // 20) >= 1)  # 50 Hz: 1 per 20 ticks
        assert seen == {"reference", "position", "error", "voltage", "torque"}
        assert report["state"] == "running" and {t["name"] for t in report["tasks"]} == {
            "plant", "controller"}
        ws.send_json({"op": "select", "signals": ["speed"]})
        receive_until(ws, "data", where=lambda m: "speed" in m["samples"])
        assert "speed" in http.get("/api/state").json()["streamed"]


def test_changes_need_the_token_on_every_message(dashboard, fresh, target):
    http, _ = dashboard
    with http.websocket_connect("/ws") as ws:
        ws.receive_json()
        for token in (None, "", "nope"):
            ws.send_json({"op": "set", "id": 1, "name": "kp", "value": 3.0, "token": token})
            r = receive_until(ws, "reply")
            assert r["ok"] is False and "token" in r["text"]
            ws.send_json({"op": "command", "id": 2, "command": "estop", "token": token})
            assert receive_until(ws, "reply")["ok"] is False
        assert fresh.get("kp") == 0.85 and fresh.status().state.name == "RUNNING"
        ws.send_json({"op": "set", "id": 3, "name": "kp", "value": 3.0, "token": target.token})
        r = receive_until(ws, "reply")
        assert r["ok"] and r["id"] == 3 and r["tick"] > 0 and "kp" in r["versions"]
        p = receive_until(ws, "params")
        assert {q["name"]: q["value"] for q in p["params"]}["kp"] == 3.0
        ws.send_json({"op": "set", "id": 4, "name": "kp", "value": 300, "token": target.token})
        r = receive_until(ws, "reply")
        assert not r["ok"] and "outside the range" in r["text"]
        ws.send_json({"op": "eigs", "id": 5, "eigs": "-9,-10,-11", "token": target.token})
        r = receive_until(ws, "reply")
        assert r["ok"] and "cond(V)" in r["text"] and "K" in r["versions"]
        ws.send_json({"op": "eigs", "id": 6, "eigs": "-9,-10", "token": target.token})
        assert not receive_until(ws, "reply")["ok"]
        ws.send_text("not json")
        assert receive_until(ws, "reply")["text"].startswith("not JSON")
    assert fresh.get("kp") == 3.0


def test_a_dashboard_without_a_token_is_read_only(fresh, target):
    client = ExternalModeClient.connect(target.endpoint, token=target.token)
    try:
        hub = DashboardHub(client, token=None)
        with TestClient(create_app(hub, HOSTS)) as http, http.websocket_connect("/ws") as ws:
            assert ws.receive_json()["writable"] is False
            ws.send_json({"op": "command", "id": 1, "command": "stop", "token": target.token})
            r = receive_until(ws, "reply")
            assert not r["ok"] and "read-only" in r["text"]
        assert fresh.status().state.name == "RUNNING"
    finally:
        client.close()


def test_a_page_from_another_origin_cannot_open_the_socket(dashboard):
    http, _ = dashboard
    with pytest.raises(WebSocketDisconnect) as e, http.websocket_connect(
            "/ws", headers={"origin": "http://evil.example"}) as ws:
        ws.receive_json()
    assert e.value.code == 1008
    with http.websocket_connect("/ws", headers={"origin": "http://testserver"}) as ws:
        assert ws.receive_json()["type"] == "init"


def test_scope_option_syntax():
    assert Scope.parse("Joints:q3,q4:rad") == Scope("Joints", ("q3", "q4"), "rad")
    assert Scope.parse("Volts:u") == Scope("Volts", ("u",), "")
    for bad in ("nosignals", ":u", "a:b:c:d"):
        with pytest.raises(ConfigError, match="TITLE:SIGNAL"):
            Scope.parse(bad)


def test_a_rebound_host_name_gets_neither_the_page_nor_the_socket(dashboard):
    # DNS rebinding: the attacker's name resolves to 127.0.0.1, so the browser sends its Host
    # and a matching Origin; only the dashboard's own names are served
    http, _ = dashboard
    evil = {"host": "evil.example:8050"}
    for path in ("/", "/api/state", "/static/dashboard.js"):
        r = http.get(path, headers=evil)
        assert r.status_code == 421 and "Host header" in r.text, path
    with pytest.raises(WebSocketDisconnect) as e, http.websocket_connect(
            "/ws", headers={**evil, "origin": "http://evil.example:8050"}) as ws:
        ws.receive_json()
    assert e.value.code == 1008
    assert http.get("/api/state", headers={"host": "127.0.0.1:8050"}).status_code == 200


@pytest.mark.parametrize(("host", "origin", "ok"), [
    ("127.0.0.1:8050", None, True), ("localhost:8050", "http://localhost:8050", True),
    ("[::1]:8050", "http://[::1]:8050", True), ("LOCALHOST:1", None, True),
    ("evil.example:8050", "http://evil.example:8050", False), (None, None, False),
    ("127.0.0.1.evil.example", None, False), ("127.0.0.1:8050", "http://evil.example", False),
    ("127.0.0.1:8050", "http://127.0.0.1:9999", False)])
def test_check_host(host, origin, ok):
    assert (check_host(host, origin, set(LOOPBACK_NAMES), websocket=True) == "") is ok
    assert host_name("[::1]:80") == "::1" and host_name("Example.ORG") == "example.org"


def test_nested_or_oversized_page_messages_are_refused_with_a_reason(dashboard):
    http, _ = dashboard
    deep = "[" * 100_000 + "]" * 100_000  # json.loads: RecursionError (issue 14)
    big = '{"op": "select", "signals": ["' + "x" * MAX_MESSAGE_BYTES + '"]}'
    with http.websocket_connect("/ws") as ws:
        ws.receive_json()
        for text, why in ((deep, "nested deeper"), (big, "bytes refused"),
                          ('{"a": ' * (MAX_DEPTH + 1) + "1" + "}" * (MAX_DEPTH + 1),
                           "nested deeper"), ("[1, 2]", "JSON object")):
            ws.send_text(text)
            assert why in receive_until(ws, "reply")["text"]
        ws.send_json({"op": "nope", "id": 5})  # the socket still serves
        assert receive_until(ws, "reply")["text"] == "unknown op 'nope'"


def test_parse_message_counts_brackets_outside_strings_only():
    assert parse_message('{"v": "[[[[[[[[[[[[[[[[[[[[[[[[["}') == {"v": "[" * 25}
    assert parse_message(r'{"v": "a\\"}')["v"] == "a\\"  # an escaped backslash ends it
    assert parse_message('{"K": [[1, 2], [3, 4]]}')["K"] == [[1, 2], [3, 4]]
    with pytest.raises(PageMessageError, match="nested"):
        parse_message(r'{"v": "\"[", "w": ' + "[" * 20 + "]" * 20 + "}")  # escaped quote


class _StandInClient:
    token = ""

    def signals(self):
        return []

    def params(self):
        return []


class _Page:
    def __init__(self, stuck):
        self.stuck, self.got, self.closed = stuck, [], False

    async def send_text(self, text):
        if self.stuck:  # a page that does not read: its socket's buffers are full
            import asyncio

            await asyncio.Event().wait()
        self.got.append(text)

    async def close(self, code=1000):
        self.closed = True


def test_a_page_that_does_not_read_is_dropped_and_the_others_still_get_frames(monkeypatch):
    import asyncio

    import brahma.host.dashboard as dash

    monkeypatch.setattr(dash, "SEND_TIMEOUT_S", 0.2)
    hub = DashboardHub(_StandInClient(), token=None)
    good, stuck = _Page(False), _Page(True)
    hub._sockets = {1: good, 2: stuck}
    asyncio.run(hub.broadcast({"type": "data"}))
    asyncio.run(hub.broadcast({"type": "data"}))
    assert len(good.got) == 2 and stuck.got == [] and stuck.closed
    assert list(hub._sockets) == [1]
