"""Scripted messages for the incident recorder's tests: guard messages, predictions and
instructions as the edge produces them, at a clock the test moves."""

from __future__ import annotations

from datetime import UTC, datetime, timedelta

from edge.incidents.recorder import IncidentConfig, IncidentRecorder
from edge.metrics import EdgeMetrics
from shared.guard import GuardMessage
from shared.messages import Basis, Command, Instruction, Prediction
from shared.vocab import SafetyLevel

T0 = 1_700_000_000.0


class Clock:
    def __init__(self, t: float = T0) -> None:
        self.t = t

    def __call__(self) -> float:
        return self.t


def guard(t: float, level: str = "safe", speed: float = 1.0, cell: str = "cell-1") -> bytes:
    return GuardMessage(
        cell_id=cell,
        edge_id="edge-1",
        seq=int(t * 1e6),
        captured_at=t,
        sent_at=t,
        level=level,
        speed_scale=speed,
        separation_m=0.1 if level == "danger" else 1.5,
        protective_m=0.6,
        closest=None,
        reason="separation",
    ).encode()


def prediction(t: float, n: int, cell: str = "cell-1") -> Prediction:
    return Prediction(
        id=f"edge-1:1.abcd0123:{cell}:cam-1:{n}",
        cell_id=cell,
        camera_id="cam-1",
        edge_id="edge-1",
        captured_at=datetime.fromtimestamp(t, UTC),
    )


def instruction(t: float, seq: int, *, stop: bool, cell: str = "cell-1") -> dict:
    at = datetime.fromtimestamp(t, UTC)
    if stop:
        message = Instruction.stop(
            cell, seq=seq, issued_at=at, valid_until=at + timedelta(seconds=1), reason="no_data"
        )
    else:
        message = Instruction(
            cell_id=cell,
            seq=seq,
            issued_at=at,
            valid_until=at + timedelta(seconds=1),
            safety_level=SafetyLevel.CAUTION,
            plan=None,
            command=Command(kind="hold", speed_scale=0.5),
            basis=Basis(reason="no_plan"),
        )
    return message.model_dump(mode="json")


def recorder(tmp_path, clock, **config) -> IncidentRecorder:
    defaults = {"before_s": 3.0, "after_s": 2.0, "max_s": 30.0}
    return IncidentRecorder(
        IncidentConfig(directory=tmp_path / "incidents", **{**defaults, **config}),
        edge_id="edge-1",
        metrics=EdgeMetrics(),
        clock=clock,
    )


def run(rec: IncidentRecorder, clock: Clock, seconds: float, level: str = "safe", hz: int = 10):
    """``seconds`` of the cell at ``hz``: guard messages (speed 0 in danger), a prediction
    every 5th step and the ingest reply's instruction (seq from the clock's second)."""
    for _ in range(round(seconds * hz)):
        clock.t += 1 / hz
        speed = 0.0 if level == "danger" else 1.0
        rec.guard("cell-1", guard(clock.t, level, speed))
        step = round((clock.t - T0) * hz)
        if step % 5 == 0:
            rec.prediction(prediction(clock.t, step))
            rec.instructions([instruction(clock.t, 1, stop=False)])  # repeated every reply
        rec.step()
