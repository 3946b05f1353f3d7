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

Only pages served by the dashboard itself may open the socket (the Origin must be its host).
Every write and command from a page must carry the dashboard's token (checked here with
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
from starlette.websockets import WebSocket, WebSocketDisconnect

from brahma.errors import BrahmaError, ConfigError
from brahma.hil.external.protocol import ParamInfo, RunReport, SignalFrame
from brahma.hil.external.server import check_loopback
from brahma.host.client import ExternalModeClient, SignalStream
from brahma.host.scopes import DEFAULT_SCOPES, Scope

log = logging.getLogger("brahma.host.dashboard")
STATIC = Path(__file__).with_name("static")
FULL_VALUE_MAX = 64  # arrays up to this size are sent whole; larger ones as norm + shape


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
        text = json.dumps(message)
        for sid, ws in list(self._sockets.items()):
            try:
                await ws.send_text(text)
            except Exception:  # a page that went away
                self._sockets.pop(sid, None)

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
        origin = ws.headers.get("origin")
        if origin is not None and urlsplit(origin).netloc != ws.headers.get("host"):
            log.warning("dashboard: WebSocket from origin %r refused", origin)
            await ws.close(code=1008)  # another site's page must not read the target
            return
        await ws.accept()
        sid = next(self._ids)
        await ws.send_text(json.dumps(self.init_message()))
        self._sockets[sid] = ws
        try:
            while True:
                try:
                    msg = json.loads(await ws.receive_text())
                except json.JSONDecodeError:
                    await ws.send_text(json.dumps({"type": "reply", "id": None, "ok": False,
                                                   "text": "not JSON"}))
                    continue
                if not isinstance(msg, dict):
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


def create_app(hub: DashboardHub) -> Starlette:
    """The Starlette app: / (the page), /static, /ws, /api/state."""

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

    return Starlette(routes=[Route("/", index), Route("/api/state", state),
                             WebSocketRoute("/ws", hub.serve_socket),
                             Mount("/static", StaticFiles(directory=STATIC), name="static")],
                     lifespan=lifespan)


def serve(hub: DashboardHub, host: str = "127.0.0.1", port: int = 8050, *,
          allow_remote: bool = False) -> int:
    """Serve the dashboard until interrupted; prints {"ready": true, "url": ...} once it
    listens. Binds to loopback unless `allow_remote`."""
    if not allow_remote:
        check_loopback([f"tcp/{host}:{port}"], "dashboard")
    server = uvicorn.Server(uvicorn.Config(create_app(hub), host=host, port=port,
                                           log_level="warning", ws="websockets"))

    async def run() -> None:
        task = asyncio.create_task(server.serve())
        while not server.started and not task.done():
            await asyncio.sleep(0.02)
        if server.started:
            print(json.dumps({"ready": True, "url": f"http://{host}:{port}/"}), flush=True)
        await task

    asyncio.run(run())
    return 0
