"""Physical contacts: each class has DESIGN.md section 11's signature in the recorded
telemetry, and the labels mark exactly the contacts the simulation had."""

from __future__ import annotations

import numpy as np

from edge.twin.labels import CONTACT_RELEASE_S
from shared.vocab import ContactType

#: No-contact |tau_ext| bound of the observer (tests/edge/twin/test_robot.py).
QUIET = 1.0


def _events(recording):
    return [e for e in recording.contacts if e["end"] is not None]


def test_all_four_contact_classes_occur(contact_recording):
    kinds = {e["contact"] for e in _events(contact_recording)}
    assert kinds == {c.value for c in ContactType} - {"no_contact"}


def test_incidental_contacts_are_short_peaks_and_intentional_ones_are_held(contact_recording):
    # Most (two in three here), not all: a robot that follows through can hit a retreating
    # hand a second time, a longer press (docs/twin.md: the twin has no collision reflex).
    tel = contact_recording.telemetry()
    t, magnitude = tel["t"], np.abs(tel["tau_ext"]).max(axis=1)
    speed = np.abs(tel["dq"]).max(axis=1)
    short, held, peaks = [], [], []
    for e in _events(contact_recording):
        during = (t >= e["onset"]) & (t <= e["end"] + 0.05)
        peak = magnitude[during].max()
        above_half = (magnitude[during] > peak / 2).sum() / 200  # seconds
        around = (t > e["onset"] - 0.3) & (t <= e["onset"] + 0.1)
        before = (t > e["onset"] - 0.1) & (t <= e["onset"])
        peaks.append(peak)
        if e["contact"].startswith("incidental"):
            assert speed[around].max() > 0.1, e  # hit while the robot moves
            short.append(above_half <= 0.15)  # a short high peak (150 ms at most)
        else:
            assert speed[before].max() < 0.6, e  # the robot was slowed
            held.append(e["end"] - e["onset"] >= 0.3)  # a push is held
    assert np.mean(short) >= 2 / 3 and np.mean(held) >= 2 / 3, (short, held)
    # light touches like a real Panda's recorded taps (1.2-1.4 N m) as well as hard hits
    assert min(peaks) < 1.5 and max(peaks) > 5.0, peaks


def test_batch_labels_follow_the_contact_events_with_their_exact_onsets(contact_recording):
    events = _events(contact_recording)
    for label in contact_recording.labels:
        inside = [e for e in events
                  if e["onset"] <= label.t <= e["end"] + CONTACT_RELEASE_S + 1e-9]  # fmt: skip
        if label.contact is ContactType.NO_CONTACT:
            assert label.contact_onset is None
            assert not [e for e in inside if e["onset"] <= label.t < e["end"]], label
        else:
            (event,) = [e for e in inside if e["onset"] == label.contact_onset]
            assert event["contact"] == label.contact.value


def test_away_from_contacts_tau_ext_stays_under_the_no_contact_bound(contact_recording):
    tel = contact_recording.telemetry()
    t, magnitude = tel["t"], np.abs(tel["tau_ext"]).max(axis=1)
    quiet = t > 0.3
    for e in contact_recording.contacts:
        quiet &= ~((t > e["onset"] - 0.05) & (t < (e["end"] or t[-1]) + 0.6))
    assert quiet.sum() > 2000  # most of the recording
    assert magnitude[quiet].max() < QUIET
