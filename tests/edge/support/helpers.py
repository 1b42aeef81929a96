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
