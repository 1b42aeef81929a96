"""Small helpers of the runtime tests: polling with a deadline, test predictions, publishers."""

from __future__ import annotations

from datetime import UTC, datetime

import zenoh

from shared.messages import Prediction
from tests.polling import wait_until


def prediction(i: int, *, camera: str = "cam-1") -> Prediction:
    return Prediction(
        id=f"e1:1:{camera}:{i}",
        cell_id="cell-1",
        camera_id=camera,
        edge_id="e1",
        captured_at=datetime.now(UTC),
        models=[],  # only rules spoke (no labels): provenance named, and empty
    )


class MatchedPublishers:
    """One BLOCK publisher per key on ``session``, each used only once a subscriber matches
    it (so the first message of a test is not lost to a subscription still being declared)."""

    def __init__(self, session: zenoh.Session, who: str = "a subscriber") -> None:
        self._session = session
        self._who = who
        self._pubs: dict[str, zenoh.Publisher] = {}

    def put(self, key: str, payload: bytes) -> None:
        pub = self._pubs.get(key)
        if pub is None:
            pub = self._session.declare_publisher(
                key, congestion_control=zenoh.CongestionControl.BLOCK
            )
            wait_until(lambda: pub.matching_status.matching, what=f"{self._who} on {key}")
            self._pubs[key] = pub
        pub.put(payload)


def fill_spool_disk(spool) -> None:
    """Make the spool's disk full for real (SQLITE_FULL on the next write): the database may
    not grow beyond its pages, and a filler table takes the free space left in them."""
    import sqlite3

    db = spool._db
    db.execute("CREATE TABLE IF NOT EXISTS filler (b BLOB)")
    pages = db.execute("PRAGMA page_count").fetchone()[0]
    db.execute(f"PRAGMA max_page_count={pages}")
    for size in (4096, 512, 64, 8, 1):
        try:
            while True:
                db.execute("INSERT INTO filler VALUES (?)", (b"x" * size,))
        except sqlite3.OperationalError:
            continue


def free_spool_disk(spool) -> None:
    spool._db.execute("PRAGMA max_page_count=1073741823")
    spool._db.execute("DROP TABLE IF EXISTS filler")
