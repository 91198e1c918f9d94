"""The viewer's host and port guard: only its own page may drive it.

Any page in the user's browser may open a request to 127.0.0.1, so every request
viser serves (the page's files and the websocket) is first checked by
:meth:`RequestGuard.foreign`: its Host must be a name of this server (a loopback
name when bound to loopback: a DNS-rebound name is not) and a browser's Origin that
same host and port; else a 403 and a stderr line. :meth:`RequestGuard.serving`
puts the check into websockets' ``serve`` while viser starts; :meth:`RequestGuard.probe`
sees that it is there. :func:`check_port` refuses a port another program holds.
"""

from __future__ import annotations

import contextlib
import socket
import sys
import threading

from ..errors import InputError

# Names a page on this machine reaches a loopback-bound viewer by.
LOOPBACK_NAMES = ("127.0.0.1", "localhost", "::1")
# websockets' serve is patched while a viser server starts (one at a time).
_SERVE_PATCH = threading.Lock()


def check_port(host: str, port: int) -> None:
    """Refuse a port another program holds (viser itself would quietly take the next one)."""
    family = socket.AF_INET6 if ":" in host else socket.AF_INET
    with socket.socket(family, socket.SOCK_STREAM) as probe:
        # As the server binds it: a port that only lingers in TIME_WAIT is free.
        probe.setsockopt(socket.SOL_SOCKET, socket.SO_REUSEADDR, 1)
        try:
            probe.bind((host, port))
        except socket.gaierror as exc:
            raise InputError(f"--host {host}: not an address to listen on ({exc.strerror})") from None
        except OSError as exc:
            raise InputError(f"--port {port}: {host}:{port} is in use or not allowed ({exc.strerror}); "
                             "pick another with --port") from None


class RequestGuard:
    """The checks of every request to a server bound to ``host``."""

    def __init__(self, host: str):
        self.host = host
        self.checked = False  # a request went through the check

    def foreign(self, headers) -> str | None:
        """Why a request with these headers is not from the viewer's own page, or
        None. The Host it asked for must be a name of this server (a loopback
        name when bound to loopback: a DNS-rebound name is not), and a browser's
        Origin must be that same host and port."""
        hosts, origins = headers.get_all("Host"), headers.get_all("Origin")
        if len(hosts) != 1 or len(origins) > 1:
            return f"{len(hosts)} Host and {len(origins)} Origin headers"
        host = hosts[0]
        bound = self.host.strip("[]")
        if not _is_wildcard(bound) and _host_name(host) not in {bound, *(LOOPBACK_NAMES if _is_loopback(bound) else ())}:
            return f"Host {host!r} is not this viewer's ({self.host})"
        origin = origins[0] if origins else None
        if origin is not None and origin.rstrip("/") not in (f"http://{host}", f"https://{host}"):
            return f"Origin {origin!r} is not the viewer's own page (http://{host})"
        return None

    def checked_serve(self, serve):
        """websockets' ``serve`` with every request (the page's files and the
        websocket) first checked by :meth:`foreign`: another site's page in the
        user's browser would otherwise drive the viewer and write files."""
        import http

        def checked_serve(*args, process_request=None, **kwargs):
            def process(connection, request):
                self.checked = True
                try:
                    why = self.foreign(request.headers)
                except Exception as exc:  # refused, whatever the headers held
                    why = f"its headers could not be checked ({type(exc).__name__})"
                if why is not None:
                    print(f"deltafield view: refused a request: {why}", file=sys.stderr)
                    return connection.respond(http.HTTPStatus.FORBIDDEN, "deltafield view: only its own page\n")
                if process_request is None:
                    return None
                try:
                    return process_request(connection, request)
                except OSError:  # a path the file system cannot hold (a name over 255 bytes): no such file
                    return connection.respond(http.HTTPStatus.NOT_FOUND, "not found\n")
            return serve(*args, process_request=process, **kwargs)
        return checked_serve

    @contextlib.contextmanager
    def serving(self):
        """While in it, websockets' ``serve`` is :meth:`checked_serve` (start viser's server in it)."""
        import websockets.asyncio.server as ws_server

        with _SERVE_PATCH:
            original = ws_server.serve
            ws_server.serve = self.checked_serve(original)
            try:
                yield
            finally:
                ws_server.serve = original

    def probe(self, port: int) -> bool:
        """One request of our own to ``port``, to see that the check is in viser's path."""
        import urllib.request

        bound = self.host.strip("[]")
        name = ("::1" if ":" in bound else "127.0.0.1") if _is_wildcard(bound) else bound
        with contextlib.suppress(OSError):
            urllib.request.urlopen(f"http://{url_host(name)}:{port}/", timeout=10).read(1)
        return self.checked


def url_host(name: str) -> str:
    """A host as a URL writes it (an IPv6 address in brackets)."""
    name = name.strip("[]")
    return f"[{name}]" if ":" in name else name


def _host_name(host: str) -> str:
    """The name in a Host header (``[::1]:8080`` -> ``::1``, ``a:80`` -> ``a``)."""
    if host.startswith("["):
        return host[1:].split("]", 1)[0]
    return host.rsplit(":", 1)[0] if host.count(":") == 1 else host


def _is_wildcard(name: str) -> bool:
    """An address that listens on every interface (the viewer then takes any Host)."""
    return name in ("0.0.0.0", "::", "")


def _is_loopback(name: str) -> bool:
    import ipaddress

    if name == "localhost":
        return True
    try:
        return ipaddress.ip_address(name).is_loopback
    except ValueError:
        return False
