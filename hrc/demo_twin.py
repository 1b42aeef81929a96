"""The demo's cell: a scripted digital-twin recording, replayed in a loop, and its ground truth.

``ensure_recording`` renders the recording once into ``var/demo/twin/`` with ``hrc twin
record`` in a child process (MuJoCo stays out of the demo process); ``Truth`` reads the
recording's labels channel in the demo process (mcap only) so each printed instruction can
show what really happened at the replayed time. The labels are never published: the replay
(``edge.sources.mcap_replay``) leaves that channel out, and the truth goes only to the
terminal.
"""

from __future__ import annotations

import bisect
import hashlib
import json
import os
import subprocess
import time
from dataclasses import asdict, dataclass, field
from pathlib import Path
from typing import TextIO

from cloud.decide.planner import TABLE_V, Planner
from shared.messages import Instruction
from shared.vocab import COMMUNICATION_ACTIONS, Action, ContactType, RobotPlan, SafetyLevel

__all__ = ["DEMO_TWIN", "Agreement", "DemoTwin", "ReplayClock", "Truth", "ensure_recording"]

#: What the operator does, in order: a production action, then a gesture to the robot, so
#: the ID3 plan (P1 table V) changes - RP2 (A1+A3), RP2 (A2+A3), RP1 (A2+A4), a push,
#: RP1 (A5+A4), RP3 (A5+A3), a hit, RP2 (A1+A3), RP1 (A1+A4). The scenario draws
#: production actions after the script if it ends before the duration.
DEMO_SCRIPT = (
    "part_picking",
    "robot_guiding",
    "bracket_fixing",
    "robot_leaving",
    "push5",  # intentional: the robot slows, the hand presses the forearm
    "station_changing",
    "robot_leaving",
    "robot_guiding",
    "hit6",  # incidental: the robot at full speed meets a waiting hand
    "part_picking",
    "robot_guiding",
    "robot_leaving",
)

#: Seconds of contact history shown as the truth: the contact model's window (W = 200
#: samples at 200 Hz) is 1 s, so a contact is "in view" of the model for about that long.
CONTACT_WINDOW_S = 1.0
_ACTIONS = frozenset(a.value for a in Action)  # P1's five (the labels also hold daily ones)


@dataclass(frozen=True)
class DemoTwin:
    """The demo recording's ``hrc twin record`` arguments. Seed >= 90000 and view 8: a
    held-out operator and camera rig (docs/training.md), never in the models' training set.
    320x180, no depth: what the shipped models were trained on, and the cheapest to render."""

    seed: int = 90100
    view: int = 8
    duration: float = 60.0
    cameras: int = 2
    width: int = 320
    height: int = 180
    scenario: str = "production"
    script: tuple[str, ...] = DEMO_SCRIPT

    def file_name(self) -> str:
        # The name carries the arguments, so a changed script renders a new file.
        digest = hashlib.sha256(json.dumps(asdict(self), sort_keys=True).encode()).hexdigest()
        return f"demo-{self.seed}-{digest[:10]}.mcap"

    def argv(self, out: Path) -> list[str]:
        return [
            "twin",
            "record",
            "--seed",
            str(self.seed),
            "--view",
            str(self.view),
            "--duration",
            str(self.duration),
            "--cameras",
            str(self.cameras),
            "--width",
            str(self.width),
            "--height",
            str(self.height),
            "--no-depth",
            "--scenario",
            self.scenario,
            "--script",
            ",".join(self.script),
            "--out",
            str(out),
        ]


DEMO_TWIN = DemoTwin()
#: Wall seconds the default recording took to render on the 2-core development box while a
#: training job shared it (measured 2026-12-15, docs/demo.md); printed as an expectation.
RENDER_ESTIMATE_S = 120


def ensure_recording(
    var: Path, python: str, out: TextIO, *, twin: DemoTwin = DEMO_TWIN, rebuild: bool = False
) -> tuple[Path | None, str | None]:
    """(the demo recording, None), rendered into ``var/twin/`` when missing; (None, why)
    when it cannot be rendered (no mujoco, no OpenGL): the caller falls back."""
    directory = var / "twin"
    path = directory / twin.file_name()
    if path.is_file() and not rebuild:
        return path, None
    directory.mkdir(parents=True, exist_ok=True)
    print(
        f"hrc demo: rendering the demo's twin recording into {path} (first run, once): "
        f"{twin.duration:.0f} s of a scripted cell, {twin.cameras} cameras at "
        f"{twin.width}x{twin.height} + robot telemetry; about {RENDER_ESTIMATE_S} s on a "
        "2-core box ...",
        file=out,
        flush=True,
    )
    partial = path.with_suffix(".partial")
    env = dict(os.environ)
    env.setdefault("MUJOCO_GL", "egl")  # headless; edge.twin picks osmesa where egl is missing
    began = time.monotonic()
    result = subprocess.run(
        [python, "-m", "hrc", *twin.argv(partial)],
        capture_output=True,
        text=True,
        check=False,
        env=env,
    )
    if result.returncode != 0 or not partial.is_file():
        partial.unlink(missing_ok=True)
        lines = (result.stderr or result.stdout).strip().splitlines()
        return None, (lines[-1] if lines else f"hrc twin record exited {result.returncode}")
    partial.rename(path)  # complete files only: an interrupted render starts again
    print(f"hrc demo: rendered in {time.monotonic() - began:.0f} s", file=out, flush=True)
    return path, None


@dataclass(frozen=True)
class ReplayClock:
    """Where ``hrc sim replay --loop`` is in its recording: it starts pass k at
    ``t0 + k * period`` (its ``HRC_SIM_T0`` and ``HRC_SIM_PERIOD`` lines). Approximate by
    the replay's publishing lag (milliseconds unless the box is overloaded)."""

    t0: float
    period: float

    def position(self, now: float) -> float:
        return (now - self.t0) % self.period


@dataclass(frozen=True)
class TruthNow:
    """The recording's labels at one replayed time."""

    at: float
    action: str | None
    plan: RobotPlan | None
    safety: dict[str, str | None]
    contact: ContactType
    contact_ago: float | None  # seconds since the contact shown ended (None: ongoing/none)

    def text(self) -> str:
        cams = " ".join(f"{cam}={s or '-'}" for cam, s in sorted(self.safety.items()))
        contact = self.contact.value
        if self.contact_ago is not None:
            contact += f" ({self.contact_ago:.1f} s ago)"
        plan = self.plan.value if self.plan else "-"
        return (
            f"truth t={self.at:.1f}s {plan} action={self.action or '-'} contact={contact} "
            f"safety {cams or '-'}"
        )


@dataclass
class _Track:
    times: list[float] = field(default_factory=list)
    actions: list[str | None] = field(default_factory=list)
    safety: list[str | None] = field(default_factory=list)


class Truth:
    """The labels channel of one recording, for lookups by replayed position (seconds from
    the recording's first message). Needs ``mcap`` only."""

    def __init__(self, path: Path, communication_ttl: float = 10.0) -> None:
        from edge.twin.recording import RecordingReader

        tracks: dict[str, _Track] = {}
        with RecordingReader(path) as reader:
            start = reader.start_ns / 1e9
            self.cell = reader.cell
            self.subject = reader.info.get("subject", "?")
            for label in reader.labels():
                if not label.key.endswith("/frame"):
                    continue
                camera = label.key.split("/")[3]
                track = tracks.setdefault(camera, _Track())
                track.times.append(label.t - start)
                track.actions.append(label.action)
                track.safety.append(label.safety.value if label.safety else None)
            events = json.loads(reader.metadata["hrc.twin.contacts"]["events"])
        self.start = start
        self.tracks = tracks
        #: (onset, end, contact type) in replayed seconds
        self.contacts = [
            (e["onset"] - start, e["end"] - start, ContactType(e["contact"])) for e in events
        ]
        self.communication_ttl = communication_ttl  # the cloud's default (cloud/settings.py)
        self._planner = Planner.trained(1, TABLE_V)

    def at(self, position: float) -> TruthNow:
        safety: dict[str, str | None] = {}
        action = None
        plan = None
        for i, (camera, track) in enumerate(sorted(self.tracks.items())):
            k = bisect.bisect_right(track.times, position) - 1
            safety[camera] = track.safety[k] if k >= 0 else None
            if i == 0 and k >= 0:  # actions are the same on every camera
                action = track.actions[k]
                plan = self._plan(track, k, position)
        contact, ago = ContactType.NO_CONTACT, None
        for onset, end, kind in self.contacts:
            if onset <= position <= end:
                contact, ago = kind, None
            elif end < position <= end + CONTACT_WINDOW_S and contact is ContactType.NO_CONTACT:
                contact, ago = kind, position - end
        return TruthNow(position, action, plan, safety, contact, ago)

    def _plan(self, track: _Track, k: int, position: float) -> RobotPlan | None:
        """What the cloud would plan on perfect predictions: ID3 (table V) over the latest
        production action and the latest communication action within its TTL."""
        production = communication = None
        for j in range(k, -1, -1):
            a = track.actions[j]
            if a not in _ACTIONS:
                continue
            if Action(a) in COMMUNICATION_ACTIONS:
                fresh = position - track.times[j] <= self.communication_ttl
                if communication is None and fresh:
                    communication = Action(a)
            elif production is None:
                production = Action(a)
            if production is not None and (
                communication is not None or position - track.times[j] > self.communication_ttl
            ):
                break
        if production is None or communication is None:
            return None
        return self._planner.plan(production, communication)


@dataclass
class Agreement:
    """The instructions (those resting on predictions) against the truth at the time each
    arrived, for the demo's closing line. The truth is the replayed time's, the predictions
    rest on the frames and telemetry of the last 1-2 s, so a change shows up late: this is a
    rough score of what the viewer saw, not an evaluation (that is ``hrc eval``)."""

    instructions: int = 0
    plan_agreed: int = 0
    truth_plans: dict[str, int] = field(default_factory=dict)
    #: instructions while a true contact was in the window / outside one
    in_contact: int = 0
    out_contact: int = 0
    #: ... of them with a contact predicted (anything but no_contact; unknown is not one)
    predicted_in: int = 0
    predicted_out: int = 0
    #: ... of them at caution or danger
    raised_in: int = 0
    raised_out: int = 0

    def add(self, ins: Instruction, truth: TruthNow) -> None:
        self.instructions += 1
        self.plan_agreed += ins.plan == truth.plan
        name = truth.plan.value if truth.plan else "none"
        self.truth_plans[name] = self.truth_plans.get(name, 0) + 1
        predicted = ins.basis.contact not in (None, ContactType.NO_CONTACT)
        raised = ins.safety_level is not SafetyLevel.SAFE
        if truth.contact is ContactType.NO_CONTACT:
            self.out_contact += 1
            self.predicted_out += predicted
            self.raised_out += raised
        else:
            self.in_contact += 1
            self.predicted_in += predicted
            self.raised_in += raised

    def text(self) -> str:
        plans = ", ".join(f"{k} {v}" for k, v in sorted(self.truth_plans.items()))
        agreed = _pct(self.plan_agreed, self.instructions)
        return (
            f"hrc demo: against the recording's truth ({self.instructions} instructions on "
            f"predictions): plan agreed in {self.plan_agreed} ({agreed}; "
            f"truth: {plans}); a contact predicted in {self.predicted_in} of {self.in_contact} "
            f"during a true contact, {self.predicted_out} of {self.out_contact} outside one; "
            f"caution/danger in {self.raised_in} of {self.in_contact} during a contact, "
            f"{self.raised_out} of {self.out_contact} outside one"
        )


def _pct(part: int, whole: int) -> str:
    return f"{100 * part / whole:.0f} %" if whole else "-"
