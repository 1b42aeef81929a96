"""``/live`` on the edge's HTTP port: the page, its files, the state and the pictures.

| path | what |
|---|---|
| ``/live``, ``/live/`` | the page (``static/live.html``) |
| ``/live/static/NAME`` | the page's script and styles (ours, no CDN) |
| ``/live/api/state`` | ``LiveState.state()`` as JSON |
| ``/live/image/KIND?cell=C&camera=K`` | ``LiveImages.picture``: frame, crop, strip, safety |

Access, in this order (each refusal is counted in ``hrc_edge_live_refused_total{reason}``):

1. Off (the default; ``hrc edge --live`` / ``HRC_LIVE=true`` turns it on): 404 saying how to
   turn it on (reason ``off``).
2. A client that is not on this machine (not a loopback address) gets 403 (``remote``),
   whatever address the port is bound to: the metrics port may be opened to a scraper
   without opening the operators' images with it. ``live_allow_remote`` lifts this.
3. A ``Host`` header that does not name this machine gets 403 (``host``): a web page the
   viewer opened elsewhere cannot read the view through DNS rebinding. Lifted with 2.

Every reply says ``Cache-Control: no-store`` (the browser keeps no copy on disk), pages
carry a Content-Security-Policy that allows only this server, no framing.
"""

from __future__ import annotations

import ipaddress
import logging
from importlib import resources

from edge.errors import LiveBusy
from edge.metrics import EdgeMetrics
from edge.service.health import Reply, Request, json_reply
from edge.service.live.images import KINDS, LiveImages
from edge.service.live.state import LiveState
from shared.wire import WireError

__all__ = ["HEADERS", "LiveRoutes", "is_local_host"]

log = logging.getLogger(__name__)

STATIC = resources.files("edge.service.live") / "static"
_TYPES = {
    ".html": "text/html; charset=utf-8",
    ".js": "text/javascript; charset=utf-8",
    ".css": "text/css; charset=utf-8",
}
HEADERS = {
    "Cache-Control": "no-store",
    "X-Content-Type-Options": "nosniff",
    "Referrer-Policy": "no-referrer",
    "X-Frame-Options": "DENY",
}
_PAGE_HEADERS = {
    **HEADERS,
    "Content-Security-Policy": "default-src 'none'; script-src 'self'; style-src 'self'; "
    "img-src 'self' data:; connect-src 'self'; base-uri 'none'; form-action 'none'; "
    "frame-ancestors 'none'",
}
_OFF = "the live view is off; start the edge with --live (HRC_LIVE=true) to turn it on"
_REMOTE = (
    "the live view answers only on the edge's own machine (loopback); "
    "HRC_LIVE_ALLOW_REMOTE=true opens it to other machines"
)


def _is_loopback(address: str) -> bool:
    try:
        ip = ipaddress.ip_address(address.split("%", 1)[0])
    except ValueError:
        return False
    if isinstance(ip, ipaddress.IPv6Address) and ip.ipv4_mapped is not None:
        ip = ip.ipv4_mapped
    return ip.is_loopback


def is_local_host(host: str | None) -> bool:
    """Whether a ``Host`` header names this machine by loopback (``localhost``,
    ``127.x.x.x``, ``[::1]``, with or without a port)."""
    if not host:
        return False
    name = host.strip().lower()
    if name.startswith("["):
        name = name[1 : name.find("]")] if "]" in name else name[1:]
    elif name.count(":") == 1:
        name = name.split(":", 1)[0]
    return name == "localhost" or name.endswith(".localhost") or _is_loopback(name)


class LiveRoutes:
    """The ``routes`` function of ``HealthServer`` for ``/live``; ``state``/``images`` None
    when the view is off."""

    def __init__(
        self,
        state: LiveState | None,
        images: LiveImages | None,
        metrics: EdgeMetrics,
        *,
        allow_remote: bool = False,
    ) -> None:
        self.view = None if state is None or images is None else (state, images)
        self.metrics = metrics
        self.allow_remote = allow_remote
        self._warned: set[str] = set()
        self._files = {p.name: p for p in STATIC.iterdir() if p.name.endswith(tuple(_TYPES))}

    def __call__(self, request: Request) -> Reply | None:
        path = request.path
        if path != "/live" and not path.startswith("/live/"):
            return None
        if self.view is None:
            self.metrics.live_refused.labels(reason="off").inc()
            return json_reply(404, {"detail": _OFF}, HEADERS)
        refused = self._refusal(request)
        if refused is not None:
            return refused
        state, images = self.view
        if path in ("/live", "/live/"):
            return self._file("live.html", "page")
        if path.startswith("/live/static/"):
            return self._file(path.removeprefix("/live/static/"), "static")
        if path == "/live/api/state":
            self.metrics.live_requests.labels(what="state").inc()
            return json_reply(200, state.state(), HEADERS)
        if path.startswith("/live/image/"):
            return self._picture(images, path.removeprefix("/live/image/"), request)
        return json_reply(404, {"detail": f"no such live view path: {path}"}, HEADERS)

    def _refusal(self, request: Request) -> Reply | None:
        if self.allow_remote:
            return None
        if not _is_loopback(request.client):
            self.metrics.live_refused.labels(reason="remote").inc()
            if request.client not in self._warned and len(self._warned) < 256:
                self._warned.add(request.client)  # once per address: a scanner cannot flood
                log.warning("live view refused to %s (not loopback)", request.client)
            return json_reply(403, {"detail": _REMOTE}, HEADERS)
        if not is_local_host(request.host):
            self.metrics.live_refused.labels(reason="host").inc()
            return json_reply(
                403,
                {"detail": f"the Host header {request.host!r} does not name this machine"},
                HEADERS,
            )
        return None

    def _file(self, name: str, what: str) -> Reply:
        file = self._files.get(name)
        if file is None:
            return json_reply(404, {"detail": f"no such file: {name}"}, HEADERS)
        self.metrics.live_requests.labels(what=what).inc()
        content_type = next(t for suffix, t in _TYPES.items() if name.endswith(suffix))
        headers = _PAGE_HEADERS if name.endswith(".html") else HEADERS
        return Reply(200, content_type, file.read_bytes(), headers)

    def _picture(self, images: LiveImages, kind: str, request: Request) -> Reply:
        cell, camera = request.query.get("cell"), request.query.get("camera")
        version = request.query.get("v", "")
        if kind not in KINDS or not cell or not camera or not (version.isdigit() or not version):
            return json_reply(
                422,
                {"detail": f"expected /live/image/{{{'|'.join(KINDS)}}}?cell=C&camera=K[&v=N]"},
                HEADERS,
            )
        self.metrics.live_requests.labels(what="image").inc()
        try:
            data = images.picture(kind, cell, camera, int(version) if version else None)
        except LiveBusy as exc:
            return json_reply(503, {"detail": str(exc)}, {**HEADERS, "Retry-After": "1"})
        except WireError as exc:  # the newest frame's image data is corrupt
            return json_reply(422, {"detail": f"{cell}/{camera}: {exc}"}, HEADERS)
        if data is None:
            return json_reply(404, {"detail": f"no {kind} of {cell}/{camera} yet"}, HEADERS)
        return Reply(200, "image/jpeg", data, HEADERS)
