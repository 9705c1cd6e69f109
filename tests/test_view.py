"""`skingim view`'s server answered with real HTTP requests: every request gets a status, only the
loopback names with the served port are accepted as Host (no DNS rebinding), ranges are checked."""

from __future__ import annotations

import socket

import pytest
from skingim.commands.view import serve


@pytest.fixture
def server(tmp_path):
    media = tmp_path / "clip.sgim"
    media.write_bytes(bytes(range(256)) * 4)
    srv, url = serve(media, port=0)
    yield srv.server_address[1], url
    srv.shutdown()
    srv.server_close()


def _request(port: int, target: str, headers: dict | None = None,
             host: str | None = "default") -> tuple[int, bytes]:
    """Send one raw HTTP/1.1 request; (status, body)."""
    lines = [f"GET {target} HTTP/1.1"]
    if host == "default":
        host = f"127.0.0.1:{port}"
    if host is not None:
        lines.append(f"Host: {host}")
    lines += [f"{k}: {v}" for k, v in (headers or {}).items()] + ["Connection: close", "", ""]
    with socket.create_connection(("127.0.0.1", port), timeout=10) as s:
        s.sendall("\r\n".join(lines).encode("latin-1"))
        data = b""
        while chunk := s.recv(65536):
            data += chunk
    assert data, f"no answer to {target}"  # the connection was dropped
    head, _, body = data.partition(b"\r\n\r\n")
    return int(head.split(b" ", 2)[1]), body


def test_every_request_gets_a_status(server, capfd):
    port, url = server
    media = "/media/clip.sgim"
    assert _request(port, "/")[0] == 200  # the player's page
    status, body = _request(port, media)
    assert status == 200 and body == bytes(range(256)) * 4
    status, body = _request(port, media, {"Range": "bytes=10-19"})
    assert status == 206 and body == bytes(range(10, 20))
    assert _request(port, "/%00")[0] == 400
    assert _request(port, "/a%00b.js")[0] == 400
    assert _request(port, "/../../etc/passwd")[0] == 404
    assert _request(port, "/nothing-here.js")[0] == 404
    assert _request(port, media, {"Range": "bytes=" + "9" * 5000 + "-"})[0] == 416
    assert _request(port, media, {"Range": "bytes=-" + "1" * 5000})[0] == 416
    assert _request(port, media, {"Range": "bytes=0-" + "7" * 5000})[0] == 416
    assert _request(port, media, {"Range": "bytes=5000-6000"})[0] == 416
    assert _request(port, media, {"Range": "lines=1-2"})[0] == 416
    assert _request(port, "http://[::1/x")[0] in (400, 404)
    assert "Traceback" not in capfd.readouterr().err  # no exception in a handler thread
    assert _request(port, media)[0] == 200  # still serving


def test_only_loopback_hosts_with_the_port(server):
    port, _ = server
    media = "/media/clip.sgim"
    assert _request(port, media, host=f"localhost:{port}")[0] == 200
    assert _request(port, media, host=f"LOCALHOST:{port}")[0] == 200
    for host in ("evil.example:%d" % port, "evil.example", "127.0.0.1", f"127.0.0.1:{port + 1}",
                 f"localhost.evil.example:{port}", "", None):
        status, body = _request(port, media, host=host)
        assert status == 400, host
        assert bytes(range(256)) not in body
