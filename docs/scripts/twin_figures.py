"""Make docs/twin/*.png: rendered frames of the twin's behaviours and safety states, and
tau_ext around one contact of each class. Needs the twin and dev extras (matplotlib).

    .venv/bin/python docs/scripts/twin_figures.py [--out docs/twin]
"""

from __future__ import annotations

import argparse
import json
import tempfile
from pathlib import Path

import matplotlib

import edge.twin  # noqa: F401  (headless GL before mujoco)

matplotlib.use("Agg")
import matplotlib.pyplot as plt
import numpy as np

from edge.images import decode_rgb
from edge.twin.recording import RecordingReader
from edge.twin.run import TwinConfig, record
from shared.wire import decode_frame, decode_joints

SCRIPT = (
    "part_picking", "bracket_fixing", "robot_guiding", "robot_leaving", "station_changing",
    "drink", "wave", "point", "sit_down", "stand_up", "clap", "pick_up", "phone_call",
    "check_watch", "bow", "cross_hands", "walk",
    "passing", "observation", "dangerous_observation", "interaction", "camera_fault",
    "occlusion", "leave",
)  # fmt: skip


def _frames(path: Path):
    with RecordingReader(path) as reader:
        items = list(reader.items())
    labels = {(m.key, m.seq): m for m in items if not hasattr(m, "data")}
    for m in items:
        if hasattr(m, "data") and m.key.endswith("/frame"):
            frame = decode_frame(m.data)
            yield frame, labels[(m.key, frame.seq)]


def _grid(picks: dict[str, np.ndarray], out: Path, columns: int = 4) -> None:
    rows = -(-len(picks) // columns)
    fig, axes = plt.subplots(rows, columns, figsize=(3.2 * columns, 2.0 * rows))
    for ax in np.ravel(axes):
        ax.axis("off")
    for ax, (title, image) in zip(np.ravel(axes), picks.items(), strict=False):
        ax.imshow(image)
        ax.set_title(title, fontsize=9)
    fig.tight_layout()
    fig.savefig(out, dpi=80)
    plt.close(fig)


def behaviours(out: Path, tmp: Path) -> None:
    config = TwinConfig(seed=21, duration=150.0, cameras=1, scenario="production",
                        width=320, height=180, depth=False, script=SCRIPT)  # fmt: skip
    path = record(config, tmp / "behaviours.mcap").path
    actions: dict[str, list[np.ndarray]] = {}
    states: dict[str, list[np.ndarray]] = {}
    for frame, label in _frames(path):
        if label.action:
            actions.setdefault(label.action, []).append(frame)
        if label.safety:
            states.setdefault(label.safety.value, []).append(frame)

    def middle(frames):
        return decode_rgb(frames[len(frames) // 2].rgb)

    _grid({k: middle(v) for k, v in actions.items()}, out / "actions.png")
    _grid({k: middle(v) for k, v in states.items()}, out / "safety_states.png", columns=3)


def contacts(out: Path, tmp: Path) -> None:
    path = record(TwinConfig(seed=5, duration=32.0, cameras=0, scenario="contact"),
                  tmp / "contact.mcap").path  # fmt: skip
    with RecordingReader(path) as reader:
        events = json.loads(reader.metadata["hrc.twin.contacts"]["events"])
        batches = [decode_joints(m.data) for m in reader.messages() if m.key.endswith("/joints")]
    t = np.concatenate([b.t for b in batches])
    tau = np.concatenate([b.tau_ext for b in batches])
    first: dict[str, dict] = {}
    for e in events:
        first.setdefault(e["contact"], e)
    fig, axes = plt.subplots(1, len(first), figsize=(4 * len(first), 3), sharey=False)
    for ax, (kind, e) in zip(np.ravel(axes), sorted(first.items()), strict=True):
        window = (t > e["onset"] - 0.5) & (t < e["onset"] + 1.5)
        for j in range(7):
            ax.plot(t[window] - e["onset"], tau[window, j], lw=1, label=f"joint {j + 1}")
        ax.axvline(0, color="k", lw=0.5)
        ax.set_title(kind, fontsize=10)
        ax.set_xlabel("s from onset")
    np.ravel(axes)[0].set_ylabel("tau_ext (N m)")
    np.ravel(axes)[-1].legend(fontsize=6)
    fig.tight_layout()
    fig.savefig(out / "tau_ext_contacts.png", dpi=80)
    plt.close(fig)


def main() -> None:
    parser = argparse.ArgumentParser()
    parser.add_argument("--out", type=Path, default=Path(__file__).parents[1] / "twin")
    args = parser.parse_args()
    args.out.mkdir(parents=True, exist_ok=True)
    with tempfile.TemporaryDirectory() as tmp:
        contacts(args.out, Path(tmp))
        behaviours(args.out, Path(tmp))


if __name__ == "__main__":
    main()
