"""Contact: ring buffer, the model every stride samples, P2 eq. (1) beside it."""

from __future__ import annotations

import time

import numpy as np
import pytest

from edge.inference.models import ModelSet
from edge.metrics import EdgeMetrics
from edge.pipeline.contact import ContactMonitor, RobotBuffer
from edge.settings import DEFAULT_CONTACT_THRESHOLDS
from shared.vocab import ContactType
from shared.wire import JointSamples
from tests.edge.support.onnx_models import write_model_dir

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
        std=models.shapes.contact.std,
        thresholds=list(DEFAULT_CONTACT_THRESHOLDS),
        window=200,
        stride=10,
        capacity=kw.pop("capacity", 1000),
        max_age_s=kw.pop("max_age_s", 5.0),
        metrics=EdgeMetrics(),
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
    estimate, threshold = mon.latest("c1")
    assert estimate.label == ContactType.NO_CONTACT
    assert threshold is True


def test_the_manifest_normalisation_is_applied_before_the_model(models):
    shifted = monitor(models, mean=np.full(28, -2.0, np.float32))
    shifted.on_samples("c1", "r1", samples(200, value=-1.0))
    shifted.run_due()
    # (-1 - -2) / 1 = +1: the test graph's last class; unnormalised it would be no_contact.
    assert shifted.latest("c1")[0].label == ContactType.INCIDENTAL_LINK6


def test_a_stale_or_missing_result_reports_nothing_rather_than_no_contact(models):
    mon = monitor(models, max_age_s=0.0001)
    assert mon.latest("c1") == (None, None)
    mon.on_samples("c1", "r1", samples(200))
    mon.run_due()
    time.sleep(0.001)  # older than max_age_s: the only way to age a result
    assert mon.latest("c1") == (None, None)


def test_a_contact_on_one_robot_of_the_cell_wins_over_no_contact_on_another(models):
    mon = monitor(models)
    mon.on_samples("c1", "calm", samples(200, value=-1.0))
    mon.on_samples("c1", "touched", samples(200, value=1.0))
    mon.on_samples("c2", "other", samples(200, value=-1.0))
    mon.run_due()
    assert mon.latest("c1")[0].label == ContactType.INCIDENTAL_LINK6
    assert mon.latest("c2")[0].label == ContactType.NO_CONTACT


def test_a_batch_older_than_the_last_sample_is_dropped_and_counted(models):
    mon = monitor(models)
    mon.on_samples("c1", "r1", samples(10, t0=1000))
    mon.on_samples("c1", "r1", samples(10, t0=999))
    dropped = mon.metrics.registry.get_sample_value(
        "hrc_edge_telemetry_dropped_total", {"reason": "out_of_order"}
    )
    assert dropped == 1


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
