"""The console's web server: the page, and one WebSocket per browser.

The first browser to connect is the operator; any other gets a read-only view (its inputs and controls are
refused and counted) until the operator leaves. The operator's browser closing mid-episode is a device that
disappeared: the episode ends as ``aborted``. Messages from a browser are JSON objects:

- ``{"type": "input", "cop": c, "load": l, "tilt": t}``: the device's command (keyboard, mouse, gamepad), each a
  finite number in its range (:class:`~bipedbc.teleop.device.DeviceCommand`);
- ``{"type": "control", "action": "start" | "stop" | "discard" | "rerecord" | "next_push"}``;
- ``{"type": "device_lost"}``: the page lost its gamepad.

Anything else (not JSON, not an object, an unknown type or action, NaN, a value out of range) is refused: the
server answers ``{"type": "refused", "reason": ...}``, counts it under ``refused`` in the session's status, and
the loop goes on. The server sends ``hello`` (the role), ``frame`` (what to draw, up to 30 per second),
``status`` (episodes, lateness, refusals) and ``notice`` messages.

It listens on 127.0.0.1 unless told otherwise; on any other address every request must carry the session's
token (``?token=...``, in the printed URL).
"""

from __future__ import annotations

import asyncio
import json
import secrets
from pathlib import Path

from aiohttp import WSMsgType, web

from bipedbc.core.errors import ConfigError

from .session import ConsoleSession

STATIC = Path(__file__).parent / "static"
FRAME_INTERVAL = 1 / 60
"""How often the server looks for a new frame to send (s): more often than frames come, so none waits long."""
STATUS_INTERVAL = 0.5
LOCAL = ("127.0.0.1", "localhost", "::1")
COOKIE = "bipedbc_console_token"


class ConsoleServer:
    def __init__(self, session: ConsoleSession | None, host: str = "127.0.0.1", port: int = 8765,
                 recording: dict | None = None):
        self.session, self.host, self.port = session, host, port
        self.recording = recording
        self.token = None if host in LOCAL else secrets.token_urlsafe(16)
        self.clients: dict[web.WebSocketResponse, str] = {}
        self.operator: web.WebSocketResponse | None = None
        self.refused_total = 0
        self.app = web.Application(middlewares=[self._guard])
        self.app.add_routes([web.get("/", self._index), web.get("/ws", self._ws), web.get("/api/status", self._status),
                             web.get("/api/recording", self._recording), web.get("/favicon.ico", self._no_icon),
                             web.static("/static", STATIC)])
        self.runner: web.AppRunner | None = None

    @property
    def url(self) -> str:
        host = self.host if ":" not in self.host else f"[{self.host}]"
        return f"http://{host}:{self.port}/" + (f"?token={self.token}" if self.token else "")

    @web.middleware
    async def _guard(self, request: web.Request, handler):
        """Off the loopback name every request needs the token: in the URL (the printed one), or in the cookie the
        page gets with it (its scripts and styles load without the query)."""
        if self.token is None:
            return await handler(request)
        given = request.query.get("token") or request.cookies.get(COOKIE, "")
        if not secrets.compare_digest(given, self.token):
            return web.Response(status=403, text="this console needs the token of its printed URL\n")
        response = await handler(request)
        if request.query.get("token") and not isinstance(response, web.WebSocketResponse):
            response.set_cookie(COOKIE, self.token, httponly=True, samesite="Strict")
        return response

    async def _index(self, request: web.Request) -> web.Response:
        return web.FileResponse(STATIC / "index.html", headers={"Cache-Control": "no-store"})

    async def _no_icon(self, request: web.Request) -> web.Response:
        return web.Response(status=204)

    async def _status(self, request: web.Request) -> web.Response:
        return web.json_response(self._status_body())

    async def _recording(self, request: web.Request) -> web.Response:
        if self.recording is None:
            return web.json_response({"error": "not a viewer"}, status=404)
        return web.json_response(self.recording)

    def _status_body(self) -> dict:
        body = {"mode": "view" if self.session is None else "record", "viewers": len(self.clients)}
        if self.session is not None:
            body.update(self.session.status())
        return body

    # --- WebSocket -------------------------------------------------------------------------------------------
    async def _ws(self, request: web.Request) -> web.WebSocketResponse:
        ws = web.WebSocketResponse(heartbeat=10.0, max_msg_size=64 * 1024)
        await ws.prepare(request)
        role = "operator" if self.operator is None and self.session is not None else "viewer"
        if role == "operator":
            self.operator = ws
        self.clients[ws] = role
        await ws.send_json({"type": "hello", "role": role, "mode": "view" if self.session is None else "record",
                            "status": self._status_body()})
        try:
            async for msg in ws:
                if msg.type == WSMsgType.TEXT:
                    reason = self._handle(ws, msg.data)
                    if reason is not None:
                        self._refuse(reason)
                        await ws.send_json({"type": "refused", "reason": reason})
                elif msg.type == WSMsgType.BINARY:
                    self._refuse("binary message")
                    await ws.send_json({"type": "refused", "reason": "binary message"})
        finally:
            self.clients.pop(ws, None)
            if ws is self.operator:
                self.operator = None
                if self.session is not None and self.session.live is not None:
                    self.session.notices.append("the operator's browser left: the episode is aborted")
                    self.session.request("abort")
                await self._promote()
        return ws

    async def _promote(self) -> None:
        """The next browser in line becomes the operator."""
        for ws, role in list(self.clients.items()):
            if role == "viewer" and self.session is not None and not ws.closed:
                self.clients[ws] = "operator"
                self.operator = ws
                await ws.send_json({"type": "hello", "role": "operator", "mode": "record",
                                    "status": self._status_body()})
                return

    def _refuse(self, reason: str) -> None:
        self.refused_total += 1
        if self.session is not None:
            self.session.count_refused(reason.split(":")[0])

    def _handle(self, ws, text: str) -> str | None:
        """Apply one message; the reason it is refused, or None."""
        try:
            msg = json.loads(text, parse_constant=lambda c: float("nan"))
        except ValueError:
            return "not JSON"
        if not isinstance(msg, dict):
            return "not a JSON object"
        kind = msg.get("type")
        if self.session is None:
            return "this console only views a recording"
        if self.clients.get(ws) != "operator":
            return "read-only view: another browser is the operator"
        if kind == "input":
            try:
                self.session.set_command(msg)
            except ConfigError as e:
                return f"bad input: {e}"
            return None
        if kind == "control":
            action = msg.get("action")
            if action not in ("start", "stop", "discard", "rerecord", "next_push"):
                return f"unknown control: {action!r}"
            self.session.request(action)
            return None
        if kind == "device_lost":
            if self.session.live is not None:
                self.session.notices.append("the device disappeared: the episode is aborted")
                self.session.request("abort")
            return None
        return f"unknown message type: {kind!r}"

    async def _broadcast(self) -> None:
        seq, last_status, loop = -1, 0.0, asyncio.get_running_loop()
        while True:
            await asyncio.sleep(FRAME_INTERVAL)
            if not self.clients or self.session is None:
                continue
            s = self.session
            out = []
            if s.frame_seq != seq and s.frame is not None:
                seq = s.frame_seq
                out.append(json.dumps({"type": "frame", **s.frame}))
            if loop.time() - last_status > STATUS_INTERVAL:
                last_status = loop.time()
                out.append(json.dumps({"type": "status", **self._status_body()}))
            for ws in list(self.clients):
                for text in out:
                    if not ws.closed:
                        try:
                            await ws.send_str(text)
                        except (ConnectionError, RuntimeError):
                            pass

    async def start(self) -> None:
        self.runner = web.AppRunner(self.app, handle_signals=False, access_log=None)
        await self.runner.setup()
        site = web.TCPSite(self.runner, self.host, self.port)
        await site.start()
        self.port = site._server.sockets[0].getsockname()[1]
        self._task = asyncio.create_task(self._broadcast())

    async def stop(self) -> None:
        self._task.cancel()
        for ws in list(self.clients):
            await ws.close()
        await self.runner.cleanup()
