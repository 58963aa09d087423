"""The dashboard's web server: Python's standard-library HTTP server in a thread (no rclpy here).

Routes:
  GET  /                  the page (index.html of the web directory)
  GET  /static/<file>     a file of the web directory (JS, CSS)
  GET  /api/state         the live state as JSON (what ``snapshot()`` returns)
  GET  /api/map           the map as JSON (what ``map_data()`` returns; fetched when its version changes)
  GET  /events            server-sent events: one ``state`` event with the JSON state every period
  POST /api/goal          {"robot": NAME, "x": m, "y": m}: send that robot there -> {"ok", "message"}
  POST /api/cancel        {"robot": NAME}: cancel the dashboard's goal of that robot -> {"ok", "message"}
A POST whose body is not a JSON object of the right fields and ranges (``check(kind, body)`` gives
the reason) is answered 400 with the reason, before anything is sent; one that the action server
rejects is answered 422 with the server's reason.

Access: with a ``token``, every request must carry it: ``?token=T`` in the URL (the page's URL as the
dashboard prints it; the answer then sets the cookie ``omnifleet_token``, which the page's own
requests and its event stream send), that cookie, or the header ``Authorization: Bearer T``. Anything
else is answered 401 before it is read further. The dashboard node sets one as soon as it listens
beyond loopback.

The ROS side hands in callables, so the server knows nothing of ROS: ``snapshot() -> dict``,
``map_data() -> dict``, ``command(kind, body) -> (ok, message)`` (called in the request's thread; it
must be thread-safe and bounded in time) and optionally ``check(kind, body) -> reason or None``
(the same rules).
"""
from __future__ import annotations

import hmac
import json
import mimetypes
import threading
import time
from http import HTTPStatus
from http.cookies import CookieError, SimpleCookie
from http.server import BaseHTTPRequestHandler, ThreadingHTTPServer
from pathlib import Path
from typing import Callable
from urllib.parse import parse_qs

from omnifleet_core.validation import guarded

MAX_BODY_BYTES = 4096
TOKEN_COOKIE = 'omnifleet_token'
LOOPBACK_HOSTS = ('127.0.0.1', '::1', 'localhost')   # no token needed on these


class DashboardHttpServer:
    """Serves the page, the state and the commands on ``host:port`` from a daemon thread."""

    def __init__(self, host: str, port: int, web_dir: Path, snapshot: Callable[[], dict],
                 map_data: Callable[[], dict], command: Callable[[str, dict], tuple[bool, str]],
                 update_rate_hz: float = 8.0,
                 check: Callable[[str, dict], str | None] | None = None, token: str = ''):
        if token and (len(token) < 16 or not token.isascii() or not token.isprintable()
                      or any(c in token for c in ' ;,"\\')):
            raise ValueError('token: need at least 16 printable ASCII characters without spaces, '
                             'quotes, commas, semicolons or backslashes')
        self.token = token
        if not (0 < update_rate_hz <= 50):
            raise ValueError(f'update_rate_hz: must be in (0, 50], got {update_rate_hz}')
        if not (0 <= port <= 65535):
            raise ValueError(f'port: must be in 0..65535, got {port}')
        self.web_dir = Path(web_dir)
        if not (self.web_dir / 'index.html').is_file():
            raise ValueError(f'web_dir: no index.html in {self.web_dir}')
        self.snapshot = snapshot
        self.map_data = map_data
        self.command = command
        self.check = check
        self.period_s = 1.0 / update_rate_hz
        self.stopping = threading.Event()
        handler = type('Handler', (_Handler,), {'dashboard': self})
        try:
            self.httpd = ThreadingHTTPServer((host, port), handler)
        except OSError as exc:
            raise RuntimeError(f'cannot listen on {host}:{port}: {exc.strerror or exc} '
                               f'(choose another port with -p port:=N)') from exc
        self.httpd.daemon_threads = True
        self.thread = threading.Thread(target=self.httpd.serve_forever, kwargs={'poll_interval': 0.2},
                                       name='dashboard-http', daemon=True)

    @property
    def port(self) -> int:
        return self.httpd.server_address[1]

    @property
    def host(self) -> str:
        return self.httpd.server_address[0]

    def start(self) -> None:
        self.thread.start()

    def stop(self) -> None:
        self.stopping.set()
        self.httpd.shutdown()
        self.httpd.server_close()
        self.thread.join(timeout=2.0)


class _Handler(BaseHTTPRequestHandler):
    dashboard: DashboardHttpServer
    server_version = 'omnifleet-dashboard'
    protocol_version = 'HTTP/1.1'

    def log_message(self, fmt, *args) -> None:   # no access log on stdout
        pass

    def _json(self, status: int, data) -> None:
        self._send(status, json.dumps(data, separators=(',', ':')).encode(), 'application/json')

    def _authorized(self) -> bool:
        """True when the server has no token or the request carries it (query, cookie or bearer
        header); else answers 401."""
        token = self.dashboard.token
        if not token:
            return True
        offered = []
        query = self.path.split('?', 1)[1] if '?' in self.path else ''
        offered += parse_qs(query).get('token', [])
        try:
            cookie = SimpleCookie(self.headers.get('Cookie') or '')
            if TOKEN_COOKIE in cookie:
                offered.append(cookie[TOKEN_COOKIE].value)
        except CookieError:
            pass
        auth = self.headers.get('Authorization') or ''
        if auth.startswith('Bearer '):
            offered.append(auth[len('Bearer '):].strip())
        if any(hmac.compare_digest(o.encode(), token.encode()) for o in offered):
            return True
        self.close_connection = True
        self._json(HTTPStatus.UNAUTHORIZED,
                   {'ok': False, 'message': 'token: missing or wrong; open the URL the dashboard '
                                            'printed at start (it ends in ?token=...)'})
        return False

    def _send(self, status: int, body: bytes, content_type: str, cache: bool = False) -> None:
        self.send_response(status)
        self.send_header('Content-Type', content_type)
        self.send_header('Content-Length', str(len(body)))
        self.send_header('Cache-Control', 'max-age=60' if cache else 'no-store')
        if self.dashboard.token and status == HTTPStatus.OK:
            self.send_header('Set-Cookie', f'{TOKEN_COOKIE}={self.dashboard.token}; Path=/; '
                                           'HttpOnly; SameSite=Strict')
        self.end_headers()
        if self.command != 'HEAD':
            self.wfile.write(body)

    def do_GET(self) -> None:
        path = self.path.split('?', 1)[0]
        try:
            if not self._authorized():
                return
            if path in ('/', '/index.html'):
                self._file('index.html')
            elif path.startswith('/static/'):
                self._file(path[len('/static/'):])
            elif path == '/api/state':
                self._json(HTTPStatus.OK, self.dashboard.snapshot())
            elif path == '/api/map':
                self._json(HTTPStatus.OK, self.dashboard.map_data())
            elif path == '/events':
                self._events()
            else:
                self._json(HTTPStatus.NOT_FOUND, {'ok': False, 'message': f'no such page: {path}'})
        except (BrokenPipeError, ConnectionResetError):
            pass

    do_HEAD = do_GET

    def do_POST(self) -> None:
        path = self.path.split('?', 1)[0]
        kinds = {'/api/goal': 'goal', '/api/cancel': 'cancel'}
        try:
            if not self._authorized():
                return
            if path not in kinds:
                self._json(HTTPStatus.NOT_FOUND, {'ok': False, 'message': f'no such command: {path}'})
                return
            try:
                length = int(self.headers.get('Content-Length') or 0)
            except ValueError:
                length = -1
            if not (0 < length <= MAX_BODY_BYTES):
                self._json(HTTPStatus.BAD_REQUEST,
                           {'ok': False, 'message': f'body: need 1..{MAX_BODY_BYTES} bytes of JSON'})
                return
            try:
                body = json.loads(self.rfile.read(length))
            except (ValueError, RecursionError) as exc:
                self._json(HTTPStatus.BAD_REQUEST, {'ok': False, 'message': f'body: not JSON ({exc})'})
                return
            if not isinstance(body, dict):
                self._json(HTTPStatus.BAD_REQUEST, {'ok': False, 'message': 'body: need a JSON object'})
                return
            reason = guarded(self.dashboard.check, kinds[path], body) if self.dashboard.check else None
            if reason:
                self._json(HTTPStatus.BAD_REQUEST, {'ok': False, 'message': reason})
                return
            ok, message = self.dashboard.command(kinds[path], body)
            self._json(HTTPStatus.OK if ok else HTTPStatus.UNPROCESSABLE_ENTITY,
                       {'ok': ok, 'message': message})
        except (BrokenPipeError, ConnectionResetError):
            pass

    def _file(self, name: str) -> None:
        root = self.dashboard.web_dir.resolve()
        target = (root / name).resolve()
        if root not in target.parents or not target.is_file():
            self._json(HTTPStatus.NOT_FOUND, {'ok': False, 'message': f'no such file: {name}'})
            return
        kind = mimetypes.guess_type(target.name)[0] or 'application/octet-stream'
        if kind.startswith('text/') or kind.endswith('javascript'):
            kind += '; charset=utf-8'
        self._send(HTTPStatus.OK, target.read_bytes(), kind)

    def _events(self) -> None:
        """Server-sent events: the state every period until the client goes or the server stops."""
        self.send_response(HTTPStatus.OK)
        self.send_header('Content-Type', 'text/event-stream')
        self.send_header('Cache-Control', 'no-store')
        self.send_header('Connection', 'close')
        self.end_headers()
        self.close_connection = True
        server = self.dashboard
        self.wfile.write(b'retry: 1000\n\n')
        next_t = time.monotonic()
        while not server.stopping.is_set():
            data = json.dumps(server.snapshot(), separators=(',', ':'))
            self.wfile.write(f'event: state\ndata: {data}\n\n'.encode())
            self.wfile.flush()
            next_t += server.period_s
            delay = next_t - time.monotonic()
            if delay < 0:          # fell behind (slow client or machine): skip, do not burst
                next_t = time.monotonic()
                delay = 0.0
            server.stopping.wait(delay)
