"""``hrc bench preprocess``: time one camera tick's pre-processing on the real NTU clip.

A tick builds the fusion input (15 crops from 1920x1080 frames, uint8, and the 50-frame
skeleton) and the safety input (3 frames drawn and resized to 320x180, uint8; the models
normalise the pixels in their graphs). Prints the median and p90 (nearest rank,
``hrc.benchmarks.common.percentile``) over ``--repeat`` ticks, single-threaded OpenCV unless
``--threads`` says otherwise, and the machine with its load average (``"machine"``).
"""

from __future__ import annotations

import argparse
import json
import time
from pathlib import Path

import cv2

from edge.images import read_video_rgb
from edge.preprocess.clips import fusion_input, safety_clip
from edge.sampler import history_needed, select_indices
from edge.sources.ntu import read_ntu_skeleton
from edge.sources.recordings import recordings_dir
from hrc.benchmarks import common
from shared.wire import Body

_DATA = recordings_dir() / "ntu"


def _ms(samples: list[float]) -> dict[str, float]:
    return {
        "median_ms": round(common.percentile(samples, 0.5) * 1e3, 2),
        "p90_ms": round(common.percentile(samples, 0.9) * 1e3, 2),
    }


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(prog="hrc bench preprocess", description=__doc__)
    parser.add_argument("--skeleton", type=Path, default=_DATA / "S001C001P001R001A001.skeleton")
    parser.add_argument("--video", type=Path, default=_DATA / "S001C001P001R001A001_rgb.avi")
    parser.add_argument("--repeat", type=int, default=20)
    parser.add_argument("--threads", type=int, default=1, help="cv2.setNumThreads")
    parser.add_argument("--json", action="store_true")
    args = parser.parse_args(argv)
    cv2.setNumThreads(args.threads)

    frames = [
        [Body(id=b.body_id, joints=b.joints, tracked=b.tracking, pixels=b.color_px) for b in f]
        for f in read_ntu_skeleton(args.skeleton)
    ]
    video = list(read_video_rgb(args.video))
    n_rgb = min(history_needed(15), len(video))
    images, bodies = video[-n_rgb:], frames[-n_rgb:]
    rgb_idx = select_indices(n_rgb, 15)
    sk_idx = select_indices(len(frames), 50)

    fusion, safety = [], []
    for _ in range(args.repeat):
        start = time.perf_counter()
        fusion_input(images, bodies, frames, rgb_indices=rgb_idx, skeleton_indices=sk_idx)
        middle = time.perf_counter()
        safety_clip(images[-3:], bodies[-3:])
        end = time.perf_counter()
        fusion.append(middle - start)
        safety.append(end - middle)
    result = {
        "machine": common.machine(),
        "frame": f"{video[0].shape[1]}x{video[0].shape[0]}",
        "cv2_threads": args.threads,
        "repeat": args.repeat,
        "fusion_input (15 crops 112x224 + skeleton 50)": _ms(fusion),
        "safety_clip (3 frames 320x180 with overlay)": _ms(safety),
        "tick": _ms([f + s for f, s in zip(fusion, safety, strict=True)]),
    }
    if args.json:
        print(json.dumps(result))
    else:
        print(common.machine_line(result.pop("machine")))
        for key, value in result.items():
            print(f"{key:48s} {value}")
    return 0
