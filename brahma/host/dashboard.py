"""The browser dashboard: External Mode in a page (spec §0, §6; the thesis's host supervised the
target with live plots and parameter updates, Fig. 5.7-5.10).

A Starlette app served by uvicorn on 127.0.0.1. It talks to the target through one
`ExternalModeClient` and to any number of pages through a WebSocket (`/ws`, JSON):

    server -> page  {"type": "init", scopes, signals, params, writable, eigs}
                    {"type": "data", "seq", "samples": {name: {"k": ticks, "t": s, "v": values}},
                     "report": run state, tick, task timing, counters (or null)}
                    {"type": "params", "params": [...]}         (after any version change)
                    {"type": "reply", "id", "ok", "text", "tick", "versions"}
    page -> server  {"op": "set", "id", "name", "value", "token"}
                    {"op": "command", "id", "command": start|stop|reset|estop, "token"}
                    {"op": "eigs", "id", "eigs": "-8+8j,-20", "token"}
                    {"op": "select", "signals": [...]}         (extra signals to stream)

Only pages served by the dashboard itself may open the socket (the Origin must be its host),
and every request must name the dashboard's host (a loopback name, or the address it was told to
bind): a page of another name that resolves to 127.0.0.1 (DNS rebinding) gets 421 and a refused
socket (`check_host`). A page message larger than `MAX_MESSAGE_BYTES` or nested deeper than
`MAX_DEPTH` is refused with a reply saying so (`parse_message`). Every write and command from a
page must carry the dashboard's token (checked here with
`hmac.compare_digest` on every message); a dashboard started without a token is read-only. The
target checks its own token again. Samples are pushed at `update_hz` (default 20 frames/s).
"""

from __future__ import annotations

import asyncio
import contextlib
import hmac
import itertools
import json
import logging
import threading
from collections.abc import AsyncIterator, Sequence
from pathlib import Path
from typing import Any
from urllib.parse import urlsplit

import numpy as np
import uvicorn
from starlette.applications import Starlette
from starlette.requests import Request
from starlette.responses import FileResponse, JSONResponse
from starlette.routing import Mount, Route, WebSocketRoute
from starlette.staticfiles import StaticFiles
from starlette.types import ASGIApp, Receive, Send
from starlette.types import Scope as AsgiScope
from starlette.websockets import WebSocket, WebSocketDisconnect

from brahma.errors import BrahmaError, ConfigError
from brahma.hil.external.protocol import ParamInfo, RunReport, SignalFrame
from brahma.hil.external.server import check_loopback
from brahma.host.client import ExternalModeClient, SignalStream
from brahma.host.scopes import DEFAULT_SCOPES, Scope

log = logging.getLogger("brahma.host.dashboard")
STATIC = Path(__file__).with_name("static")
FULL_VALUE_MAX = 64  # arrays up to this size are sent whole; larger ones as norm + shape
MAX_MESSAGE_BYTES = 256 * 1024  # a page message (a 12x36 gain as JSON is about 10 kB)
MAX_DEPTH = 8  # nesting of a page message (a matrix value is 3 deep)
LOOPBACK_NAMES = ("127.0.0.1", "localhost", "::1")
SEND_TIMEOUT_S = 5.0  # a page that takes no frame for this long is dropped (not reading)


class PageMessageError(ValueError):
    """A page message the dashboard refuses; the text says why (sent back in the reply)."""


def parse_message(text: str) -> dict[str, Any]:
    """A page message: a JSON object of at most MAX_MESSAGE_BYTES and MAX_DEPTH levels."""
    size = len(text.encode("utf-8", "surrogatepass"))
    if size > MAX_MESSAGE_BYTES:
        raise PageMessageError(f"message of {size} bytes refused: at most {MAX_MESSAGE_BYTES}")
    if _bracket_depth(text) > MAX_DEPTH:
        raise PageMessageError(f"message nested deeper than {MAX_DEPTH} levels refused")
    try:
        msg = json.loads(text)
    except json.JSONDecodeError as e:
        raise PageMessageError(f"not JSON ({e.msg} at character {e.pos})") from None
    if not isinstance(msg, dict):
        raise PageMessageError(f"expected a JSON object, got {type(msg).__name__}")
    return msg


def _bracket_depth(text: str) -> int:
    """The deepest nesting of [ and { outside JSON strings (before parsing, so a deep message
    costs one pass and never the parser's recursion)."""
    depth = deepest = 0
    in_string = escaped = False
    for c in text:
        if in_string:
            if escaped:
                escaped = False
            elif c == "\\":
                escaped = True
            elif c == '"':
                in_string = False
        elif c == '"':
            in_string = True
        elif c in "[{":
            depth += 1
            if depth > deepest:
                deepest = depth
                if deepest > MAX_DEPTH:
                    break
        elif c in "]}":
            depth -= 1
    return deepest


def host_name(header: str) -> str:
    """The host of a Host header or an Origin's netloc, without port or brackets, lowercase."""
    netloc = header.rsplit("@", 1)[-1]
    if netloc.startswith("["):
        return netloc[1:].split("]", 1)[0].lower()
    return netloc.rsplit(":", 1)[0].lower() if netloc.count(":") == 1 else netloc.lower()


class HostCheck:
    """ASGI middleware: a request (HTTP or WebSocket) whose Host header does not name one of
    `allowed` is refused (HTTP 421, socket closed 1008), as is a WebSocket whose Origin is
    present and not the same host and port: a DNS-rebound page has the attacker's name."""

    def __init__(self, app: ASGIApp, allowed: Sequence[str]) -> None:
        self.app, self.allowed = app, {h.lower() for h in allowed}

    async def __call__(self, scope: AsgiScope, receive: Receive, send: Send) -> None:
        if scope["type"] not in ("http", "websocket"):
            await self.app(scope, receive, send)
            return
        headers = {k.decode("latin-1"): v.decode("latin-1") for k, v in scope["headers"]}
        why = check_host(headers.get("host"), headers.get("origin"), self.allowed,
                         scope["type"] == "websocket")
        if not why:
            await self.app(scope, receive, send)
            return
        log.warning("dashboard: %s %s refused: %s", scope["type"], scope.get("path"), why)
        if scope["type"] == "websocket":
            await send({"type": "websocket.close", "code": 1008, "reason": why[:120]})
            return
        body = f"refused: {why}\n".encode()
        await send({"type": "http.response.start", "status": 421,
                    "headers": [(b"content-type", b"text/plain; charset=utf-8"),
                                (b"content-length", str(len(body)).encode())]})
        await send({"type": "http.response.body", "body": body})


def check_host(host: str | None, origin: str | None, allowed: set[str] | Sequence[str],
               websocket: bool) -> str:
    """Why a request with these Host and Origin headers is refused ('' if it is not)."""
    if not host or host_name(host) not in allowed:
        return (f"Host header {host!r} is not this dashboard's (expected one of "
                f"{sorted(allowed)}: DNS rebinding?)")
    if websocket and origin is not None and urlsplit(origin).netloc.lower() != host.lower():
        return f"WebSocket from origin {origin!r} is not from this dashboard's page ({host})"
    return ""


def _finite_list(a: np.ndarray) -> list:
    """a.tolist() with NaN/Inf as None (JSON has no NaN)."""
    if np.all(np.isfinite(a)):
        return a.tolist()
    return np.where(np.isfinite(a), a, None).tolist()


def param_json(p: ParamInfo) -> dict[str, Any]:
    v = p.python_value()
    out: dict[str, Any] = {"name": p.name, "kind": p.kind, "shape": list(p.shape),
                           "unit": p.unit, "doc": p.doc, "version": p.version,
                           "range": None if p.range is None else list(p.range),
                           "choices": list(p.choices), "value": None, "norm": None}
    if isinstance(v, np.ndarray):
        out["norm"] = float(np.linalg.norm(v.astype(float)))
        if v.size <= FULL_VALUE_MAX:
            out["value"] = _finite_list(v)
    else:
        out["value"] = v if not isinstance(v, float) or np.isfinite(v) else None
    return out


def report_json(r: RunReport) -> dict[str, Any]:
    return {"state": r.state.name.lower(), "tick": r.tick, "text": r.text,
            "counters": dict(r.counters),
            "tasks": [{"name": t.name, "rate_hz": t.rate_hz, "runs": t.runs,
                       "overruns": t.overruns, "skipped": t.skipped,
                       "exec_mean_us": t.exec_mean_s * 1e6, "exec_p99_us": t.exec_p99_s * 1e6,
                       "exec_max_us": t.exec_max_s * 1e6,
                       "latency_p99_us": t.latency_p99_s * 1e6} for t in r.tasks]}


class DashboardHub:
    """One target client shared by every page: the stream, the parameter cache, the sockets."""

    def __init__(self, client: ExternalModeClient, *, token: str | None,
                 scopes: Sequence[Scope] = DEFAULT_SCOPES, model: Path | None = None,
                 gain_param: str = "K", update_hz: float = 20.0, sample_hz: float = 50.0) -> None:
        if not update_hz > 0 or not sample_hz > 0:
            raise ConfigError("update_hz and sample_hz must be > 0")
        self.client = client
        self._token = token.encode() if token else None
        self.scopes = tuple(scopes)
        self.model, self.gain_param = model, gain_param
        self.update_hz, self.sample_hz = update_hz, sample_hz
        self.signals = client.signals()
        known = {s.name for s in self.signals}
        self._base = [n for sc in self.scopes for n in sc.signals if n in known]
        self._selected: dict[int, set[str]] = {}  # socket id -> extra signals
        self._streamed: tuple[str, ...] = ()
        self._stream: SignalStream | None = None
        self._pending: dict[str, list[tuple[np.ndarray, np.ndarray, np.ndarray]]] = {}
        self._report: RunReport | None = None
        self._lock = threading.Lock()
        self._stream_lock = threading.Lock()
        self._sockets: dict[int, WebSocket] = {}
        self._ids = itertools.count()
        self.params: list[ParamInfo] = client.params()
        self.frames_sent = 0

    # ---- the stream (frames arrive in the link's thread)
    def _on_frame(self, frame: SignalFrame) -> None:
        with self._lock:
            for b in frame.blocks:
                self._pending.setdefault(b.name, []).append((b.ticks, b.times, b.values))

    def _on_report(self, report: RunReport) -> None:
        self._report = report

    def _wanted(self) -> tuple[str, ...]:
        extra = sorted(set().union(*list(self._selected.values())))
        return tuple(dict.fromkeys([*self._base, *extra]))

    def restream(self) -> None:
        """(Re)subscribe if the wanted signals changed (blocking: call in a thread)."""
        with self._stream_lock:
            names = self._wanted()
            if not names or (names == self._streamed and self._stream is not None):
                return
            self._stream = self.client.stream(names, self._on_frame, sample_hz=self.sample_hz,
                                              on_report=self._on_report)
            self._streamed = names

    def take(self) -> dict[str, Any] | None:
        """The samples and report gathered since the last call, as a data message."""
        with self._lock:
            pending, self._pending = self._pending, {}
        report, self._report = self._report, None
        if not pending and report is None:
            return None
        samples = {}
        for name, parts in pending.items():
            k, t, v = (np.concatenate(x) for x in zip(*parts, strict=True))
            samples[name] = {"k": k.tolist(), "t": t.tolist(), "v": _finite_list(v)}
        self.frames_sent += 1
        return {"type": "data", "seq": self.frames_sent, "samples": samples,
                "report": None if report is None else report_json(report)}

    # ---- pages
    def init_message(self) -> dict[str, Any]:
        return {"type": "init", "writable": self._token is not None,
                "scopes": [{"title": s.title, "signals": list(s.signals), "unit": s.unit}
                           for s in self.scopes],
                "signals": [{"name": s.name, "shape": list(s.shape), "rate_hz": s.rate_hz}
                            for s in self.signals],
                "params": [param_json(p) for p in self.params],
                "eigs": {"enabled": self.model is not None, "param": self.gain_param,
                         "model": None if self.model is None else self.model.name},
                "sample_hz": self.sample_hz, "update_hz": self.update_hz}

    def token_ok(self, token: Any) -> bool:
        return (self._token is not None and isinstance(token, str)
                and hmac.compare_digest(token.encode(), self._token))

    def handle(self, socket_id: int, msg: dict[str, Any]) -> dict[str, Any] | None:
        """Answer one page message (blocking: call in a thread)."""
        op = msg.get("op")
        if op == "select":
            names = msg.get("signals")
            known = {s.name for s in self.signals}
            if not isinstance(names, list) or not all(n in known for n in names):
                return {"type": "reply", "id": msg.get("id"), "ok": False,
                        "text": f"select: unknown signals in {names!r}"}
            self._selected[socket_id] = set(names)
            self.restream()
            return None
        if op not in ("set", "command", "eigs"):
            return {"type": "reply", "id": msg.get("id"), "ok": False,
                    "text": f"unknown op {op!r}"}
        if not self.token_ok(msg.get("token")):
            why = ("this dashboard is read-only (started without --token)" if self._token is None
                   else "a valid token is needed for changes")
            log.warning("dashboard: %s refused: %s", op, why)
            return {"type": "reply", "id": msg.get("id"), "ok": False, "text": why}
        try:
            if op == "set":
                ack = self.client.set(str(msg.get("name")), msg.get("value"))
                text = f"{msg.get('name')} = {msg.get('value')}"
            elif op == "command":
                cmd = msg.get("command")
                if cmd not in ("start", "stop", "reset", "estop"):
                    raise ConfigError(f"unknown command {cmd!r}")
                ack = getattr(self.client, cmd)()
                text = str(cmd)
            else:
                if self.model is None:
                    raise ConfigError("no model file: start the dashboard with --model")
                up = self.client.upload_gains_for_eigs(self.model, str(msg.get("eigs")),
                                                       param=self.gain_param)
                ack = up.ack
                text = (f"{self.gain_param} for {msg.get('eigs')}: norm "
                        f"{np.linalg.norm(up.design.K):.4g}, cond(V) {up.design.cond_V:.3g}")
        except (BrahmaError, TimeoutError, ValueError) as e:
            return {"type": "reply", "id": msg.get("id"), "ok": False, "text": str(e)}
        return {"type": "reply", "id": msg.get("id"), "ok": True,
                "text": f"{text}: {ack.status.name.lower()}", "tick": ack.tick,
                "versions": dict(ack.versions)}

    def refresh_params(self) -> bool:
        """Re-read the parameters; True if any version changed (blocking)."""
        params = self.client.params()
        changed = [(p.name, p.version) for p in params] != [
            (p.name, p.version) for p in self.params]
        self.params = params
        return changed

    async def broadcast(self, message: dict[str, Any]) -> None:
        """`message` to every page at once; a page that does not take it within SEND_TIMEOUT_S
        (gone, or not reading: its socket's buffers full) is dropped, so it cannot stall the
        others."""
        text = json.dumps(message)
        sockets = list(self._sockets.items())
        results = await asyncio.gather(*(asyncio.wait_for(ws.send_text(text), SEND_TIMEOUT_S)
                                         for _, ws in sockets), return_exceptions=True)
        for (sid, ws), r in zip(sockets, results, strict=True):
            if isinstance(r, BaseException):
                if self._sockets.pop(sid, None) is not None and isinstance(r, TimeoutError):
                    log.warning("dashboard: a page not reading for %g s dropped",
                                SEND_TIMEOUT_S)
                    with contextlib.suppress(Exception):
                        await asyncio.wait_for(ws.close(code=1008), 1.0)

    async def pump(self) -> None:
        """Push data at update_hz and parameters when they change, until cancelled."""
        period = 1.0 / self.update_hz
        loop = asyncio.get_running_loop()
        next_t = loop.time()
        n = 0
        while True:
            msg = self.take()
            if msg is not None:
                await self.broadcast(msg)
            n += 1
            if n % max(1, round(self.update_hz)) == 0:  # about once a second
                try:
                    if await asyncio.to_thread(self.refresh_params):
                        await self.broadcast({"type": "params", "params": [
                            param_json(p) for p in self.params]})
                except (BrahmaError, TimeoutError) as e:
                    log.warning("dashboard: parameters not refreshed: %s", e)
            next_t = max(next_t + period, loop.time())  # absolute times; never a burst
            await asyncio.sleep(next_t - loop.time())

    async def serve_socket(self, ws: WebSocket) -> None:
        # Host and Origin were checked by HostCheck: another site's page must not read the target
        await ws.accept()
        sid = next(self._ids)
        await ws.send_text(json.dumps(self.init_message()))
        self._sockets[sid] = ws
        try:
            while True:
                try:
                    msg = parse_message(await ws.receive_text())
                except PageMessageError as e:
                    log.warning("dashboard: page message refused: %s", e)
                    await ws.send_text(json.dumps({"type": "reply", "id": None, "ok": False,
                                                   "text": str(e)}))
                    continue
                reply = await asyncio.to_thread(self.handle, sid, msg)
                if reply is not None:
                    await ws.send_text(json.dumps(reply))
                    if reply.get("ok") and await asyncio.to_thread(self.refresh_params):
                        await self.broadcast({"type": "params", "params": [
                            param_json(p) for p in self.params]})
        except WebSocketDisconnect:
            pass
        finally:
            self._sockets.pop(sid, None)
            if self._selected.pop(sid, None):
                await asyncio.to_thread(self.restream)


def create_app(hub: DashboardHub, hosts: Sequence[str] = LOOPBACK_NAMES) -> ASGIApp:
    """The app: / (the page), /static, /ws, /api/state, behind `HostCheck` for `hosts`."""

    async def index(request: Request) -> FileResponse:
        return FileResponse(STATIC / "index.html")

    async def state(request: Request) -> JSONResponse:
        return JSONResponse({"streamed": list(hub._streamed), "frames_sent": hub.frames_sent,
                             "pages": len(hub._sockets)})

    @contextlib.asynccontextmanager
    async def lifespan(app: Starlette) -> AsyncIterator[None]:
        await asyncio.to_thread(hub.restream)
        task = asyncio.create_task(hub.pump())
        try:
            yield
        finally:
            task.cancel()
            with contextlib.suppress(asyncio.CancelledError):
                await task

    app = Starlette(routes=[Route("/", index), Route("/api/state", state),
                            WebSocketRoute("/ws", hub.serve_socket),
                            Mount("/static", StaticFiles(directory=STATIC), name="static")],
                    lifespan=lifespan)
    return HostCheck(app, hosts)


def serve(hub: DashboardHub, host: str = "127.0.0.1", port: int = 8050, *,
          allow_remote: bool = False) -> int:
    """Serve the dashboard until interrupted; prints {"ready": true, "url": ...} once it
    listens. Binds to loopback unless `allow_remote`."""
    if not allow_remote:
        check_loopback([f"tcp/{host}:{port}"], "dashboard")
    hosts = tuple(dict.fromkeys((*LOOPBACK_NAMES, host_name(host))))
    server = uvicorn.Server(uvicorn.Config(create_app(hub, hosts), host=host, port=port,
                                           log_level="warning", ws="websockets",
                                           ws_max_size=2 * MAX_MESSAGE_BYTES,
                                           timeout_keep_alive=5))

    async def run() -> None:
        task = asyncio.create_task(server.serve())
        while not server.started and not task.done():
            await asyncio.sleep(0.02)
        if server.started:
            print(json.dumps({"ready": True, "url": f"http://{host}:{port}/"}), flush=True)
        await task

    asyncio.run(run())
    return 0
