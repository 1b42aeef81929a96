"""Replicas on one PostgreSQL: predictions for a cell another replica owns are sent on to it
(docs/scaling.md, "Replicas"), so an edge may post to any replica behind one address.

Each replica stores where it takes requests (``cloud_replicas``: its lease owner id and
``advertise_url``); ``cell_leases`` names each cell's newest owner. A batch the engine refused
because some of its cells are owned elsewhere is split by owner: this replica's part goes to
its own engine, each other part is posted to its owner with the caller's own bearer token
(every replica reads the same tokens file) and the header ``X-HRC-Forwarded-By``. A request
that was forwarded once is never forwarded again (no loops while ownership moves). The
replies are merged into one; if any part fails, the whole request gets 503 and the edge
retries it (ingestion is idempotent by prediction id, so the parts that did land count as
duplicates then).
"""

from __future__ import annotations

import asyncio
import logging
import ssl
from datetime import UTC, datetime
from pathlib import Path
from typing import cast

import httpx
from sqlalchemy import delete, insert, select

from cloud.errors import ForwardRefused, NotOwnerError, StoreError
from cloud.metrics import Metrics
from cloud.store import Store, cell_leases, cloud_replicas
from shared.messages import IngestReply, PredictionBatch

__all__ = ["FORWARDED_BY", "Forwarder", "register_replica"]

log = logging.getLogger(__name__)

#: The header a forwarded request carries: the forwarding replica's owner id.
FORWARDED_BY = "X-HRC-Forwarded-By"


def register_replica(store: Store, owner: str, url: str) -> None:
    """Store where this replica (lease owner ``owner``) takes forwarded requests."""
    with store.transaction() as conn:
        conn.execute(delete(cloud_replicas).where(cloud_replicas.c.owner == owner))
        conn.execute(
            insert(cloud_replicas), [{"owner": owner, "url": url, "started_at": datetime.now(UTC)}]
        )


class Forwarder:
    """Sends parts of batches on to their cells' owners. ``ca_file``: the CA that signed the
    other replicas' HTTPS certificates (default: the system's trust store); ``tls_name``:
    the name their certificates carry, when they are reached by address (pods)."""

    def __init__(
        self,
        store: Store,
        owner: str,
        metrics: Metrics,
        timeout: float,
        ca_file: Path | None = None,
        tls_name: str | None = None,
    ) -> None:
        self._store = store
        # (TLS SNI and the certificate check use this name instead of the URL's host)
        self._extensions = {"sni_hostname": tls_name} if tls_name else {}
        self.owner = owner
        self._metrics = metrics
        verify: ssl.SSLContext | bool = True
        if ca_file is not None:
            verify = ssl.create_default_context(cafile=str(ca_file))
        self._client = httpx.AsyncClient(timeout=timeout, verify=verify)

    async def aclose(self) -> None:
        await self._client.aclose()

    def owners(self, cells: list[str]) -> dict[str, str | None]:
        """Each cell's owner's URL (None: no replica registered for its owner). Blocking."""
        c, r = cell_leases.c, cloud_replicas.c
        q = (
            select(c.cell_id, r.url)
            .select_from(cell_leases.outerjoin(cloud_replicas, c.owner == r.owner))
            .where(c.cell_id.in_(cells))
        )
        with self._store.reading("finding the cells' owners") as conn:
            found = dict(conn.execute(q).all())
        return {cell: found.get(cell) for cell in cells}

    async def forward(
        self, batch: PredictionBatch, refused: NotOwnerError, authorization: str, local
    ) -> IngestReply:
        """``batch`` split by owner: ``local(sub_batch)`` (awaitable) ingests this replica's
        part, the rest is posted to the owners. Raises ``NotOwnerError`` (503) when a part
        cannot be delivered."""
        contested = set(refused.cells)
        try:
            urls = await asyncio.to_thread(self.owners, sorted(contested))
        except StoreError:
            self._metrics.forwarded.labels("failed").inc()
            raise refused from None
        if any(u is None for u in urls.values()):
            self._metrics.forwarded.labels("failed").inc()
            raise refused
        parts: dict[str | None, list] = {}
        for p in batch.predictions:
            parts.setdefault(urls.get(p.cell_id), []).append(p)
        calls = []
        for url, preds in parts.items():
            sub = batch.model_copy(update={"predictions": preds})
            calls.append(local(sub) if url is None else self._post(url, sub, authorization))
        replies = await asyncio.gather(*calls, return_exceptions=True)
        for reply in replies:
            if isinstance(reply, BaseException):
                raise reply
        ok = cast("list[IngestReply]", replies)  # any exception was raised above
        return IngestReply(
            accepted=sum(r.accepted for r in ok),
            duplicates=sum(r.duplicates for r in ok),
            late=sum(r.late for r in ok),
            old=sum(r.old for r in ok),
            instructions=[i for r in ok for i in r.instructions],
        )

    async def _post(self, url: str, batch: PredictionBatch, authorization: str) -> IngestReply:
        try:
            resp = await self._client.post(
                f"{url.rstrip('/')}/v1/predictions",
                content=batch.model_dump_json(),
                headers={
                    "Authorization": authorization,
                    "Content-Type": "application/json",
                    FORWARDED_BY: self.owner,
                },
                extensions=self._extensions,
            )
        except httpx.HTTPError as exc:
            self._metrics.forwarded.labels("failed").inc()
            log.warning("forward: %s unreachable: %s", url, exc)
            raise NotOwnerError(sorted({p.cell_id for p in batch.predictions})) from None
        if resp.status_code == 200:
            self._metrics.forwarded.labels("ok").inc()
            return IngestReply.model_validate_json(resp.content)
        if 400 <= resp.status_code < 500:
            self._metrics.forwarded.labels("refused").inc()
            raise ForwardRefused(resp.status_code, resp.content, resp.headers.get("content-type"))
        self._metrics.forwarded.labels("failed").inc()
        raise NotOwnerError(sorted({p.cell_id for p in batch.predictions}))
