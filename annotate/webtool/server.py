"""The pose tool's HTTP server: the page and a small JSON API over one ToolSession.

Routes (JSON bodies and answers; every POST answers ``{"state": ..., "result": ...}``)::

    GET  /                          the page (static/index.html)
    GET  /api/state                 the session state (objects, poses, clicks, steps, ...)
    GET  /api/overlay.png?style=S   the frame with the posed models drawn over it (edges|silhouette|none)
    GET  /api/model_view.png?object=NAME&view=I    the model alone from view I
    POST /api/click   {"object", "target": "frame"|"model", "u", "v", "view" (model clicks)}
    POST /api/undo    {"object"}        remove the last click
    POST /api/clear   {"object"}        remove all clicks
    POST /api/place   {"object", "u", "v"}   put the object behind a frame pixel, unrotated
    POST /api/nudge   {"object", "mode": "translate"|"rotate", "axis": "x"|"y"|"z", "step"}
                      (step in metres, or degrees for rotations; camera axes)
    POST /api/capture {"object", "u", "v"}   one click on the object's visible surface: the global search
                      proposes a pose (result: found, message, seconds, score, support; see
                      session.capture_summary); nothing changes where none is supported
    POST /api/accept  {"object"}        keep the proposed pose
    POST /api/reject  {"object"}        drop it: the pose before the capture comes back
    POST /api/refine  {"objects": [NAME, ...]} (optional: default every posed object)
    POST /api/save    {}                write init.json (to the path given at start)

Errors answer ``{"error": "..."}`` with 400 (bad request: malformed JSON, a missing or wrong field, a
pixel without depth), 403 (refused, see below), 404 (unknown path), 405 (wrong method), 408 (a body that
stopped arriving), 409 (not possible yet: e.g. nudging an object without a pose), 413 (body too large)
or 500 (a bug: the message, and a traceback on stderr). A body nested too deeply to parse (thousands of
levels) is a 400 like any other malformed JSON.

Connections: an idle connection (no request, or a request or body that stops arriving) is closed after
``idle_timeout`` seconds, so that idle browser tabs and scripts do not hold threads; a client that leaves
before its answer is written (broken pipe, connection reset) ends its connection quietly, without a
traceback.

Cross-site protection: any web page open in the same browser can send requests to localhost, so
  - every request must carry a Host header naming this server: ``localhost``, ``127.0.0.1`` or
    ``[::1]`` (or the address it was started on) with its port; anything else (DNS rebinding: a foreign
    name resolved to 127.0.0.1) is refused with 403;
  - every POST must have ``Content-Type: application/json`` (a cross-site form or ``text/plain`` fetch
    cannot set it without a CORS preflight, which this server does not answer), an ``Origin``, where the
    browser sends one, of this server, and the header ``X-Ycbv-Token`` equal to the random token of this
    server (``ToolServer.token``), which is written into the page it serves and printed at start;
    anything else is refused with 403.

Threads: requests are served by a ThreadingHTTPServer, but every session call runs in one dedicated
thread that also created the session's OpenGL renderer (an OpenGL context belongs to one thread).
"""

from __future__ import annotations

import hmac
import json
import secrets
import sys
import threading
import traceback
from concurrent.futures import ThreadPoolExecutor
from http.server import BaseHTTPRequestHandler, ThreadingHTTPServer
from importlib.resources import files
from typing import Any, Callable, TypeVar
from urllib.parse import parse_qs, urlsplit

from ycbvideo.errors import BadInputError

from .session import NotReadyError, ToolSession

MAX_BODY = 64 * 1024
IDLE_TIMEOUT = 60.0
TOKEN_HEADER = "X-Ycbv-Token"
TOKEN_PLACEHOLDER = b"__YCBV_TOKEN__"
LOOPBACK_NAMES = ("localhost", "127.0.0.1", "[::1]")
R = TypeVar("R")


class HttpError(Exception):
    """An error answer: HTTP status and message."""

    def __init__(self, status: int, message: str) -> None:
        super().__init__(message)
        self.status = status
        self.message = message


def _field(body: dict, key: str, kinds: tuple[type, ...], required: bool = True) -> Any:
    if key not in body:
        if required:
            raise HttpError(400, f"'{key}' is missing from the request body")
        return None
    value = body[key]
    if isinstance(value, bool) or not isinstance(value, kinds):
        raise HttpError(400, f"'{key}' must be {' or '.join(k.__name__ for k in kinds)}, got {value!r}")
    return value


NUMBER = (int, float)


def _post_routes(s: ToolSession) -> dict[str, Callable[[dict], Any]]:
    """path -> body -> result, each a thin adapter from JSON fields to a session call."""

    def click(b: dict) -> Any:
        view = _field(b, "view", (int,), required=False)
        c = s.click(_field(b, "object", (str,)), _field(b, "target", (str,)), _field(b, "u", NUMBER),
                    _field(b, "v", NUMBER), view)
        return c.to_json()

    def nudge(b: dict) -> Any:
        return s.nudge(_field(b, "object", (str,)), _field(b, "mode", (str,)), _field(b, "axis", (str,)),
                       _field(b, "step", NUMBER)).tolist()

    def refine(b: dict) -> Any:
        names = _field(b, "objects", (list,), required=False)
        if names is not None and not all(isinstance(n, str) for n in names):
            raise HttpError(400, "'objects' must be a list of object names")
        return s.refine(names or None)

    return {
        "/api/click": click,
        "/api/undo": lambda b: s.undo(_field(b, "object", (str,))),
        "/api/clear": lambda b: s.clear(_field(b, "object", (str,))),
        "/api/place": lambda b: s.place(_field(b, "object", (str,)), _field(b, "u", NUMBER), _field(b, "v", NUMBER)).tolist(),
        "/api/capture": lambda b: s.capture(_field(b, "object", (str,)), _field(b, "u", NUMBER), _field(b, "v", NUMBER)),
        "/api/accept": lambda b: s.accept(_field(b, "object", (str,))),
        "/api/reject": lambda b: s.reject(_field(b, "object", (str,))),
        "/api/nudge": nudge,
        "/api/refine": refine,
        "/api/save": lambda b: {"path": str(s.save())},
    }


def _get_routes(s: ToolSession) -> dict[str, Callable[[dict[str, str]], tuple[str, bytes]]]:
    """path -> query -> (content type, body)."""

    def view_png(q: dict[str, str]) -> tuple[str, bytes]:
        if "object" not in q or "view" not in q:
            raise HttpError(400, "model_view.png needs ?object=NAME&view=INDEX")
        try:
            view = int(q["view"])
        except ValueError:
            raise HttpError(400, f"'view' must be an integer, got {q['view']!r}") from None
        return "image/png", s.model_view_png(q["object"], view)

    return {
        "/api/state": lambda q: ("application/json", json.dumps(s.state()).encode()),
        "/api/overlay.png": lambda q: ("image/png", s.overlay_png(q.get("style"))),
        "/api/model_view.png": view_png,
    }


def page_html(token: str) -> bytes:
    """The page, shipped as package data (annotate/webtool/static/index.html), with the server's write
    token in its ``<meta name="ycbv-token">``."""
    page = files("annotate.webtool").joinpath("static/index.html").read_bytes()
    return page.replace(TOKEN_PLACEHOLDER, token.encode("ascii"))


def allowed_hosts(host: str, port: int) -> frozenset[str]:
    """The Host header values a browser sends for this server: the loopback names (and ``host`` where it
    is a specific address, not 0.0.0.0 / ::) with ``:port``; without it too where the port is 80."""
    names = set(LOOPBACK_NAMES)
    if host not in ("", "0.0.0.0", "::", "localhost", "127.0.0.1", "::1"):
        names.add(f"[{host}]" if ":" in host else host)
    values = {f"{n}:{port}" for n in names}
    if port == 80:
        values |= names
    return frozenset(v.lower() for v in values)


def check_request(headers: Any, method: str, hosts: frozenset[str], token: str) -> None:
    """Refuse (HttpError 403) a request that a foreign web page could have made: a Host not in ``hosts``;
    for a POST also a Content-Type other than application/json, a foreign Origin, or a missing or wrong
    write token (header X-Ycbv-Token)."""
    host = (headers.get("Host") or "").strip().lower()
    if host not in hosts:
        raise HttpError(403, f"refused: Host {host or '(none)'!r} is not this server (use http://localhost:PORT/)")
    if method != "POST":
        return
    ctype = (headers.get("Content-Type") or "").split(";", 1)[0].strip().lower()
    if ctype != "application/json":
        raise HttpError(403, f"refused: POST bodies must be Content-Type application/json, got {ctype or '(none)'!r}")
    origin = headers.get("Origin")
    if origin is not None and urlsplit(origin.strip()).netloc.lower() not in hosts:
        raise HttpError(403, f"refused: Origin {origin!r} is not this server")
    if not hmac.compare_digest((headers.get(TOKEN_HEADER) or "").encode(), token.encode()):
        raise HttpError(403, f"refused: missing or wrong {TOKEN_HEADER} header (the token the page was served with)")


class _Handler(BaseHTTPRequestHandler):
    server: "_HttpServer"
    protocol_version = "HTTP/1.1"

    def setup(self) -> None:
        self.timeout = self.server.tool.idle_timeout  # StreamRequestHandler sets it on the socket
        super().setup()

    def log_message(self, format: str, *args: Any) -> None:  # noqa: A002 (the base class's name)
        if self.server.tool.verbose:
            super().log_message(format, *args)

    def _send(self, status: int, ctype: str, body: bytes) -> None:
        self.send_response(status)
        self.send_header("Content-Type", ctype)
        self.send_header("Content-Length", str(len(body)))
        self.send_header("Cache-Control", "no-store")
        self.send_header("X-Content-Type-Options", "nosniff")
        self.send_header("X-Frame-Options", "DENY")  # no framing by another site's page (clickjacking)
        self.end_headers()
        try:
            self.wfile.write(body)
        except _GONE:  # the client left before its answer: nothing to tell it
            self.close_connection = True

    def _send_json(self, status: int, data: Any) -> None:
        self._send(status, "application/json", json.dumps(data).encode())

    def _answer(self, fn: Callable[[], tuple[int, str, bytes]]) -> None:
        try:
            status, ctype, body = fn()
        except HttpError as e:
            status, ctype, body = e.status, "application/json", json.dumps({"error": e.message}).encode()
        except NotReadyError as e:
            status, ctype, body = 409, "application/json", json.dumps({"error": str(e)}).encode()
        except BadInputError as e:
            status, ctype, body = 400, "application/json", json.dumps({"error": str(e)}).encode()
        except _GONE:  # the client left while its request was read: no one to answer
            self.close_connection = True
            return
        except Exception as e:  # a bug: answer it, keep serving
            traceback.print_exc(file=sys.stderr)
            status, ctype = 500, "application/json"
            body = json.dumps({"error": f"internal error: {type(e).__name__}: {e}"}).encode()
        self._send(status, ctype, body)

    def do_GET(self) -> None:  # noqa: N802 (http.server's name)
        self._answer(self._get)

    def do_POST(self) -> None:  # noqa: N802
        self._answer(self._post)

    def _get(self) -> tuple[int, str, bytes]:
        url = urlsplit(self.path)
        tool = self.server.tool
        check_request(self.headers, "GET", tool.allowed_hosts, tool.token)
        if url.path in ("/", "/index.html"):
            return 200, "text/html; charset=utf-8", page_html(tool.token)
        if url.path in tool.post_routes:
            raise HttpError(405, f"{url.path} takes POST")
        route = tool.get_routes.get(url.path)
        if route is None:
            raise HttpError(404, f"no such page: {url.path}")
        query = {k: v[-1] for k, v in parse_qs(url.query).items()}
        ctype, body = tool.call(route, query)
        return 200, ctype, body

    def _post(self) -> tuple[int, str, bytes]:
        raw = self._read_body()  # first, so that an error answer leaves no unread bytes on the connection
        url = urlsplit(self.path)
        tool = self.server.tool
        check_request(self.headers, "POST", tool.allowed_hosts, tool.token)
        route = tool.post_routes.get(url.path)
        if route is None:
            if url.path in tool.get_routes or url.path == "/":
                raise HttpError(405, f"{url.path} takes GET")
            raise HttpError(404, f"no such API call: {url.path}")
        body = _json_object(raw)
        result, state = tool.call(lambda: (route(body), tool.session.state()))  # the state right after the call
        return 200, "application/json", json.dumps({"state": state, "result": result}).encode()

    def _read_body(self) -> bytes:
        try:
            length = int(self.headers.get("Content-Length", "0"))
        except ValueError:
            self.close_connection = True
            raise HttpError(400, "bad Content-Length") from None
        if length > MAX_BODY:
            self.close_connection = True
            raise HttpError(413, f"request body of {length} bytes is larger than {MAX_BODY}")
        if length <= 0:
            return b""
        try:
            raw = self.rfile.read(length)
        except TimeoutError:
            self.close_connection = True
            raise HttpError(408, f"the request body did not arrive within {self.timeout:g} s") from None
        if len(raw) < length:
            self.close_connection = True
            raise HttpError(400, f"the request body ended after {len(raw)} of {length} bytes")
        return raw


def _json_object(raw: bytes) -> dict:
    """The JSON object of a request body (an empty body is ``{}``)."""
    try:
        body = json.loads(raw.decode("utf-8")) if raw.strip() else {}
    except (UnicodeDecodeError, json.JSONDecodeError) as e:
        raise HttpError(400, f"request body is not valid JSON ({e})") from None
    except RecursionError:
        raise HttpError(400, "request body is nested too deeply to be a request") from None
    if not isinstance(body, dict):
        raise HttpError(400, "request body must be a JSON object")
    return body


#: What a client that went away raises on its socket: such a connection ends quietly.
_GONE = (BrokenPipeError, ConnectionResetError, ConnectionAbortedError, TimeoutError)


class _HttpServer(ThreadingHTTPServer):
    daemon_threads = True
    tool: "ToolServer"

    def handle_error(self, request: Any, client_address: Any) -> None:
        """socketserver's hook for an exception escaping a connection: quiet for clients that left (or
        timed out), the traceback on stderr for anything else."""
        if isinstance(sys.exc_info()[1], _GONE):
            return
        super().handle_error(request, client_address)


class ToolServer:
    """The pose tool served over HTTP.

    Args:
        open_session: builds the ToolSession (and its Renderer); it is called in the rendering thread,
            which then runs every session call.
        host, port: where to listen (port 0: a free port). Keep host 127.0.0.1 and reach a remote
            machine through an SSH tunnel (with the same port number on both ends: the Host header
            must name this port).
        verbose: log every request on stderr.
        idle_timeout: seconds a connection may wait for its next request (or the rest of one) before the
            server closes it.

    Attributes:
        token: the random write token every POST must send as header X-Ycbv-Token (the page has it).
        allowed_hosts: the Host header values accepted (see ``allowed_hosts``).
    """

    def __init__(self, open_session: Callable[[], ToolSession], host: str = "127.0.0.1", port: int = 8765,
                 verbose: bool = False, idle_timeout: float = IDLE_TIMEOUT) -> None:
        if not idle_timeout > 0:
            raise BadInputError("idle_timeout", f"must be a positive number of seconds, got {idle_timeout!r}")
        self.idle_timeout = float(idle_timeout)
        self._gl = ThreadPoolExecutor(max_workers=1, thread_name_prefix="ycbv-tool-render")
        try:
            self.session: ToolSession = self._gl.submit(open_session).result()
        except BaseException:
            self._gl.shutdown()
            raise
        self.post_routes = _post_routes(self.session)
        self.get_routes = _get_routes(self.session)
        self.verbose = verbose
        try:
            self.httpd = _HttpServer((host, int(port)), _Handler)
        except OSError as e:
            self._close_session()
            raise BadInputError(f"{host}:{port}", f"cannot listen there ({e.strerror or e})") from None
        self.httpd.tool = self
        self.token = secrets.token_urlsafe(24)
        self.allowed_hosts = allowed_hosts(host, self.port)
        self._thread: threading.Thread | None = None

    @property
    def host(self) -> str:
        return str(self.httpd.server_address[0])

    @property
    def port(self) -> int:
        return int(self.httpd.server_address[1])

    @property
    def url(self) -> str:
        return f"http://{'localhost' if self.host in ('127.0.0.1', '::1') else self.host}:{self.port}/"

    def call(self, fn: Callable[..., R], *args: Any) -> R:
        """Run ``fn(*args)`` in the rendering thread and return its result (or raise its error)."""
        return self._gl.submit(fn, *args).result()

    def serve_forever(self) -> None:
        """Serve until ``shutdown()`` is called from another thread (or KeyboardInterrupt)."""
        self.httpd.serve_forever(poll_interval=0.2)

    def start(self) -> "ToolServer":
        """Serve in a background thread (for tests and embedding); returns self."""
        self._thread = threading.Thread(target=self.serve_forever, name="ycbv-tool-http", daemon=True)
        self._thread.start()
        return self

    def close(self) -> None:
        """Stop serving, free the socket, close the session's renderer."""
        if self._thread is not None:
            self.httpd.shutdown()
            self._thread.join()
            self._thread = None
        self.httpd.server_close()
        self._close_session()

    def _close_session(self) -> None:
        try:
            self._gl.submit(self.session.close).result()
        finally:
            self._gl.shutdown()

    def __enter__(self) -> "ToolServer":
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()


def tunnel_hint(port: int, host: str = "127.0.0.1", token: str | None = None) -> str:
    """What to tell a person who runs the tool on a remote headless machine (and, given the server's
    token, how a script authenticates its POSTs)."""
    import getpass
    import socket

    lines = [f"pose tool: http://localhost:{port}/" if host in ("127.0.0.1", "localhost", "::1")
             else f"pose tool: http://{host}:{port}/"]
    if host in ("127.0.0.1", "localhost", "::1"):
        lines.append(f"from your own computer, tunnel to this machine first: ssh -L {port}:localhost:{port} "
                     f"{getpass.getuser()}@{socket.gethostname()}   then open http://localhost:{port}/")
    if token is not None:
        lines.append(f"scripts: POST with the headers 'Content-Type: application/json' and '{TOKEN_HEADER}: {token}'")
    return "\n".join(lines)

