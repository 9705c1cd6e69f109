"""`skingim view FILE.sgim`: serve the browser player and one file on localhost.

The player (the repository's `player/` folder: static HTML and ES modules with its two vendored
libraries) decodes the file in the browser and runs Algorithm 1 in a WebGL2 vertex shader. The
server answers GET and HEAD, with single-range `Range: bytes=a-b` requests (206) for the file, so
a player can fetch parts of it; it binds to 127.0.0.1 only and answers only requests whose Host is
127.0.0.1 or localhost with its port (400 otherwise: a web page that rebinds its own DNS name to
127.0.0.1 cannot read the file). Every request gets a status (400 for a bad path or Host, 404, 416
for a range it does not serve); nothing but the player's folder and the one file is served.

Where the player's files are found: `$SKINGIM_PLAYER_DIR` if set, else `skingim/player_static`
inside the installed package (where a wheel build would put a copy), else the `player/` folder of
the source checkout this module belongs to (the editable install of `make setup`).
"""

from __future__ import annotations

import http.server
import mimetypes
import os
import re
import threading
import time
import urllib.parse
from pathlib import Path

from skingim.errors import SkingimError

MEDIA_PREFIX = "/media/"
_TYPES = {".js": "text/javascript", ".mjs": "text/javascript", ".wasm": "application/wasm",
          ".html": "text/html; charset=utf-8", ".css": "text/css", ".sgim": "application/octet-stream",
          ".json": "application/json", ".png": "image/png"}
_RANGE = re.compile(r"^bytes=(\d*)-(\d*)$")


class _BadRequest(Exception):
    """A request the server answers with 400."""


def player_dir() -> Path:
    """The folder holding the player's index.html (see the module notes)."""
    env = os.environ.get("SKINGIM_PLAYER_DIR")
    here = Path(__file__).resolve()
    cands = [Path(env)] if env else []
    cands += [here.parents[1] / "player_static", here.parents[3] / "player"]
    for cand in cands:
        if (cand / "index.html").is_file():
            return cand
    raise SkingimError("the player's files are not installed (no player/index.html next to this package; "
                       "set SKINGIM_PLAYER_DIR to the player folder)")


def make_handler(static: Path, media: Path, rate: float | None = None):
    """Request handler serving `static` at / and the one file `media` at /media/<name>.

    rate : bytes per second for the media file (None: as fast as possible); a slow link shows the
        player's progressive start.
    """
    static = static.resolve()
    media_url = MEDIA_PREFIX + urllib.parse.quote(media.name)

    class Handler(http.server.BaseHTTPRequestHandler):
        server_version = "skingim-view"

        def log_message(self, fmt, *args):  # quiet: the command prints the address once
            pass

        def _target(self) -> Path | None:
            path = urllib.parse.urlsplit(self.path).path
            if path == media_url or urllib.parse.unquote(path) == MEDIA_PREFIX + media.name:
                return media
            rel = urllib.parse.unquote(path).lstrip("/") or "index.html"
            if "\0" in rel:
                raise _BadRequest("bad path")
            p = (static / rel).resolve()
            if static not in p.parents and p != static:
                return None
            return p if p.is_file() else None

        def _host_ok(self) -> bool:
            """Only the names of this machine's loopback with the served port: a page of another
            site that rebinds its DNS name to 127.0.0.1 sends its own name and is refused."""
            port = self.server.server_address[1]
            host = (self.headers.get("Host") or "").strip().lower()
            return host in {f"127.0.0.1:{port}", f"localhost:{port}"}

        def do_HEAD(self):
            self._answer(body=False)

        def do_GET(self):
            self._answer(body=True)

        def _answer(self, body: bool):
            """Every request gets a status: 400 (bad Host or path), 404, 416, else the file."""
            if not self._host_ok():
                self.send_error(400, "unknown Host (view serves only 127.0.0.1 and localhost)")
                return
            try:
                self._serve(body)
            except (_BadRequest, ValueError) as exc:  # ValueError: a path urllib cannot split
                self.send_error(400, str(exc) if isinstance(exc, _BadRequest) else "bad request")
            except (BrokenPipeError, ConnectionResetError):
                return
            except Exception:  # noqa: BLE001 - the handler thread must answer, not print a traceback
                self.send_error(500, "internal error")

        def _serve(self, body: bool):
            p = self._target()
            if p is None:
                self.send_error(404, "not found")
                return
            try:
                size = p.stat().st_size
            except OSError:
                self.send_error(404, "not found")
                return
            start, end, status = 0, size - 1, 200
            rng = self.headers.get("Range")
            if rng:
                m = _RANGE.match(rng.strip())
                if not m or (not m.group(1) and not m.group(2)) or max(map(len, m.groups())) > 19:
                    self.send_error(416, "unsupported range")
                    return
                if m.group(1):
                    start = int(m.group(1))
                    end = min(int(m.group(2)), size - 1) if m.group(2) else size - 1
                else:  # suffix range: the last N bytes
                    start = max(0, size - int(m.group(2)))
                if start >= size or start > end:
                    self.send_response(416)
                    self.send_header("Content-Range", f"bytes */{size}")
                    self.send_header("Content-Length", "0")
                    self.end_headers()
                    return
                status = 206
            self.send_response(status)
            self.send_header("Content-Type", _TYPES.get(p.suffix, mimetypes.guess_type(p.name)[0]
                                                         or "application/octet-stream"))
            self.send_header("Content-Length", str(end - start + 1))
            self.send_header("Accept-Ranges", "bytes")
            self.send_header("Cache-Control", "no-cache")
            if status == 206:
                self.send_header("Content-Range", f"bytes {start}-{end}/{size}")
            self.end_headers()
            if not body:
                return
            slow = rate is not None and p == media
            step = max(1024, int(rate / 20)) if slow else 1 << 16
            with open(p, "rb") as fh:
                fh.seek(start)
                left = end - start + 1
                while left > 0:
                    if slow:
                        time.sleep(step / rate)
                    chunk = fh.read(min(step, left))
                    if not chunk:
                        break
                    try:
                        self.wfile.write(chunk)
                        if slow:
                            self.wfile.flush()
                    except (BrokenPipeError, ConnectionResetError):
                        return
                    left -= len(chunk)

    return Handler, media_url


def serve(path, port: int = 0, host: str = "127.0.0.1", rate: float | None = None):
    """Start the server in a daemon thread; returns (server, page URL). port 0 picks a free one;
    rate limits the file's bytes per second (see `make_handler`)."""
    media = Path(path)
    if not media.is_file():
        raise SkingimError(f"{path}: no such file")
    from skingim.container import MAGIC

    # the player plays only .sgim: an input of another kind (an .npz, a mesh) is refused here; a file
    # named .sgim is served as it is, and the player names what is wrong with it
    with open(media, "rb") as fh:
        if fh.read(len(MAGIC)) != MAGIC and media.suffix.lower() != ".sgim":
            raise SkingimError(f"{path}: not a .sgim file (the player plays only .sgim; make one with "
                               f"`skingim encode {path} -o OUT.sgim`)")
    if rate is not None and not rate > 0:
        raise SkingimError(f"--throttle must be positive, got {rate}")
    handler, media_url = make_handler(player_dir(), media.resolve(), rate)
    try:
        server = http.server.ThreadingHTTPServer((host, int(port)), handler)
    except OSError as exc:
        raise SkingimError(f"cannot listen on {host}:{port}: {exc.strerror}") from None
    server.daemon_threads = True
    threading.Thread(target=server.serve_forever, daemon=True).start()
    url = f"http://{host}:{server.server_address[1]}/?file={urllib.parse.quote(media_url)}"
    return server, url


def register(sub) -> None:
    p = sub.add_parser("view", help="play a .sgim file in the browser (WebGL2 player on localhost)",
                       description="Serve the browser player and FILE on 127.0.0.1 and open it.")
    p.add_argument("input", help=".sgim file")
    p.add_argument("--port", type=int, default=8765, help="port (default 8765; 0 picks a free one)")
    p.add_argument("--no-browser", action="store_true", help="only print the address (servers, CI)")
    p.add_argument("--throttle", type=float, default=None, metavar="KBPS",
                   help="serve the file at this many kB/s (to watch the player start while it streams)")
    p.set_defaults(func=run)


def run(args) -> None:
    import sys

    server, url = serve(args.input, args.port,
                        rate=None if args.throttle is None else args.throttle * 1000.0)
    sys.stdout.write(f"skingim view: playing {args.input} at {url} (Ctrl-C stops)\n")
    sys.stdout.flush()
    if not args.no_browser:
        import webbrowser

        webbrowser.open(url)
    try:
        while True:
            time.sleep(3600)
    except KeyboardInterrupt:
        sys.stderr.write("skingim view: stopped\n")
    finally:
        server.shutdown()
        server.server_close()
