"""The edge's live view, ``/live`` on the edge's HTTP port (``docs/live.md``).

What an integrator needs to see why the edge predicts what it does: per camera the newest
frame with the skeleton drawn, the person crop, the frames Algorithm 1 picked at the last
tick and the labels with every class's confidence; per robot the last seconds of
``tau_ext`` per joint and the contact decisions.

- ``state``: the page's JSON, built from references the pipeline holds anyway
  (``edge.pipeline.live``, the ingest histories, the contact ring buffers).
- ``images``: the pictures, decoded, drawn and JPEG-encoded only when a viewer asks, on the
  viewer's thread, at most ``renders`` at a time, kept in a small in-memory cache.
- ``routes``: the HTTP side: off unless enabled, loopback clients only by default, no
  caching by the browser, the page's own files (no CDN).

Operators' images are personal data: nothing here writes to disk, and nothing of it reaches
the uplink (the cloud gets predictions only).
"""

from edge.service.live.images import LiveImages
from edge.service.live.routes import LiveRoutes
from edge.service.live.state import LiveState

__all__ = ["LiveImages", "LiveRoutes", "LiveState"]
