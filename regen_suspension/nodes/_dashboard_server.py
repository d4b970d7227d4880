"""HTTP side of the road-test console: the page, server-sent events and the control endpoints (stdlib only).

* ``GET /`` the page, ``GET /static/<file>`` its assets (``regen_suspension/web``);
* ``GET /events`` server-sent events: first the messages of ``hello()`` (the strip
  charts so far and the current snapshot, so a late browser is current at once),
  then every snapshot :meth:`DashboardServer.publish` is given;
* ``GET /api/state`` the latest snapshot as JSON;
* ``POST /api/param`` and ``POST /api/command`` (``application/json``) queue a
  :class:`Request` for the ROS thread (:attr:`DashboardServer.requests`) and
  answer with its result once the node has it (or 504 after ``timeout_s``).

Runs in its own threads (``ThreadingHTTPServer``); nothing here touches rclpy.
Requests other than JSON POSTs are refused, so that a page of another origin
cannot send commands without a CORS preflight (which is never granted).
"""

from __future__ import annotations

import json
import queue
import threading
from collections.abc import Callable
from dataclasses import dataclass, field
from http.server import BaseHTTPRequestHandler, ThreadingHTTPServer
from pathlib import Path
from typing import Any

__all__ = ["WEB_DIR", "DashboardServer", "Request", "is_loopback"]

WEB_DIR = Path(__file__).resolve().parent.parent / "web"
_TYPES = {".html": "text/html; charset=utf-8", ".js": "text/javascript; charset=utf-8", ".css": "text/css"}
_TYPES.update({".png": "image/png", ".svg": "image/svg+xml", ".txt": "text/plain; charset=utf-8"})


def is_loopback(host: str) -> bool:
    """True for addresses only this machine reaches (127.0.0.0/8, ::1, localhost)."""
    import ipaddress

    if host == "localhost":
        return True
    try:
        return ipaddress.ip_address(host).is_loopback
    except ValueError:
        return False


@dataclass
class Request:
    """A control request from the page for the ROS thread; :meth:`finish` hands back the answer."""

    kind: str  # "param" or "command"
    body: dict[str, Any]
    done: threading.Event = field(default_factory=threading.Event)
    result: dict[str, Any] | None = None
    status: int = 200

    def finish(self, result: dict[str, Any], status: int = 200) -> None:
        self.result, self.status = result, status
        self.done.set()


class _Broadcast:
    """Latest snapshot with a sequence number; readers wait for a newer one."""

    def __init__(self) -> None:
        self.cond = threading.Condition()
        self.seq = 0
        self.data = b""
        self.closed = False

    def put(self, data: bytes) -> None:
        with self.cond:
            self.seq += 1
            self.data = data
            self.cond.notify_all()

    def wait(self, seq: int, timeout: float) -> tuple[int, bytes]:
        with self.cond:
            self.cond.wait_for(lambda: self.seq != seq or self.closed, timeout)
            return self.seq, self.data

    def close(self) -> None:
        with self.cond:
            self.closed = True
            self.cond.notify_all()


class DashboardServer:
    """The HTTP server of the dashboard, serving in a background thread.

    Parameters
    ----------
    host, port
        Address to bind (port 0 = any free port; :attr:`port` tells which).
    hello
        Returns the JSON messages a new event stream starts with.
    timeout_s
        How long a control request waits for the node's answer [s].
    web_dir
        Directory of the page and its assets.
    """

    def __init__(
        self,
        host: str,
        port: int,
        hello: Callable[[], list[dict[str, Any]]],
        timeout_s: float = 5.0,
        web_dir: Path = WEB_DIR,
    ) -> None:
        self.hello = hello
        self.timeout_s = timeout_s
        self.web_dir = web_dir
        self.requests: queue.Queue[Request] = queue.Queue()
        self.clients = 0
        self._bcast = _Broadcast()
        self._lock = threading.Lock()
        self._httpd = ThreadingHTTPServer((host, port), self._handler_class())
        self._httpd.daemon_threads = True
        self.host = host
        self.port = int(self._httpd.server_address[1])
        self._thread = threading.Thread(target=self._httpd.serve_forever, name="dashboard-http", daemon=True)

    @property
    def url(self) -> str:
        host = f"[{self.host}]" if ":" in self.host else self.host
        return f"http://{host}:{self.port}/"

    def start(self) -> None:
        self._thread.start()

    def publish(self, message: dict[str, Any]) -> None:
        """Send ``message`` (JSON-ready) to every connected browser."""
        self._bcast.put(json.dumps(message, separators=(",", ":"), allow_nan=False).encode())

    def latest(self) -> bytes:
        return self._bcast.data

    def close(self) -> None:
        self._bcast.close()
        self._httpd.shutdown()
        self._httpd.server_close()
        # answer what is still waiting
        while True:
            try:
                r = self.requests.get_nowait()
            except queue.Empty:
                break
            r.finish({"ok": False, "message": "dashboard shutting down"}, 503)

    # -- request handling ------------------------------------------------------------------
    def _handler_class(self) -> type[BaseHTTPRequestHandler]:
        server = self

        class Handler(BaseHTTPRequestHandler):
            protocol_version = "HTTP/1.1"
            server_version = "regen-suspension-dashboard"

            def log_message(self, format: str, *args: Any) -> None:
                return

            def _send(self, status: int, body: bytes, ctype: str, cache: bool = False) -> None:
                self.send_response(status)
                self.send_header("Content-Type", ctype)
                self.send_header("Content-Length", str(len(body)))
                self.send_header("Cache-Control", "max-age=3600" if cache else "no-store")
                self.send_header("X-Content-Type-Options", "nosniff")
                self.end_headers()
                self.wfile.write(body)

            def _json(self, status: int, obj: Any) -> None:
                self._send(status, json.dumps(obj, allow_nan=False).encode(), "application/json")

            def do_GET(self) -> None:
                path = self.path.split("?", 1)[0]
                if path in ("/", "/index.html"):
                    return self._file("index.html")
                if path.startswith("/static/"):
                    return self._file(path[len("/static/") :])
                if path == "/events":
                    return self._events()
                if path == "/favicon.ico":
                    return self._send(204, b"", "image/x-icon")
                if path == "/api/state":
                    return self._send(200, server.latest() or b"{}", "application/json")
                self._json(404, {"ok": False, "message": f"no such page: {path}"})

            def _file(self, name: str) -> None:
                f = (server.web_dir / name).resolve()
                if f.parent != server.web_dir.resolve() or not f.is_file():
                    return self._json(404, {"ok": False, "message": f"no such file: {name}"})
                ctype = _TYPES.get(f.suffix, "application/octet-stream")
                self._send(200, f.read_bytes(), ctype, cache=name.startswith("uPlot"))

            def _events(self) -> None:
                self.send_response(200)
                self.send_header("Content-Type", "text/event-stream")
                self.send_header("Cache-Control", "no-store")
                self.send_header("Connection", "close")
                self.end_headers()
                self.close_connection = True
                with server._lock:
                    server.clients += 1
                try:
                    # the broadcast position before the hello: a push that races with it is sent after it
                    # (at worst once twice), never lost
                    seq = server._bcast.seq
                    for msg in server.hello():
                        self.wfile.write(b"data: " + json.dumps(msg, allow_nan=False).encode() + b"\n\n")
                    self.wfile.flush()
                    while not server._bcast.closed:
                        new, data = server._bcast.wait(seq, 1.0)
                        if new == seq:
                            self.wfile.write(b": keep-alive\n\n")  # detects a closed browser
                        else:
                            seq = new
                            self.wfile.write(b"data: " + data + b"\n\n")
                        self.wfile.flush()
                except (BrokenPipeError, ConnectionResetError, OSError):
                    pass
                finally:
                    with server._lock:
                        server.clients -= 1

            def do_POST(self) -> None:
                path = self.path.split("?", 1)[0]
                kind = {"/api/param": "param", "/api/command": "command"}.get(path)
                if kind is None:
                    return self._json(404, {"ok": False, "message": f"no such endpoint: {path}"})
                if self.headers.get("Content-Type", "").split(";")[0].strip() != "application/json":
                    return self._json(415, {"ok": False, "message": "expected Content-Type: application/json"})
                try:
                    n = int(self.headers.get("Content-Length", "0"))
                    if not 0 < n <= 65536:
                        raise ValueError(f"body of {n} bytes")
                    body = json.loads(self.rfile.read(n))
                    if not isinstance(body, dict):
                        raise ValueError("expected a JSON object")
                except ValueError as exc:
                    return self._json(400, {"ok": False, "message": f"bad request: {exc}"})
                req = Request(kind, body)
                server.requests.put(req)
                if not req.done.wait(server.timeout_s):
                    return self._json(504, {"ok": False, "message": "no answer from the ROS side in time"})
                self._json(req.status, req.result)

        return Handler
