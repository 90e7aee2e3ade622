"""The operator page's server: aiohttp, one page, one WebSocket, a token on every request.

Live (``ards operator``, started by ``ards up``) it subscribes on LCM through ``Bus`` like any
other process (the LCM socket is watched by the asyncio loop), pushes the state to every open
page a few times a second, and sends the page's buttons as SUPERVISOR_COMMAND through
``Bus.publish``, the path the command line uses (so commands are authenticated wherever the bus
authenticates). For a recorded log (``ards view``) the page's slider asks for the state at a
time instead, and the buttons are off.

The token: ``/?token=T`` sets an HttpOnly, SameSite=Strict cookie; every request (page, static
files, frame, WebSocket) needs the cookie or ``token=T``; the WebSocket also checks that its
Origin is this server, so another site open in the same browser cannot drive the rig.
"""

from __future__ import annotations

import asyncio
import contextlib
import json
import logging
import secrets
import time
from collections.abc import Awaitable, Callable
from dataclasses import dataclass, field
from importlib import resources
from pathlib import Path
from typing import Any

from aiohttp import WSMsgType, web

from ards import channels
from ards.operator.state import OperatorState

log = logging.getLogger(__name__)
COOKIE = "ards_operator_token"
COMMANDS = ("pause", "resume", "stop", "acknowledge", "start")
STATIC = Path(str(resources.files("ards.operator").joinpath("static")))


@dataclass
class Frames:
    """Where the page's stereo image comes from: ``latest()`` live, ``at(t)`` for a log."""

    latest: Callable[[], tuple[int, bytes | None]] | None = None  # (version, JPEG)
    at: Callable[[float], tuple[int, bytes | None, str]] | None = None  # (version, bytes, mime)


@dataclass(eq=False)  # one per connection, kept in a set by identity
class Session:
    ws: web.WebSocketResponse
    sent_t: float | None = None  # live: the traces are sent up to here
    frame_version: int = -1
    # The page says "ready" after drawing a state: until then it gets no new one, so a slow
    # page (a loaded host, a weak laptop) gets fewer, larger increments instead of a backlog.
    waiting: bool = False


@dataclass
class OperatorApp:
    state: OperatorState
    token: str
    mode: str  # "live" or "view"
    frames: Frames = field(default_factory=Frames)
    # Live only: publish a supervisor command (the Bus path) and the clock the state is fed with.
    send_command: Callable[[str, str], None] | None = None
    clock: Callable[[], float] = time.time
    push_hz: float = 5.0
    sessions: set[Session] = field(default_factory=set)
    title: str = "ARDS operator"

    # ---- auth -----------------------------------------------------------------------------

    def _authorised(self, request: web.Request) -> bool:
        given = request.query.get("token") or request.cookies.get(COOKIE) or ""
        return secrets.compare_digest(given.encode(), self.token.encode())

    @web.middleware
    async def auth(
        self, request: web.Request, handler: Callable[[web.Request], Awaitable[web.StreamResponse]]
    ) -> web.StreamResponse:
        if not self._authorised(request):
            return web.Response(status=403, text="operator page: a valid token is needed\n")
        resp = await handler(request)
        if request.query.get("token") and not resp.prepared:
            resp.set_cookie(COOKIE, self.token, httponly=True, samesite="Strict")
        return resp

    # ---- routes ---------------------------------------------------------------------------

    def make_app(self) -> web.Application:
        app = web.Application(middlewares=[self.auth])
        app.router.add_get("/", self.index)
        app.router.add_get("/ws", self.websocket)
        app.router.add_get("/frame", self.frame)
        app.router.add_static("/static", STATIC)
        return app

    async def index(self, request: web.Request) -> web.Response:
        html = (STATIC / "index.html").read_text()
        html = html.replace("{{MODE}}", self.mode).replace("{{TITLE}}", self.title)
        return web.Response(text=html, content_type="text/html")

    async def frame(self, request: web.Request) -> web.Response:
        if self.mode == "live" and self.frames.latest is not None:
            _, data = self.frames.latest()
            mime = "image/jpeg"
        elif self.mode == "view" and self.frames.at is not None:
            t = self.state.t0 + float(request.query.get("t", "0")) if self.state.t0 else 0.0
            _, data, mime = self.frames.at(t)
        else:
            data = None
        if data is None:
            return web.Response(status=404, text="no frame yet\n")
        return web.Response(body=data, content_type=mime, headers={"Cache-Control": "no-store"})

    async def websocket(self, request: web.Request) -> web.WebSocketResponse:
        origin = request.headers.get("Origin")
        if origin is not None and origin.split("://", 1)[-1] != request.host:
            raise web.HTTPForbidden(text="operator page: WebSocket from another origin\n")
        ws = web.WebSocketResponse(heartbeat=20.0)
        await ws.prepare(request)
        session = Session(ws)
        self.sessions.add(session)
        try:
            await ws.send_json(self.hello())
            if self.mode == "view":
                await ws.send_json(self.view_message(session, self.state.t_last))
            else:
                await ws.send_json(self.live_message(session))
            async for msg in ws:
                if msg.type != WSMsgType.TEXT:
                    continue
                try:
                    reply = self.on_message(session, json.loads(msg.data))
                except (ValueError, KeyError, TypeError) as exc:
                    reply = {"type": "error", "error": f"bad message: {exc}"}
                if reply is not None:
                    await ws.send_json(reply)
        finally:
            self.sessions.discard(session)
        return ws

    def hello(self) -> dict[str, Any]:
        s = self.state
        return {
            "type": "hello",
            "mode": self.mode,
            "limits": s.limits_json(),
            "window_s": s.window_s,
            "range": [0.0, round(s.rel(s.t_last), 3)] if s.t0 is not None else [0.0, 0.0],
            "ring_points": 32,
        }

    def on_message(self, session: Session, msg: dict[str, Any]) -> dict[str, Any] | None:
        kind = msg["type"]
        if kind == "seek":
            if self.mode != "view":
                return {"type": "error", "error": "seek is for a recorded log"}
            return self.view_message(session, (self.state.t0 or 0.0) + float(msg["t"]))
        if kind == "ready":
            session.waiting = False
            return None
        if kind == "command":
            return self.command(str(msg["command"]), bool(msg.get("confirm", False)))
        return {"type": "error", "error": f"unknown message type {kind!r}"}

    def command(self, name: str, confirmed: bool) -> dict[str, Any]:
        if self.send_command is None:
            return {"type": "ack", "command": name, "ok": False, "error": "a recorded log"}
        if name not in COMMANDS:
            return {"type": "ack", "command": name, "ok": False, "error": "unknown command"}
        if name == "stop" and not confirmed:
            return {"type": "ack", "command": name, "ok": False, "error": "stop needs confirm"}
        self.send_command(name, "operator page")
        log.info("operator page: %s sent", name)
        return {"type": "ack", "command": name, "ok": True}

    # ---- what goes to a page --------------------------------------------------------------

    def live_message(self, session: Session) -> dict[str, Any]:
        now = self.clock()
        full = session.sent_t is None
        msg = {"type": "state", "full": full, **self.state.snapshot(now)}
        msg |= self.state.traces(now, since=session.sent_t)
        session.sent_t = now
        session.waiting = True
        if self.frames.latest is not None:
            version, data = self.frames.latest()
            if data is not None and version != session.frame_version:
                session.frame_version = version
                msg["frame"] = {"version": version}
        return msg

    def view_message(self, session: Session, t: float) -> dict[str, Any]:
        msg = {"type": "state", "full": True, **self.state.snapshot(t), **self.state.traces(t)}
        if self.frames.at is not None:
            version, data, _ = self.frames.at(t)
            if data is not None:
                msg["frame"] = {"version": version}
        return msg

    async def push_loop(self) -> None:
        while True:
            await asyncio.sleep(1.0 / self.push_hz)
            for session in list(self.sessions):
                if session.ws.closed or session.waiting:
                    continue
                try:
                    await session.ws.send_json(self.live_message(session))
                except (ConnectionResetError, RuntimeError):
                    self.sessions.discard(session)


def new_token() -> str:
    return secrets.token_urlsafe(16)


async def serve(app: OperatorApp, host: str, port: int) -> tuple[web.AppRunner, str]:
    """Start the server; returns the runner and the page's URL (with the port actually bound)."""
    import socket

    # Bound here (not by aiohttp) so that port 0 gives a free port we can print.
    family = socket.AF_INET6 if ":" in host else socket.AF_INET
    sock = socket.create_server((host, port), family=family, reuse_port=False)
    bound = sock.getsockname()[1]
    runner = web.AppRunner(app.make_app(), access_log=None)
    await runner.setup()
    await web.SockSite(runner, sock).start()
    shown = f"[{host}]" if ":" in host else host
    return runner, f"http://{shown}:{bound}/?token={app.token}"


def run_live(
    bus: Any,
    app: OperatorApp,
    host: str,
    port: int,
    on_ready: Callable[[str], None],
    preview: Any = None,
    duration_s: float | None = None,
) -> None:
    """Serve the live page until SIGTERM / Ctrl-C (or ``duration_s``): LCM in the asyncio loop."""
    import signal

    for ch in channels.registry():
        bus.subscribe(ch, lambda msg, ch=ch: app.state.on_event(ch, msg, app.clock()))

    async def main() -> None:
        loop = asyncio.get_running_loop()
        stop = asyncio.Event()
        for sig in (signal.SIGTERM, signal.SIGINT):
            loop.add_signal_handler(sig, stop.set)
        loop.add_reader(bus.fileno(), bus.drain)
        runner, url = await serve(app, host, port)
        on_ready(url)
        tasks = [asyncio.create_task(app.push_loop())]
        if preview is not None:

            async def poll_preview() -> None:
                while True:
                    preview.poll()
                    await asyncio.sleep(0.2)

            tasks.append(asyncio.create_task(poll_preview()))
        try:
            if duration_s is None:
                await stop.wait()
            else:
                with contextlib.suppress(TimeoutError):
                    await asyncio.wait_for(stop.wait(), duration_s)
        finally:
            for t in tasks:
                t.cancel()
            loop.remove_reader(bus.fileno())
            for s in list(app.sessions):
                await s.ws.close()
            await runner.cleanup()

    asyncio.run(main())
