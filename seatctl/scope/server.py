"""The scope's web server: one page, its assets, a send-only WebSocket, a recording API.

Read-only by construction: every route is a GET; the WebSocket only sends (whatever a
client sends is read and dropped); nothing here holds a handle that could write to the
daemon (the telemetry is a read-only mapping). With a token every request must carry it
(``?token=`` or the cookie the page sets), else 403.

Live mode: one task polls the daemon's telemetry every :data:`FRAME_S`, updates the
figures, and queues one compact JSON frame per client (decimated to
:data:`DISPLAY_RATE_HZ`). A client's queue holds at most :data:`CLIENT_QUEUE` frames; a
client that does not keep up loses frames, never delays the others or the poller.
"""

from __future__ import annotations

import asyncio
import concurrent.futures
import contextlib
import hmac
import json
import math
import time
from importlib import resources
from pathlib import Path
from typing import Any

import numpy as np
import numpy.typing as npt
from aiohttp import WSMsgType, web

from seatctl.kernels.watchdog import REASON_NAMES
from seatctl.scope.figures import WINDOW_S, LiveFigures
from seatctl.scope.passive_model import on_grid, passive_transmissibility
from seatctl.scope.telemetry_client import Subscription, subscribe

#: Interval of the poller and of the frames to the browser [s]: 25 frames/s, so that
#: the page stays above 20 frames/s when the machine is busy.
FRAME_S = 0.04
#: Samples per second sent to the browser.
DISPLAY_RATE_HZ = 200.0
#: Frames a client may have waiting before new ones are dropped for it.
CLIENT_QUEUE = 8
#: Spectrum and histogram are recomputed this often [s].
SLOW_FIGURES_S = 1.0
#: Channels of the strip charts.
CHART_CHANNELS = ("acc_seat", "acc_base", "rel_disp", "i_cmd", "i_meas")
TOKEN_COOKIE = "seatctl_scope_token"

STATIC = resources.files("seatctl.scope") / "static"


def _round(values: npt.NDArray[np.float64], digits: int) -> list[float | None]:
    return [None if not math.isfinite(v) else round(float(v), digits) for v in values]


def chart_payload(rows: npt.NDArray[np.void], step: int) -> dict[str, list[float | None]]:
    """Decimated strip-chart columns of ``rows`` (every ``step``-th tick by its count)."""
    pick = rows[rows["tick"] % step == 0]
    out: dict[str, list[float | None]] = {"t": _round(pick["t"], 4)}
    for name in CHART_CHANNELS:
        out[name] = _round(pick[name], 5)
    return out


class LiveSource:
    """The daemon's telemetry as frames for the page, reconnecting when it restarts."""

    def __init__(self, socket_path: Path) -> None:
        self.socket_path = socket_path
        self.clients: set[asyncio.Queue[str]] = set()
        self.sub: Subscription | None = None
        self.figures: LiveFigures | None = None
        self.status = "waiting"
        self.frames_sent = 0
        self.frames_dropped = 0
        self._slow_at = 0.0
        self._slow: dict[str, Any] = {}
        # The passive model's curve is a short simulation: off the event loop, once.
        self._pool = concurrent.futures.ThreadPoolExecutor(max_workers=1)
        self._passive: concurrent.futures.Future[Any] | None = None

    def _meta(self) -> dict[str, Any]:
        header = self.sub.header if self.sub is not None else {}
        return {
            "mode": "live",
            "status": self.status,
            "socket": str(self.socket_path),
            "header": {k: v for k, v in header.items() if k not in ("dtype", "channels")},
        }

    def snapshot(self) -> str:
        """A full-state frame for a newly connected client."""
        frame: dict[str, Any] = {"type": "meta", **self._meta()}
        return json.dumps(frame, separators=(",", ":"))

    def _broadcast(self, text: str) -> None:
        for queue in self.clients:
            if queue.full():
                self.frames_dropped += 1
                continue
            queue.put_nowait(text)
            self.frames_sent += 1

    def _connect(self) -> None:
        sub = subscribe(self.socket_path, timeout_s=0.5)
        if sub is None:
            return
        self.sub = sub
        self.figures = LiveFigures(sub.header)
        self._passive = self._pool.submit(
            passive_transmissibility, float(sub.header.get("mass_kg", 60.0))
        )
        self.status = "running"
        self._slow_at = 0.0
        self._broadcast(json.dumps({"type": "reset", **self._meta()}))

    def _disconnect(self, why: str) -> None:
        if self.sub is not None:
            self.sub.close()
        self.sub = None
        self.status = why
        self._broadcast(json.dumps({"type": "meta", **self._meta()}))

    def tick(self) -> None:
        """One poll: connect if needed, read new rows, send one frame."""
        if self.sub is None:
            self._connect()
            if self.sub is None:
                return
        sub, figures = self.sub, self.figures
        assert sub is not None and figures is not None
        # Liveness first: once the daemon is gone, this poll still takes its last rows.
        alive = sub.is_alive()
        rows = sub.poll()
        figures.update(rows)
        step = max(1, round(1.0 / (DISPLAY_RATE_HZ * figures.period_s)))
        now = time.monotonic()
        if now >= self._slow_at:
            self._slow_at = now + SLOW_FIGURES_S
            self._slow = {"health": figures.health(), "spectrum": figures.spectrum()}
            _add_passive(self._slow["spectrum"], self._passive)
            self._slow["health"]["lost_rows"] = sub.lost_rows
            self._slow["health"]["link"] = sub.counters()
            self._slow["health"]["frames_dropped"] = self.frames_dropped
        frame = {
            "type": "data",
            "status": self.status,
            "chart": chart_payload(rows, step),
            "metrics": figures.metrics(),
            "watchdog": figures.watchdog_text(),
            "trips": [[t.t_s, t.reason] for t in figures.trips[-200:]],
            "trip_count": len(figures.trips),
            "sent_unix_s": time.time(),
            **self._slow,
        }
        self._broadcast(json.dumps(frame, separators=(",", ":"), allow_nan=False))
        if not alive:
            self._disconnect("stopped; waiting for the daemon" if sub.stopped else "lost")

    async def run(self) -> None:
        """Poll forever (cancelled when the server stops)."""
        while True:
            started = time.monotonic()
            try:
                self.tick()
            except Exception as exc:  # a bad frame must not end the scope
                self._disconnect(f"error: {exc}")
            await asyncio.sleep(max(0.005, FRAME_S - (time.monotonic() - started)))


class RecordingSource:
    """A recording as frames: the 10 s window that ends at a chosen time."""

    def __init__(self, path: Path) -> None:
        from seatctl.io.recording import read_recording

        recording = read_recording(path)
        names = list(recording.channels)
        dtype = np.dtype([("tick", "<i8")] + [(n, "<f8") for n in names])
        data = np.zeros(len(recording.tick), dtype=dtype)
        data["tick"] = recording.tick
        for n in names:
            data[n] = recording.channels[n]
        self.path = path
        self.rows = data
        attrs = recording.attrs
        self.period_s = float(recording.period_s)
        self.header = {
            "period_s": self.period_s,
            "skip_s": float(attrs.get("metrics.skip_s", 2.0)),
            "reason_names": list(REASON_NAMES),
            "i_max_a": float(attrs.get("watchdog.i_max_a", 2.0)),
            "rel_disp_limit_m": float(attrs.get("watchdog.rel_disp_limit_m", 0.075)),
            "controller": str(attrs.get("controller", "")),
            "mass_kg": float(attrs.get("plant.mass_kg", 60.0)),
        }
        self.duration_s = float(data["t"][-1]) if len(data) else 0.0

    def meta(self) -> dict[str, Any]:
        return {
            "mode": "recording",
            "status": f"recording {self.path.name}",
            "duration_s": self.duration_s,
            "header": self.header,
        }

    def frame(self, t_end_s: float) -> dict[str, Any]:
        """The page's frame at ``t_end_s`` (figures from the start up to that time)."""
        data = self.rows
        end = int(np.searchsorted(data["t"], t_end_s, side="right"))
        upto = data[:end]
        figures = _recording_figures(self.header, upto)
        start = int(np.searchsorted(data["t"], t_end_s - WINDOW_S, side="left"))
        step = max(1, round(1.0 / (DISPLAY_RATE_HZ * self.period_s)))
        window = data[start:end]
        return {
            "type": "replace",
            "status": self.meta()["status"],
            "chart": chart_payload(window, step),
            "metrics": figures.metrics(),
            "watchdog": figures.watchdog_text(),
            "trips": [[t.t_s, t.reason] for t in figures.trips[-200:]],
            "trip_count": len(figures.trips),
            "health": figures.health(),
            "spectrum": _with_passive(figures.spectrum(), self.header),
        }


def _add_passive(
    spectrum: dict[str, Any] | None, model: concurrent.futures.Future[Any] | None
) -> None:
    if spectrum is None or model is None or not model.done() or model.exception():
        return
    spectrum["passive"] = on_grid(model.result(), spectrum["f_hz"])


def _with_passive(spectrum: dict[str, Any] | None, header: dict[str, Any]) -> Any:
    if spectrum is not None:
        model = passive_transmissibility(float(header.get("mass_kg", 60.0)))
        spectrum["passive"] = on_grid(model, spectrum["f_hz"])
    return spectrum


def _recording_figures(header: dict[str, Any], rows: npt.NDArray[np.void]) -> LiveFigures:
    figures = LiveFigures(header)
    names = rows.dtype.names or ()
    if "wd_trips_stale" not in names:
        # A recording has the latched flag, not the watchdog's counters: a rising edge
        # of `latched` is a trip (its reason is not recorded).
        rows = _latched_as_trips(rows, header["reason_names"])
    figures.reasons = [*header["reason_names"], "unknown"]
    figures.update(rows)
    return figures


def _latched_as_trips(rows: npt.NDArray[np.void], reasons: list[str]) -> npt.NDArray[np.void]:
    import numpy.lib.recfunctions as rfn

    latched = rows["latched"] > 0.5 if len(rows) else np.zeros(0, bool)
    rising = np.concatenate([[False], latched[1:] & ~latched[:-1]]) if len(rows) else latched
    if len(rows) and latched[0]:
        rising[0] = True
    count = np.cumsum(rising).astype(float)
    zeros = np.zeros(len(rows))
    names = [f"wd_trips_{r}" for r in reasons] + ["wd_trips_unknown", "wd_latched"]
    names += ["wd_active_reason"]
    values = [zeros] * len(reasons) + [count, latched.astype(float), zeros]
    return np.asarray(rfn.append_fields(rows, names, values, usemask=False))


def _token_ok(request: web.Request, token: str) -> bool:
    given = request.query.get("token") or request.cookies.get(TOKEN_COOKIE, "")
    return hmac.compare_digest(given.encode(), token.encode())


def make_app(source: LiveSource | RecordingSource, token: str | None) -> web.Application:
    """The aiohttp application (every route a GET; ``token`` required when set)."""

    @web.middleware
    async def guard(request: web.Request, handler: Any) -> web.StreamResponse:
        if token is not None and not _token_ok(request, token):
            return web.Response(status=403, text="403: a valid token is required\n")
        if request.method not in ("GET", "HEAD"):
            return web.Response(status=405, text="405: the scope is read-only\n")
        response: web.StreamResponse = await handler(request)
        return response

    async def page(request: web.Request) -> web.StreamResponse:
        response = web.Response(
            text=(STATIC / "scope.html").read_text(encoding="utf-8"), content_type="text/html"
        )
        if token is not None:
            response.set_cookie(TOKEN_COOKIE, token, httponly=True, samesite="Strict")
        return response

    async def asset(request: web.Request) -> web.StreamResponse:
        parts = request.match_info["path"].split("/")
        if any(p in ("", ".", "..") for p in parts):
            raise web.HTTPNotFound()
        node = STATIC
        for p in parts:
            node = node / p
        if not node.is_file():
            raise web.HTTPNotFound()
        kinds = {"js": "text/javascript", "css": "text/css", "html": "text/html"}
        kind = kinds.get(parts[-1].rsplit(".", 1)[-1], "application/octet-stream")
        return web.Response(body=node.read_bytes(), content_type=kind)

    async def info(request: web.Request) -> web.StreamResponse:
        meta = source.meta() if isinstance(source, RecordingSource) else source._meta()
        return web.json_response(meta)

    async def frame(request: web.Request) -> web.StreamResponse:
        if not isinstance(source, RecordingSource):
            raise web.HTTPNotFound()
        try:
            t_end = float(request.query.get("t", source.duration_s))
        except ValueError:
            raise web.HTTPBadRequest(text="t must be a number of seconds") from None
        return web.json_response(source.frame(t_end), dumps=lambda o: json.dumps(o))

    async def websocket(request: web.Request) -> web.StreamResponse:
        if not isinstance(source, LiveSource):
            raise web.HTTPNotFound()
        ws = web.WebSocketResponse(heartbeat=10.0, max_msg_size=4096)
        await ws.prepare(request)
        queue: asyncio.Queue[str] = asyncio.Queue(maxsize=CLIENT_QUEUE)
        queue.put_nowait(source.snapshot())
        source.clients.add(queue)

        async def drain_incoming() -> None:
            # Read only to notice a close: messages from the page are ignored.
            async for message in ws:
                if message.type in (WSMsgType.CLOSE, WSMsgType.ERROR):
                    break

        reader = asyncio.create_task(drain_incoming())
        try:
            while not ws.closed and not reader.done():
                getter = asyncio.ensure_future(queue.get())
                done, _ = await asyncio.wait({getter, reader}, return_when="FIRST_COMPLETED")
                if getter not in done:
                    getter.cancel()
                    break
                await ws.send_str(getter.result())
        except (ConnectionResetError, RuntimeError):
            pass
        finally:
            source.clients.discard(queue)
            reader.cancel()
            with contextlib.suppress(Exception):
                await ws.close()
        return ws

    app = web.Application(middlewares=[guard])
    app.router.add_get("/", page)
    app.router.add_get("/static/{path:.+}", asset)
    app.router.add_get("/api/info", info)
    app.router.add_get("/api/frame", frame)
    app.router.add_get("/ws", websocket)
    # Every other method on these paths answers 405 through aiohttp's router.
    return app


async def serve(
    source: LiveSource | RecordingSource,
    host: str,
    port: int,
    token: str | None,
    on_ready: Any,
) -> None:
    """Run the server until cancelled; ``on_ready(port)`` once it listens."""
    app = make_app(source, token)
    runner = web.AppRunner(app, access_log=None)
    await runner.setup()
    site = web.TCPSite(runner, host, port)
    await site.start()
    sockets = getattr(site._server, "sockets", None) or ()
    bound = int(sockets[0].getsockname()[1]) if sockets else port
    on_ready(bound)
    poller = asyncio.create_task(source.run()) if isinstance(source, LiveSource) else None
    try:
        await asyncio.Event().wait()
    finally:
        if poller is not None:
            poller.cancel()
        await runner.cleanup()
