"""Contact: ring buffer, the model every stride samples, P2 eq. (1) beside it."""

from __future__ import annotations

import time

import numpy as np
import pytest

from edge.inference.models import ModelSet
from edge.metrics import EdgeMetrics
from edge.pipeline.contact import ContactMonitor, ContactReading, RobotBuffer
from edge.settings import DEFAULT_CONTACT_THRESHOLDS
from shared.vocab import ContactType, ContactUnknown
from shared.wire import JointSamples
from tests.edge.support.onnx_models import write_model_dir
from tests.polling import wait_until

THRESHOLDS = np.asarray(DEFAULT_CONTACT_THRESHOLDS, np.float32)


def samples(n: int, *, t0: float = 1000.0, value: float = -1.0, tau_ext=None, seq=0):
    """``n`` samples at 200 Hz; every feature ``value`` except tau_ext when given."""
    t = t0 + np.arange(n) / 200.0
    base = np.full((n, 7), value, np.float32)
    ext = base if tau_ext is None else np.broadcast_to(np.asarray(tau_ext, np.float32), (n, 7))
    return JointSamples(seq=seq, t=t, tau_j=base, tau_ext=ext, q=base, dq=base)


def test_the_ring_buffer_returns_the_last_window_oldest_first_across_the_wrap():
    buf = RobotBuffer(capacity=8, thresholds=THRESHOLDS)
    for i in range(3):
        s = samples(5, t0=1000 + i)
        stamped = JointSamples(
            seq=i, t=s.t, tau_j=np.arange(5 * i, 5 * i + 5, dtype=np.float32)[:, None] * np.ones(7),
            tau_ext=s.tau_ext, q=s.q, dq=s.dq,
        )  # fmt: skip
        buf.append(stamped)
    rows, last_t, _ = buf.take(6)
    assert rows[:, 0].tolist() == [9, 10, 11, 12, 13, 14]
    assert last_t == pytest.approx(1002 + 4 / 200)
    assert buf.take(9)[0] is None  # more than the buffer holds


@pytest.mark.parametrize(
    ("tau_ext", "fires"),
    [
        ([0, 0, 0, 0, 0, 0, 13.9], False),
        ([0, 0, 0, 0, 0, 0, 14.1], True),  # joint 7: epsilon 14 Nm
        ([0, 0, 0, 0, 0, 0, -14.1], True),  # |tau_ext|: either sign
        ([24.9, 24.9, 21.9, 19.9, 18.9, 16.9, 13.9], False),  # every joint just below
        ([0, 0, 0, 0, 19.5, 0, 0], True),
    ],
)
def test_equation_1_fires_when_any_joint_exceeds_its_own_threshold(tau_ext, fires):
    buf = RobotBuffer(capacity=400, thresholds=THRESHOLDS)
    buf.append(samples(200, tau_ext=[0] * 7))
    buf.append(samples(1, t0=2000, tau_ext=tau_ext))
    assert buf.take(200)[2] is fires


@pytest.fixture
def models(tmp_path):
    return ModelSet.load(
        write_model_dir(tmp_path), frames=15, skeleton_frames=50, max_bodies=2, contact_window=200
    )


def monitor(models, **kw) -> ContactMonitor:
    return ContactMonitor(
        models.contact,
        mean=kw.pop("mean", models.shapes.contact.mean),
        std=kw.pop("std", models.shapes.contact.std),
        thresholds=list(DEFAULT_CONTACT_THRESHOLDS),
        window=200,
        stride=10,
        capacity=kw.pop("capacity", 1000),
        max_age_s=kw.pop("max_age_s", 5.0),
        metrics=EdgeMetrics(),
        **kw,
    )


def test_the_model_runs_every_stride_samples_once_w_samples_exist(models):
    mon = monitor(models)
    mon.on_samples("c1", "r1", samples(195))
    assert mon.run_due() == 1
    result = mon.result("c1", "r1")
    assert result.estimate is None  # fewer than W samples: no model result yet
    mon.on_samples("c1", "r1", samples(5, t0=1001))
    assert mon.run_due() == 0  # 5 new samples: not yet a stride
    mon.on_samples("c1", "r1", samples(5, t0=1002))
    assert mon.run_due() == 1
    assert mon.result("c1", "r1").estimate.label == ContactType.NO_CONTACT


def test_threshold_and_model_disagreeing_are_both_reported(models):
    mon = monitor(models)
    # All features -1 (the test model says no_contact) but tau_ext beyond eq. (1)'s epsilon.
    mon.on_samples("c1", "r1", samples(200, tau_ext=[-30] + [-1] * 6))
    mon.run_due()
    reading = mon.latest("c1")
    assert reading.estimate.label == ContactType.NO_CONTACT
    assert reading.threshold is True


def test_the_manifest_normalisation_is_applied_before_the_model(models):
    shifted = monitor(models, mean=np.full(28, -2.0, np.float32))
    shifted.on_samples("c1", "r1", samples(200, value=-1.0))
    shifted.run_due()
    # (-1 - -2) / 1 = +1: the test graph's last class; unnormalised it would be no_contact.
    assert shifted.latest("c1").estimate.label == ContactType.INCIDENTAL_LINK6


def test_a_cell_without_expected_telemetry_reports_nothing_at_all(models):
    assert monitor(models).latest("c1") == ContactReading(None, None, None)


def test_stale_telemetry_is_unknown_stale_never_an_old_no_contact(models):
    mon = monitor(models, max_age_s=0.05)
    mon.on_samples("c1", "r1", samples(200))
    mon.run_due()
    assert mon.latest("c1").estimate.label == ContactType.NO_CONTACT
    time.sleep(0.1)  # older than max_age_s: the only way to age a result
    assert mon.latest("c1") == ContactReading(None, None, ContactUnknown.STALE)


def test_a_contact_on_one_robot_of_the_cell_wins_over_no_contact_on_another(models):
    mon = monitor(models)
    mon.on_samples("c1", "calm", samples(200, value=-1.0))
    mon.on_samples("c1", "touched", samples(200, value=1.0))
    mon.on_samples("c2", "other", samples(200, value=-1.0))
    mon.run_due()
    assert mon.latest("c1").estimate.label == ContactType.INCIDENTAL_LINK6
    assert mon.latest("c2").estimate.label == ContactType.NO_CONTACT


def _metric(mon: ContactMonitor, name: str, **labels: str) -> float:
    return mon.metrics.registry.get_sample_value(name, labels) or 0.0


def test_a_configured_robot_never_heard_is_unknown_missing(models):
    mon = monitor(models, expected=[("c1", "r1")])
    assert mon.latest("c1") == ContactReading(None, None, ContactUnknown.MISSING)
    assert mon.latest("c2") == ContactReading(None, None, None)  # nothing expected there


def test_fewer_than_w_samples_is_unknown_missing_with_equation_1_beside_it(models):
    mon = monitor(models)
    mon.on_samples("c1", "r1", samples(50, tau_ext=[30] * 7))
    mon.run_due()
    assert mon.latest("c1") == ContactReading(None, True, ContactUnknown.MISSING)


def test_a_robot_clock_step_back_resynchronises_instead_of_dropping_forever(models):
    mon = monitor(models)
    mon.on_samples("c1", "r1", samples(200, t0=5000.0))
    mon.run_due()
    assert mon.latest("c1").estimate is not None
    # The robot's clock steps back an hour: its new samples are not dropped forever.
    mon.on_samples("c1", "r1", samples(100, t0=1400.0))
    mon.run_due()
    assert mon.latest("c1") == ContactReading(None, False, ContactUnknown.OUT_OF_ORDER)
    assert _metric(mon, "hrc_edge_telemetry_resyncs_total", robot="r1") == 1
    mon.on_samples("c1", "r1", samples(100, t0=1401.0))
    mon.run_due()
    reading = mon.latest("c1")
    assert reading.unknown is None
    assert reading.estimate.label == ContactType.NO_CONTACT
    assert mon.result("c1", "r1").sample_time == pytest.approx(1401.0 + 99 / 200)


def test_a_small_step_back_that_persists_resynchronises_once_telemetry_would_be_stale(models):
    mon = monitor(models, max_age_s=0.05)
    mon.on_samples("c1", "r1", samples(200, t0=1000.0))
    mon.run_due()
    # 0.5 s back: dropped as out of order (a reordered batch looks the same) ...
    assert not mon.on_samples("c1", "r1", samples(10, t0=1000.5))
    time.sleep(0.1)
    assert mon.latest("c1") == ContactReading(None, None, ContactUnknown.OUT_OF_ORDER)
    # ... until nothing was accepted for max_age: then the new timeline is taken.
    assert mon.on_samples("c1", "r1", samples(10, t0=1000.6))
    assert _metric(mon, "hrc_edge_telemetry_resyncs_total", robot="r1") == 1


def test_a_reordered_batch_is_dropped_and_counted_without_a_resync(models):
    mon = monitor(models)
    mon.on_samples("c1", "r1", samples(200, t0=1000.0))
    assert not mon.on_samples("c1", "r1", samples(10, t0=1000.9))
    assert _metric(mon, "hrc_edge_telemetry_resyncs_total", robot="r1") == 0
    assert _metric(mon, "hrc_edge_telemetry_dropped_total", reason="out_of_order") == 1


def test_a_contact_model_that_raises_gives_unknown_model_failed(models):
    mon = monitor(models)
    mon.window = 100  # the model takes 200 samples: onnxruntime refuses the input
    mon.on_samples("c1", "r1", samples(200))
    mon.run_due()
    assert mon.latest("c1").unknown == ContactUnknown.MODEL_FAILED
    assert _metric(mon, "hrc_edge_tick_errors_total", reason="contact_model") == 1


def test_non_finite_contact_outputs_give_unknown_model_failed_not_a_label(models):
    # A zero std in the manifest's normalisation: infinite inputs, NaN probabilities.
    mon = monitor(models, std=np.zeros(28, np.float32))
    mon.on_samples("c1", "r1", samples(200))
    with np.errstate(divide="ignore", invalid="ignore"):
        mon.run_due()
    assert mon.latest("c1").unknown == ContactUnknown.MODEL_FAILED
    assert mon.latest("c1").estimate is None


def test_unknown_on_one_robot_is_not_hidden_by_no_contact_on_another(models):
    mon = monitor(models, expected=[("c1", "silent")])
    mon.on_samples("c1", "calm", samples(200, value=-1.0))
    mon.run_due()
    assert mon.latest("c1").unknown == ContactUnknown.MISSING
    mon.on_samples("c1", "touched", samples(200, value=1.0))  # incidental: danger anyway
    mon.run_due()
    assert mon.latest("c1").estimate.label == ContactType.INCIDENTAL_LINK6


def test_a_silent_robot_loses_its_slot_but_its_cell_stays_expected(models):
    mon = monitor(models, max_robots=1, expire_after_s=0.05)
    mon.on_samples("c1", "r1", samples(200))
    assert not mon.on_samples("c2", "r2", samples(200))  # no slot left: counted
    assert _metric(mon, "hrc_edge_telemetry_dropped_total", reason="too_many_robots") == 1
    time.sleep(0.1)
    assert mon.expire() == [("c1", "r1")]
    assert mon.latest("c1") == ContactReading(None, None, ContactUnknown.MISSING)
    assert mon.on_samples("c2", "r2", samples(200))


def test_the_contact_thread_survives_an_exception_and_keeps_computing(models, monkeypatch):
    mon = monitor(models)
    take = RobotBuffer.take
    calls = {"n": 0}

    def flaky(self, window):
        calls["n"] += 1
        if calls["n"] == 1:
            raise RuntimeError("a bug in the window code")
        return take(self, window)

    monkeypatch.setattr(RobotBuffer, "take", flaky)
    mon.start()
    try:
        mon.on_samples("c1", "r1", samples(200))
        wait_until(lambda: _metric(mon, "hrc_edge_tick_errors_total", reason="contact_internal"))
        mon.on_samples("c1", "r1", samples(10, t0=1001))
        wait_until(lambda: mon.result("c1", "r1") is not None, what="a contact result")
        assert mon.alive
        assert mon.latest("c1").estimate.label == ContactType.NO_CONTACT
    finally:
        mon.stop()


def test_with_a_live_capture_every_run_is_recorded_with_all_probabilities(models):
    from edge.pipeline.live import LiveCapture

    capture = LiveCapture()
    mon = monitor(models)
    mon.live = capture
    mon.on_samples("c1", "r1", samples(195))
    mon.run_due()  # fewer than W samples: eq. (1) only, no model result
    mon.on_samples("c1", "r1", samples(10, t0=1001, tau_ext=[30] + [-1] * 6))
    mon.run_due()
    first, second = capture.contact("c1", "r1")
    assert first.label is None and first.probs is None and first.threshold is False
    assert second.label == mon.result("c1", "r1").estimate.label.value
    assert len(second.probs) == len(ContactType) and second.threshold is True


def test_recent_tau_ext_is_a_copy_of_the_newest_samples_oldest_first():
    buf = RobotBuffer(capacity=8, thresholds=THRESHOLDS)
    for i in range(3):
        buf.append(samples(5, t0=1000 + i, tau_ext=[float(i)] * 7))
    times, tau = buf.recent_tau_ext(6)
    assert tau[:, 0].tolist() == [1, 2, 2, 2, 2, 2]
    assert times[-1] == pytest.approx(1002 + 4 / 200)
    tau[:] = 99.0  # the caller's copy: the buffer is unchanged
    assert buf.recent_tau_ext(1)[1][0, 0] == 2.0
    assert len(buf.recent_tau_ext(100)[0]) == 8  # never more than it holds
