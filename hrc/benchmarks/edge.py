"""``hrc bench edge``: what the edge runtime costs, printed (table or ``--json``).

- ``models``: time per call of each model of a model directory, batch 1 and batch
  ``--cameras`` (several cameras due together), median and p90 (nearest rank,
  ``hrc.benchmarks.common.percentile``) of ``--repeat`` calls after one warm-up call.
- ``tick``: the worker's time for one tick of ``--cameras`` cameras (decode the sampled
  JPEG frames, crop, skeleton, overlay, fusion + safety), on a rolling history that gets
  ``--stride`` new frames of ``--size`` per tick, as in operation (decoded-frame cache on).
  The frames are the NTU clip's (JPEG quality 90) when ``../shared/data`` is there.
- ``uplink``: predictions/s from ``put()`` to acknowledged by a real ``hrc cloud --dev``
  child (SQLite in a temporary directory), through the disk spool.
- ``replay``: predictions/s draining a spool pre-filled with ``--replay`` predictions (as
  after an outage), and the spool's append rate alone.

``models`` and ``tick`` run once per configuration: every ``--precision`` (which exported
files: fp32, int8) x every ``--backend`` (onnxruntime, openvino) x, for openvino, every
``--ov-hint`` (fp32, bf16), one configuration loaded at a time. ``--backend onnxruntime
--backend openvino --ov-hint fp32 --ov-hint bf16`` compares three in one run.

The report carries the machine and its load average (``"machine"``, the first line of the
table). Run it on a quiet machine; numbers from a shared box are indicative only.
"""

from __future__ import annotations

import argparse
import json
import os
import secrets
import sys
import tempfile
import time
from datetime import UTC, datetime
from pathlib import Path

import numpy as np

from edge.images import encode_rgb, read_video_rgb
from edge.metrics import EdgeMetrics
from edge.pipeline.ingest import FrameEntry, TickRequest
from edge.sources.recordings import NTU_VIDEO, recordings_dir
from hrc.benchmarks import common
from shared.messages import Prediction
from shared.wire import Body

__all__ = ["bench_body", "main", "scene_frames"]


def _stats(samples: list[float]) -> dict[str, float]:
    return {
        "median_ms": 1000 * common.percentile(samples, 0.5),
        "p90_ms": 1000 * common.percentile(samples, 0.9),
        "n": len(samples),
    }


def bench_body(seq: int, width: int, height: int) -> Body:
    """A tracked body of random joints in front of the camera, its pixels in the frame."""
    rng = np.random.default_rng(seq)
    joints = rng.normal(0.0, 0.25, (25, 3)).astype(np.float32)
    joints[:, 2] += 3.0
    f = 1.05 * width
    pixels = np.stack(
        [joints[:, 0] / joints[:, 2] * f + width / 2, joints[:, 1] / joints[:, 2] * f + height / 2],
        axis=1,
    ).astype(np.float32)
    return Body(id="op", joints=joints, tracked=np.full(25, 2, np.uint8), pixels=pixels)


def bench_models(models, cameras: int, repeat: int) -> dict[str, dict]:
    """Time per call of each model on zero inputs of the manifest's shapes and dtypes."""
    out = {}
    for batch in sorted({1, cameras}):
        feeds = {
            m.name: lambda m=m, b=batch: m.run(
                **{
                    s.name: np.zeros((b, *s.shape[1:]), np.dtype(s.dtype))
                    for s in m.manifest.inputs
                }
            )
            for m in (models.fusion, models.safety, models.contact)
        }
        for name, call in feeds.items():
            call()  # warm-up
            times = []
            for _ in range(repeat):
                started = time.perf_counter()
                call()
                times.append(time.perf_counter() - started)
            out[f"{name} batch {batch}"] = _stats(times)
    return out


def bench_tick(
    models, *, cameras: int, size: tuple[int, int], stride: int | None, ticks: int
) -> dict:
    from edge.pipeline.predictor import Predictor
    from edge.sampler import history_needed

    width, height = size
    n, ns = models.shapes.fusion.frames, models.shapes.fusion.skeleton_frames
    stride = stride or n
    images = [encode_rgb(frame, quality=90) for frame in scene_frames(width, height)]
    predictor = Predictor(models, contact=None, metrics=EdgeMetrics(), edge_id="bench", boot=1)
    keep_rgb, keep_skel = history_needed(n), history_needed(ns)
    histories = {c: ([], []) for c in range(cameras)}
    seq = 0
    times = []
    for t in range(ticks + 2):
        for rgb, skel in histories.values():
            for _ in range(stride):
                body = bench_body(seq, width, height)
                rgb.append(FrameEntry(seq, 1e9 + seq / 30, images[seq % 4], (body,), None))
                skel.append((body,))
                seq += 1
            del rgb[:-keep_rgb], skel[:-keep_skel]
        requests = [
            TickRequest("bench", f"cam-{c}", t, list(rgb), list(skel), None, 0.0)
            for c, (rgb, skel) in histories.items()
        ]
        started = time.perf_counter()
        predictor.run(requests)
        if t >= 2:  # the first two fill the history and the caches
            times.append(time.perf_counter() - started)
    return _stats(times)


def scene_frames(width: int, height: int, count: int = 4) -> list[np.ndarray]:
    """Real frames of the NTU clip (resized to width x height) when the data is there, else
    a smooth synthetic scene; JPEG cost depends on content, so not noise."""
    video = recordings_dir() / NTU_VIDEO
    frames = list(read_video_rgb(video, (width, height), count)) if video.is_file() else []
    if frames:
        return frames
    y, x = np.mgrid[0:height, 0:width]
    base = np.stack([x * 255 // width, y * 255 // height, (x + y) % 256], axis=-1)
    return [np.roll(base, 7 * k, axis=1).astype(np.uint8) for k in range(count)]


def _prediction(i: int) -> Prediction:
    return Prediction(
        id=f"bench:{i}",
        cell_id="bench-cell",
        camera_id="cam",
        edge_id="bench",
        captured_at=datetime.now(UTC),
        models=[],
    )


def bench_uplink(count: int, replay: int) -> dict:
    from edge.delivery.spool import Spool
    from edge.delivery.uplink import Uplink, UplinkConfig
    from edge.processes import Child

    out: dict = {}
    with tempfile.TemporaryDirectory() as tmp:
        root = Path(tmp)
        token = secrets.token_urlsafe(16)
        env = {k: v for k, v in os.environ.items() if not k.startswith("HRC_")}
        env.update(HRC_CLOUD_DEV_TOKEN=token, HRC_DATABASE_URL=f"sqlite:///{root / 'c.db'}")
        cloud = Child(
            "cloud", [sys.executable, "-m", "hrc", "cloud", "--dev", "--port", "0"], root, env
        )
        try:
            url = cloud.wait_for("HRC_CLOUD_URL", 60)
            config = UplinkConfig(cloud_url=url, token=token, handoff_max=count + 1)

            spool = Spool(root / "spool-a")
            started = time.perf_counter()
            items = [(f"x{i}", _prediction(i).model_dump_json().encode()) for i in range(replay)]
            for k in range(0, replay, 100):
                spool.append(items[k : k + 100])
            out["spool append /s (batches of 100)"] = replay / (time.perf_counter() - started)
            spool.close()

            up = Uplink(config, Spool(root / "spool-u"))
            started = time.perf_counter()
            up.start()
            for i in range(count):
                up.put(_prediction(i))
            _wait(lambda: up.sent >= count, 120)
            out["uplink put -> acknowledged /s"] = count / (time.perf_counter() - started)
            up.stop()

            spool = Spool(root / "spool-b")
            spool.append(
                [
                    (f"r{i}", _prediction(count + i).model_dump_json().encode())
                    for i in range(replay)
                ]
            )
            up = Uplink(config, spool)
            started = time.perf_counter()
            up.start()
            _wait(lambda: up.sent >= replay, 300)
            out["spool replay after an outage /s"] = replay / (time.perf_counter() - started)
            up.stop()
        finally:
            cloud.stop()
    return out


def _wait(check, timeout: float) -> None:
    deadline = time.monotonic() + timeout
    while not check():
        if time.monotonic() > deadline:
            raise TimeoutError("the cloud did not acknowledge everything in time")
        time.sleep(0.005)


def _parser() -> argparse.ArgumentParser:
    p = argparse.ArgumentParser(prog="hrc bench edge", description=__doc__.split("\n\n")[0])
    p.add_argument("--models", type=Path, default=Path("var/demo/models"))
    p.add_argument("--cameras", type=int, default=3)
    p.add_argument("--size", default="1920x1080", help="frame size WxH (NTU: 1920x1080)")
    p.add_argument(
        "--stride", type=int, help="new frames per camera per tick (default N of the model)"
    )
    p.add_argument("--ticks", type=int, default=20)
    p.add_argument("--repeat", type=int, default=20)
    p.add_argument("--threads", type=int, default=2, help="intra-op threads of the backend")
    p.add_argument(
        "--backend",
        action="append",
        choices=["onnxruntime", "openvino"],
        help="inference backend; repeat to compare (default onnxruntime)",
    )
    p.add_argument(
        "--ov-hint",
        action="append",
        choices=["fp32", "bf16"],
        help="openvino precision hint; repeat to compare (default fp32)",
    )
    p.add_argument(
        "--precision",
        action="append",
        choices=["fp32", "int8"],
        help="which exported files (model.json, model.int8.json); repeat to compare (default fp32)",
    )
    p.add_argument("--uplink", type=int, default=2000, help="predictions through the uplink")
    p.add_argument("--replay", type=int, default=5000, help="predictions in the spool")
    p.add_argument("--skip", action="append", default=[], choices=["models", "tick", "uplink"])
    p.add_argument("--json", action="store_true")
    return p


def _configs(args: argparse.Namespace) -> list[tuple[str, str, str]]:
    """(precision, backend, hint) per configuration, in the order given, without repeats."""
    out: list[tuple[str, str, str]] = []
    for precision in args.precision or ["fp32"]:
        for backend in args.backend or ["onnxruntime"]:
            hints = (args.ov_hint or ["fp32"]) if backend == "openvino" else ["fp32"]
            out += [(precision, backend, h) for h in hints if (precision, backend, h) not in out]
    return out


def main(argv: list[str]) -> int:
    from edge.inference.models import ModelSet

    args = _parser().parse_args(argv)
    width, height = (int(v) for v in args.size.lower().split("x"))
    result: dict = {
        "machine": common.machine(),
        "models_dir": str(args.models),
        "describe": {},
        "models": {},
        "tick": {},
    }
    for precision, backend, hint in _configs(args):
        models = ModelSet.load(
            args.models,
            threads=args.threads,
            contact_threads=1,
            precision=precision,
            backend=backend,
            ov_hint=hint,
            require_trained=False,  # timing only: random weights cost what trained ones do
        )
        label = f"{precision} on {models.fusion.backend}"
        result["describe"][label] = models.describe()
        if "models" not in args.skip:
            result["models"][label] = bench_models(models, args.cameras, args.repeat)
        if "tick" not in args.skip:
            result["tick"][label] = {
                f"{c} camera(s) {width}x{height}": bench_tick(
                    models, cameras=c, size=(width, height), stride=args.stride, ticks=args.ticks
                )
                for c in sorted({1, args.cameras})
            }
        del models  # one configuration's sessions in memory at a time
    if "uplink" not in args.skip:
        result["uplink"] = bench_uplink(args.uplink, args.replay)
    if args.json:
        print(json.dumps(result, indent=2))
        return 0
    print(common.machine_line(result["machine"]))
    print(f"models {args.models}, {args.threads} thread(s)")
    for label, describe in result["describe"].items():
        print(f"  {label}: " + ", ".join(f"{k}={v}" for k, v in describe.items()))
    for section in ("models", "tick"):
        for label, rows in result[section].items():
            for name, s in rows.items():
                print(
                    f"{section:6} {label:26} {name:26} median {s['median_ms']:8.2f} ms   "
                    f"p90 {s['p90_ms']:8.2f} ms"
                )
    for name, rate in result.get("uplink", {}).items():
        print(f"uplink {name:32} {rate:10.0f} predictions/s")
    return 0
