"""The operator's page: a small HTTP server beside the run loop (docs/OPERATOR_PAGE.md).

`selos-companion run --http [HOST:]PORT` (or `page.http` in the configuration) serves:

| path | what |
|---|---|
| `GET /` | the page: plain HTML, CSS and JS from this package (`page/`), nothing from outside |
| `GET /api/state` | the page's document (`companion.run.pagestate`), JSON |
| `GET /register_service` | what BlueOS's helper reads to list the page in its menu, JSON |
| anything else | 404 |

Every link on the page is relative, so it works at a sub-path behind BlueOS's proxy
(`/extensionv2/NAME/`) as well as at the port itself.

The guidance loop never waits for the server: it hands over each new document as bytes
(`PageServer.publish`, a reference swapped whole) and the server's threads only read the
latest. A client cannot hold the process: each connection has its own thread, at most
`MAX_CONNECTIONS` at once (more are closed at once), a request is read whole within
`REQUEST_DEADLINE_S` and `MAX_REQUEST_BYTES` (else 408 / 431 and closed), an answer is
written within `IO_TIMEOUT_S`, and every connection closes after its answer (HTTP/1.0).
A failed connection is counted and said at most once per `WARN_EVERY_S`.
"""

from __future__ import annotations

import io
import json
import socket
import threading
import time
from collections.abc import Callable
from http import HTTPStatus
from http.server import BaseHTTPRequestHandler, ThreadingHTTPServer
from importlib import metadata, resources
from typing import Any, Final

from companion import __version__
from companion.errors import ConfigError

#: At most this many connections are served at once (a browser or two, BlueOS's helper).
MAX_CONNECTIONS: Final = 16
#: A request (line and headers) longer than this is refused (bytes): a GET needs < 2 kB.
MAX_REQUEST_BYTES: Final = 16 * 1024
#: A request must arrive whole within this (s, wall), however slowly it trickles in.
REQUEST_DEADLINE_S: Final = 5.0
#: Longest wait for one receive or send on a connection (s).
IO_TIMEOUT_S: Final = 5.0
#: After refusing a request, what the client still sends is read (and dropped) up to this
#: much and this long (bytes, s), so that it receives the refusal.
DRAIN_BYTES: Final = 1 << 20
DRAIN_S: Final = 1.0
#: A failing client is said at most this often (s, wall).
WARN_EVERY_S: Final = 60.0
#: What BlueOS shows in its menu (its helper's ServiceMetadata).
SERVICE_NAME: Final = "SELOS guidance"
SERVICE_DESCRIPTION: Final = (
    "Path following for ArduSub: the track against the mission, cross-track error, "
    "time to go and the current estimate"
)
SERVICE_ICON: Final = "mdi-map-marker-path"
SERVICE_COMPANY: Final = "selos"
#: The document served before the loop has published one.
_EMPTY_STATE: Final = b'{"seq":0,"version":"' + __version__.encode() + b'","track":[]}'


def register_service() -> dict[str, Any]:
    """BlueOS's service metadata: its helper reads `GET /register_service` (name,
    description, icon, company, version, webpage, api, works_in_relative_paths)."""
    return {
        "name": SERVICE_NAME,
        "description": SERVICE_DESCRIPTION,
        "icon": SERVICE_ICON,
        "company": SERVICE_COMPANY,
        "version": __version__,
        "webpage": _project_url(),
        "api": "api/state",
        "works_in_relative_paths": True,
    }


def _project_url() -> str:
    """The package's home page from its metadata ("" when it names none)."""
    try:
        meta = metadata.metadata("selos")
    except metadata.PackageNotFoundError:
        return ""
    for entry in meta.get_all("Project-URL") or ():
        return str(entry).split(",", 1)[-1].strip()
    return str(meta["Home-page"] or "") if "Home-page" in meta else ""


def page_html() -> bytes:
    """The page: `page/index.html` with its stylesheet and script put inline (one file,
    so that no link can break at a sub-path)."""
    folder = resources.files("companion.run") / "page"
    html = (folder / "index.html").read_text(encoding="utf-8")
    css = (folder / "page.css").read_text(encoding="utf-8")
    js = (folder / "page.js").read_text(encoding="utf-8")
    html = html.replace("/*PAGE_CSS*/", css).replace("/*PAGE_JS*/", js)
    return html.replace("{{VERSION}}", __version__).encode()


class _RefusedError(Exception):
    """A request refused before it was read whole (its status says why)."""

    def __init__(self, status: HTTPStatus) -> None:
        super().__init__(status.phrase)
        self.status = status


class _Handler(BaseHTTPRequestHandler):
    server: PageServer
    timeout = IO_TIMEOUT_S  # per receive and send (StreamRequestHandler sets it)
    protocol_version = "HTTP/1.0"  # one request per connection
    # what a refusal before the request is parsed answers with (http.server sets them
    # from the request line)
    requestline = ""
    request_version = "HTTP/1.0"
    command = ""
    server_version = f"selos/{__version__}"

    def version_string(self) -> str:
        return self.server_version

    def handle(self) -> None:
        """Read the request whole (bounded in size and time), then answer it."""
        try:
            head = self._read_head()
            if head is None:
                return  # closed by the client before a request
            self.rfile = io.BytesIO(head)
            self.connection.settimeout(IO_TIMEOUT_S)
            self.handle_one_request()
        except _RefusedError as refused:
            self.close_connection = True
            self.server.failed(f"{self.client_address[0]}: {refused.status.phrase.lower()}")
            try:
                self._send(refused.status, refused.status.phrase.encode(), "text/plain")
                self.wfile.flush()
                self._drain()
            except OSError as exc:  # gone already: counted, nothing more to tell it
                self.server.failed(f"{self.client_address[0]}: {exc.__class__.__name__}")
        except OSError as exc:  # TimeoutError too: a client that stopped reading
            self.server.failed(f"{self.client_address[0]}: {exc.__class__.__name__}")

    def _drain(self) -> None:
        """After a refusal: stop sending, and read what the client still sends (at most
        `DRAIN_BYTES` within `DRAIN_S`), so that closing does not reset the connection
        before the client has read why."""
        self.connection.shutdown(socket.SHUT_WR)
        deadline = time.monotonic() + DRAIN_S
        left = DRAIN_BYTES
        while left > 0 and (wait := deadline - time.monotonic()) > 0.0:
            self.connection.settimeout(wait)
            try:
                chunk = self.connection.recv(min(left, 65536))
            except TimeoutError:
                return
            if not chunk:
                return
            left -= len(chunk)

    def _read_head(self) -> bytes | None:
        """The request line and headers, read within `REQUEST_DEADLINE_S` in all (each
        receive waits at most what is left of it) and at most `MAX_REQUEST_BYTES`; None for
        a connection closed, or left silent until the deadline, before a request began."""
        deadline = time.monotonic() + REQUEST_DEADLINE_S
        data = bytearray()
        while b"\r\n\r\n" not in data and b"\n\n" not in data:
            left = deadline - time.monotonic()
            try:
                if left <= 0.0:
                    raise TimeoutError
                self.connection.settimeout(left)
                chunk = self.connection.recv(4096)
            except TimeoutError:
                if not data:  # a browser's spare connection, opened ahead and never used
                    return None
                raise _RefusedError(HTTPStatus.REQUEST_TIMEOUT) from None
            if not chunk:
                return None if not data else bytes(data)
            data += chunk
            if len(data) > MAX_REQUEST_BYTES:
                raise _RefusedError(HTTPStatus.REQUEST_HEADER_FIELDS_TOO_LARGE)
        return bytes(data)

    def do_GET(self) -> None:
        self._answer(head=False)

    def do_HEAD(self) -> None:
        self._answer(head=True)

    def _answer(self, *, head: bool) -> None:
        path = self.path.split("?", 1)[0].split("#", 1)[0]
        if path in ("/", "/index.html"):
            body, kind = self.server.html, "text/html; charset=utf-8"
        elif path == "/api/state":
            body, kind = self.server.state, "application/json"
        elif path == "/register_service":
            body, kind = self.server.service, "application/json"
        else:
            body, kind = b'{"error":"not found"}', "application/json"
            self._send(HTTPStatus.NOT_FOUND, b"" if head else body, kind, length=len(body))
            return
        self._send(HTTPStatus.OK, b"" if head else body, kind, length=len(body))

    def _send(self, status: HTTPStatus, body: bytes, kind: str, length: int | None = None) -> None:
        self.send_response(status)
        self.send_header("Content-Type", kind)
        self.send_header("Content-Length", str(len(body) if length is None else length))
        self.send_header("Cache-Control", "no-store")
        self.send_header("X-Content-Type-Options", "nosniff")
        self.end_headers()
        if body:
            self.wfile.write(body)

    def log_message(self, format: str, *args: Any) -> None:
        """Requests are not logged (a browser polls several times a second)."""


class PageServer(ThreadingHTTPServer):
    """The page's server (module docstring). `publish` takes a new document; `start` serves
    from a thread of its own; `close` stops it. ConfigError if it cannot listen."""

    daemon_threads = True
    allow_reuse_address = True
    request_queue_size = MAX_CONNECTIONS

    def __init__(self, host: str, port: int, *, warn: Callable[[str], None]) -> None:
        try:
            super().__init__((host, port), _Handler)
        except OSError as exc:
            raise ConfigError(
                f"--http {host}:{port}: cannot listen: {exc.strerror or exc}"
            ) from None
        self.warn = warn
        self.html = page_html()
        self.service = json.dumps(register_service()).encode()
        self.state = _EMPTY_STATE
        self.failures = 0
        self.refused = 0
        self._next_warn_s = -float("inf")
        self._slots = threading.BoundedSemaphore(MAX_CONNECTIONS)
        self._thread: threading.Thread | None = None

    @property
    def url(self) -> str:
        host, port = self.server_address[:2]
        return f"http://{host!s}:{port}/"

    def publish(self, body: bytes) -> None:
        """The loop's newest document (bytes of JSON); replaces the last one whole."""
        self.state = body

    def start(self, poll_interval_s: float = 0.5) -> None:
        """Serve from a thread of its own; `close` stops it within `poll_interval_s`."""
        self._thread = threading.Thread(
            target=self.serve_forever,
            kwargs={"poll_interval": poll_interval_s},
            name="page",
            daemon=True,
        )
        self._thread.start()

    def close(self) -> None:
        if self._thread is not None:
            self.shutdown()
            self._thread.join(timeout=5.0)
        self.server_close()

    def process_request(self, request: Any, client_address: Any) -> None:
        """A thread for the connection, unless `MAX_CONNECTIONS` are being served: then it
        is closed at once."""
        if not self._slots.acquire(blocking=False):
            self.refused += 1
            self.shutdown_request(request)
            return
        try:
            super().process_request(request, client_address)
        except BaseException:
            self._slots.release()
            raise

    def process_request_thread(self, request: Any, client_address: Any) -> None:
        try:
            super().process_request_thread(request, client_address)
        finally:
            self._slots.release()

    def handle_error(self, request: Any, client_address: Any) -> None:
        """A handler that raised: counted and said (rate-limited), never a traceback."""
        self.failed(f"{client_address[0] if client_address else '?'}: a request failed")

    def failed(self, what: str) -> None:
        self.failures += 1
        now = time.monotonic()
        if now >= self._next_warn_s:
            self._next_warn_s = now + WARN_EVERY_S
            self.warn(f"page: {what} ({self.failures} failed connections so far)")

