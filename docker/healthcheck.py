"""Container healthcheck: exit 0 when the service's ``/readyz`` answers 200, else 1.

    python healthcheck.py cloud    # HRC_CLOUD_PORT (8080), https when HRC_CLOUD_TLS_CERTFILE
    python healthcheck.py edge     # HRC_HTTP_PORT (9107)

``/readyz`` is the service's own "working" check (database and engine for the cloud; models,
zenoh, worker threads and uplink backlog for the edge), not "the port answers". The
probe talks to loopback, so it does not verify the cloud's certificate (issued for the
service's public name, not 127.0.0.1). Standard library only: it runs in either image.
"""

from __future__ import annotations

import os
import ssl
import sys
import urllib.request


def readyz_url(kind: str) -> str:
    if kind == "cloud":
        scheme = "https" if os.environ.get("HRC_CLOUD_TLS_CERTFILE") else "http"
        return f"{scheme}://127.0.0.1:{os.environ.get('HRC_CLOUD_PORT', '8080')}/readyz"
    if kind == "edge":
        return f"http://127.0.0.1:{os.environ.get('HRC_HTTP_PORT', '9107')}/readyz"
    raise SystemExit(f"healthcheck: expected cloud or edge, got {kind!r}")


def main(argv: list[str]) -> int:
    url = readyz_url(argv[1] if len(argv) > 1 else "")
    context = None
    if url.startswith("https:"):
        context = ssl.create_default_context()
        context.check_hostname = False
        context.verify_mode = ssl.CERT_NONE
    try:
        with urllib.request.urlopen(url, timeout=3, context=context) as response:
            return 0 if response.status == 200 else 1
    except OSError as exc:  # URLError and HTTPError (503 not ready) are OSErrors
        print(f"healthcheck: {url}: {exc}", file=sys.stderr)
        return 1


if __name__ == "__main__":
    sys.exit(main(sys.argv))
