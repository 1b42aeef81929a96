"""The uplink against a real HTTP server: order, outages, restarts, refused predictions."""

from __future__ import annotations

from datetime import UTC, datetime

import pytest
from hypothesis import given
from hypothesis import strategies as st

from edge.delivery.spool import Spool
from edge.delivery.uplink import Uplink, UplinkConfig, backoff_delay
from edge.metrics import EdgeMetrics
from tests.edge.support.cloud_stub import CloudStub
from tests.edge.support.helpers import (
    fill_spool_disk,
    free_spool_disk,
    prediction,
    wait_until,
)


@pytest.fixture
def cloud():
    stub = CloudStub()
    yield stub
    stub.stop()


def _uplink(cloud: CloudStub, spool_dir, *, token: str | None = None, **kw) -> Uplink:
    config = UplinkConfig(
        cloud_url=cloud.url,
        token=token or cloud.token,
        backoff_base_s=0.02,
        backoff_max_s=0.2,
        timeout_s=2.0,
        **kw,
    )
    return Uplink(config, Spool(spool_dir), EdgeMetrics())


def _value(metrics: EdgeMetrics, name: str, **labels: str) -> float:
    return metrics.registry.get_sample_value(name, labels) or 0.0


def test_predictions_reach_the_cloud_in_order_and_in_batches(cloud, tmp_path):
    up = _uplink(cloud, tmp_path, linger_s=0.05)
    for i in range(50):
        up.put(prediction(i))
    up.start()
    wait_until(lambda: len(cloud.received) == 50, what="50 predictions")
    assert cloud.ids() == [prediction(i).id for i in range(50)]
    assert max(cloud.batches) > 1
    wait_until(lambda: up.spool.depth == 0, what="empty spool")
    wait_until(lambda: _value(up.metrics, "hrc_edge_uplink_sent_total") == 50, what="the count")
    up.stop()


def test_every_post_says_when_the_edge_sent_it_so_the_cloud_can_map_its_clock(cloud, tmp_path):
    up = _uplink(cloud, tmp_path)
    up.start()
    before = datetime.now(UTC)
    for i in range(3):
        up.put(prediction(i))
        wait_until(lambda i=i: len(cloud.received) == i + 1, what=f"prediction {i}")
    up.stop()
    assert len(cloud.sent_at) >= 1
    assert all(s is not None and before <= s <= datetime.now(UTC) for s in cloud.sent_at)


def test_nothing_is_lost_and_order_is_kept_while_the_cloud_is_down(cloud, tmp_path):
    up = _uplink(cloud, tmp_path)
    up.start()
    up.put(prediction(0))
    wait_until(lambda: len(cloud.received) == 1, what="the first prediction")
    cloud.stop()
    for i in range(1, 40):
        up.put(prediction(i))
    wait_until(lambda: up.spool.depth == 39, what="39 spooled")
    wait_until(
        lambda: _value(up.metrics, "hrc_edge_uplink_errors_total", kind="network") >= 2,
        what="failed attempts while the cloud is down",
    )
    cloud.start()
    wait_until(lambda: len(cloud.received) == 40, what="all 40 after recovery")
    assert cloud.ids() == [prediction(i).id for i in range(40)]
    up.stop()


def test_server_errors_are_retried_until_the_cloud_accepts(cloud, tmp_path):
    cloud.status_override = 503
    up = _uplink(cloud, tmp_path)
    up.start()
    for i in range(5):
        up.put(prediction(i))
    wait_until(lambda: cloud.statuses.count(503) >= 3, what="three 503 answers")
    assert cloud.received == []
    cloud.status_override = None
    wait_until(lambda: len(cloud.received) == 5, what="delivery after the 503s")
    assert cloud.ids() == [prediction(i).id for i in range(5)]
    assert _value(up.metrics, "hrc_edge_uplink_errors_total", kind="http_5xx") >= 3
    up.stop()


def _backlog(cloud: CloudStub, spool_dir, n: int) -> None:
    """An earlier run that never reached the cloud: ``n`` predictions left on disk."""
    cloud.stop()
    first = _uplink(cloud, spool_dir)
    first.start()
    for i in range(n):
        first.put(prediction(i))
    first.stop()  # the cloud never answered: everything must be on disk now
    cloud.start()


def test_a_restarted_edge_replays_its_spool_in_order(cloud, tmp_path):
    _backlog(cloud, tmp_path, 25)
    second = _uplink(cloud, tmp_path)
    assert second.spool.depth == 25
    second.start()
    wait_until(lambda: len(cloud.received) == 25, what="the replayed spool")
    assert cloud.ids() == [prediction(i).id for i in range(25)]
    second.stop()


def test_a_refused_prediction_is_parked_and_the_others_are_delivered(cloud, tmp_path):
    cloud.reject_ids = {prediction(3).id}
    up = _uplink(cloud, tmp_path, linger_s=0.1)
    for i in range(8):
        up.put(prediction(i))
    up.start()
    wait_until(lambda: len(cloud.received) == 7, what="the seven good predictions")
    assert cloud.ids() == [prediction(i).id for i in range(8) if i != 3]
    wait_until(lambda: up.spool.depth == 0, what="empty spool")
    assert [p[:2] for p in up.spool.parked()] == [(prediction(3).id, 422)]
    wait_until(lambda: _value(up.metrics, "hrc_edge_predictions_parked_total", status="422"))
    assert _value(up.metrics, "hrc_edge_predictions_parked_total", status="422") == 1
    up.stop()


def test_a_wrong_token_keeps_predictions_spooled_instead_of_parking_them(cloud, tmp_path):
    up = _uplink(cloud, tmp_path, token="wrong")
    up.start()
    for i in range(3):
        up.put(prediction(i))
    wait_until(lambda: cloud.statuses.count(401) >= 2, what="two 401 answers")
    assert up.spool.parked() == []
    up.stop()
    fixed = _uplink(cloud, tmp_path)
    assert fixed.spool.depth == 3
    fixed.start()
    wait_until(lambda: len(cloud.received) == 3, what="delivery with the right token")
    fixed.stop()


def test_put_never_blocks_and_drops_the_oldest_when_the_handoff_is_full(cloud, tmp_path):
    up = _uplink(cloud, tmp_path, handoff_max=3)  # not started: nothing drains the handoff
    results = [up.put(prediction(i)) for i in range(5)]
    assert results == [True, True, True, False, False]
    assert up.handoff_dropped == 2
    assert _value(up.metrics, "hrc_edge_uplink_handoff_dropped_total") == 2
    up.start()
    wait_until(lambda: len(cloud.received) == 3, what="the three newest")
    assert cloud.ids() == [prediction(i).id for i in (2, 3, 4)]
    up.stop()


def test_a_repeated_id_after_a_lost_reply_counts_as_duplicate(cloud, tmp_path):
    up = _uplink(cloud, tmp_path)
    up.start()
    up.put(prediction(0))
    wait_until(lambda: len(cloud.received) == 1)
    up.put(prediction(0))  # e.g. the spool was replayed after the reply was lost
    wait_until(lambda: _value(up.metrics, "hrc_edge_uplink_duplicates_total") == 1)
    assert len(cloud.received) == 1
    up.stop()


@given(
    failures=st.integers(min_value=1, max_value=100),
    base=st.floats(min_value=0.001, max_value=5),
    cap=st.floats(min_value=5, max_value=60),
)
def test_backoff_is_full_jitter_below_the_exponential_cap(failures, base, cap):
    ceiling = min(cap, base * 2 ** min(failures - 1, 30))
    assert backoff_delay(failures, base, cap, rng=lambda lo, hi: hi) == pytest.approx(ceiling)
    assert backoff_delay(failures, base, cap, rng=lambda lo, hi: lo) == 0.0
    assert 0.0 <= backoff_delay(failures, base, cap) <= ceiling


def test_a_full_spool_disk_loses_nothing_the_cloud_can_take_and_is_reported(cloud, tmp_path):
    up = _uplink(cloud, tmp_path)
    fill_spool_disk(up.spool)
    up.start()
    bulky = [
        prediction(i).model_copy(update={"id": f"e1:1:cam-1:{i}:" + "x" * 100}) for i in range(60)
    ]
    for p in bulky:
        up.put(p)
    wait_until(lambda: len(cloud.received) == 60, what="60 predictions, straight from memory")
    assert cloud.ids() == [p.id for p in bulky]
    assert _value(up.metrics, "hrc_edge_spool_errors_total", kind="disk_full") >= 1
    assert up.spool_error is not None and "disk_full" in up.spool_error
    free_spool_disk(up.spool)  # space again
    up.put(prediction(100))
    wait_until(lambda: up.spool_error is None, what="the spool working again")
    wait_until(lambda: len(cloud.received) == 61, what="the next prediction")
    up.stop()


def test_with_the_spool_failing_and_the_cloud_down_predictions_wait_in_memory(cloud, tmp_path):
    cloud.stop()
    up = _uplink(cloud, tmp_path)
    fill_spool_disk(up.spool)
    up.start()
    bulky = [
        prediction(i).model_copy(update={"id": f"e1:1:cam-1:{i}:" + "x" * 100}) for i in range(40)
    ]
    for p in bulky:
        up.put(p)
    wait_until(
        lambda: _value(up.metrics, "hrc_edge_uplink_errors_total", kind="network") >= 2,
        what="failed attempts",
    )
    assert up.pending >= 40  # none left the handoff: the commit never succeeded
    cloud.start()
    wait_until(lambda: len(cloud.received) == 40, what="all 40 after recovery")
    assert sorted(cloud.ids()) == sorted(p.id for p in bulky)
    up.stop()


def test_live_predictions_go_before_the_backlog_which_drains_oldest_first(cloud, tmp_path):
    _backlog(cloud, tmp_path, 30)
    second = _uplink(cloud, tmp_path, batch=10, live_s=60.0)
    second.put(prediction(1000))  # live: handed over before the thread starts
    second.start()
    wait_until(lambda: len(cloud.received) == 31, what="live + backlog")
    ids = cloud.ids()
    assert ids[0] == prediction(1000).id
    assert ids[1:] == [prediction(i).id for i in range(30)]
    second.stop()
