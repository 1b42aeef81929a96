"""``hrc edge``: the edge process (sensor streams in over zenoh, predictions out to the cloud).

Every flag has an ``HRC_`` environment twin (``edge.settings.EdgeSettings``); a flag wins.
Prints one line when running, with the machine-readable ``HRC_EDGE_HTTP=<url>`` of its
health/metrics port (and ``HRC_EDGE_LIVE=<url>`` of the live view with ``--live``), and
stops cleanly on SIGINT or SIGTERM (the uplink's queue goes to the disk spool for the next
run).
"""

from __future__ import annotations

import argparse
from pathlib import Path

from hrc.commands.zenoh_options import add_zenoh_options, zenoh_options


def register(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser(
        "edge",
        help="run the edge: zenoh in, ONNX inference, predictions to the cloud",
        description="Run the edge process. Every flag can also be set as HRC_<FLAG> "
        "(e.g. HRC_CLOUD_URL, HRC_ZENOH_CONNECT=tcp/a:7447,tcp/b:7447).",
    )
    p.add_argument(
        "--models",
        type=Path,
        help="model repository (NAME/VARIANT/model.onnx + repository.json; docs/models.md)",
    )
    p.add_argument(
        "--variant",
        action="append",
        dest="variants",
        metavar="NAME=VARIANT",
        help="load this variant of NAME instead of the repository's default (repeatable)",
    )
    p.add_argument(
        "--precision",
        choices=["auto", "fp32", "int8"],
        help="which exported files to load (default auto: int8 where the CPU has VNNI or AMX "
        "and the models have int8 files, else fp32)",
    )
    p.add_argument(
        "--allow-untrained",
        action="store_true",
        default=None,
        help="run models whose manifests say training: null (tests and smoke runs only; "
        "refused otherwise)",
    )
    p.add_argument(
        "--backend",
        choices=["onnxruntime", "openvino"],
        help="inference backend (default onnxruntime; openvino needs the openvino extra)",
    )
    p.add_argument(
        "--ov-hint",
        choices=["fp32", "bf16"],
        help="openvino precision hint for float layers (default fp32; bf16 on AMX CPUs)",
    )
    p.add_argument("--cloud-url", help="decision service base URL, e.g. http://127.0.0.1:8000")
    p.add_argument("--cloud-token", help="bearer token (role edge); prefer HRC_CLOUD_TOKEN")
    add_zenoh_options(p)
    p.add_argument("--spool", type=Path, help="disk spool directory (one per edge)")
    p.add_argument("--http-host", help="health/metrics bind address (default 127.0.0.1)")
    p.add_argument("--http-port", type=int, help="health/metrics port; 0 picks a free one")
    p.add_argument(
        "--live",
        action="store_true",
        default=None,
        help="serve the live view at /live on the HTTP port (operators' images: off by "
        "default, this machine only, nothing on disk)",
    )
    p.add_argument(
        "--live-allow-remote",
        action="store_true",
        default=None,
        help="let other machines open /live (default: loopback clients only)",
    )
    p.add_argument("--edge-id", help="this edge's id (default edge-1)")
    p.add_argument("--cell", action="append", dest="cells", help="cell to serve (default: all)")
    p.add_argument(
        "--frames",
        type=int,
        help="N: RGB frames per fusion input; default and must-agree: the fusion manifest's",
    )
    p.add_argument(
        "--skeleton-frames",
        type=int,
        help="N_s: skeleton frames; default and must-agree: the fusion manifest's",
    )
    p.add_argument(
        "--stride", type=int, help="frames between ticks per camera (default N of the model)"
    )
    p.add_argument(
        "--camera-priority",
        action="append",
        dest="camera_priority",
        metavar="CAMERA[,CAMERA...]",
        help="cameras (cell/camera or camera), most important first: while the models cannot "
        "keep up the last gets a larger stride first (default: the order first heard)",
    )
    p.add_argument("--ort-threads", type=int, help="intra-op threads of the backend")
    p.add_argument(
        "--pipeline-depth",
        type=int,
        help="prepared ticks that may wait for the models (default 1; 0: one serial worker)",
    )
    p.add_argument(
        "--robot-calibration",
        action="append",
        dest="robot_calibrations",
        metavar="[CELL=]FILE",
        help="a robot's world_from_robot_base (JSON/YAML RobotCalibration), read at start; "
        "repeat per robot; the wire's robot calibration replaces it when it comes",
    )
    p.add_argument(
        "--robot-model",
        action="append",
        dest="robot_models",
        metavar="NAME=URDF",
        help="kinematics and collision capsules of arm model NAME (panda is built in)",
    )
    p.add_argument(
        "--guard-valid-for",
        type=float,
        dest="guard_valid_for_s",
        metavar="S",
        help="how long a robot may follow one guard message (default 0.2 s)",
    )
    p.add_argument(
        "--guard-takeover",
        action="append",
        dest="guard_takeover",
        metavar="CELL/CAMERA=OTHER",
        help="OTHER may take over for CAMERA when the predictor says it fails (repeat per "
        "pair; a cell named has no other substitutes; default any camera of the cell)",
    )
    p.add_argument(
        "--v-h-floor",
        choices=["approaching", "always"],
        dest="v_h_floor",
        help="where S_p's 1.6 m/s human speed applies: while approaching (default) or always",
    )
    p.add_argument(
        "--incidents",
        action=argparse.BooleanOptionalAction,
        default=None,
        help="record an MCAP file around every danger or stop (default on; docs/incidents.md)",
    )
    p.add_argument(
        "--incidents-dir",
        type=Path,
        metavar="DIR",
        help="incident files' directory (default: 'incidents' beside the spool)",
    )
    p.add_argument(
        "--incidents-before",
        type=float,
        dest="incidents_before_s",
        metavar="S",
        help="seconds before the trigger kept in a file (default 10)",
    )
    p.add_argument(
        "--incidents-after",
        type=float,
        dest="incidents_after_s",
        metavar="S",
        help="seconds after the last stop message before the file is written (default 5)",
    )
    p.add_argument(
        "--incidents-max-bytes",
        type=int,
        metavar="BYTES",
        help="size cap of the incident directory, oldest removed first (default 1 GiB)",
    )
    p.add_argument(
        "--incidents-retention-days",
        type=float,
        metavar="DAYS",
        help="incident files older than this are removed (default 30)",
    )
    p.add_argument(
        "--log-level",
        choices=["DEBUG", "INFO", "WARNING", "ERROR"],
        help="log threshold (default INFO)",
    )
    p.set_defaults(func=_run)


_FLAGS = (
    "models",
    "variants",
    "precision",
    "allow_untrained",
    "backend",
    "ov_hint",
    "cloud_url",
    "cloud_token",
    "zenoh_listen",
    "zenoh_connect",
    "zenoh_config",
    "zenoh_mode",
    "spool",
    "http_host",
    "http_port",
    "live",
    "live_allow_remote",
    "edge_id",
    "cells",
    "frames",
    "skeleton_frames",
    "stride",
    "camera_priority",
    "ort_threads",
    "pipeline_depth",
    "robot_calibrations",
    "robot_models",
    "guard_valid_for_s",
    "guard_takeover",
    "v_h_floor",
    "incidents",
    "incidents_dir",
    "incidents_before_s",
    "incidents_after_s",
    "incidents_max_bytes",
    "incidents_retention_days",
    "log_level",
)


def _run(args: argparse.Namespace) -> int:
    import logging
    import os
    import signal
    import sys
    import threading

    from pydantic import ValidationError

    from edge.errors import ConfigError
    from edge.service.runtime import EdgeRuntime
    from edge.settings import EdgeSettings

    given = {k: getattr(args, k) for k in _FLAGS if getattr(args, k) is not None}
    given.update({k: v for k, v in zenoh_options(args).items() if v is not None})
    for key in ("cells", "variants", "camera_priority"):
        if key in given:  # "--cell a,b" as well as repeated flags
            given[key] = [part for value in given[key] for part in value.split(",") if part]
    try:
        settings = EdgeSettings(**given)
    except ValidationError as exc:
        problems = "; ".join(
            f"{'.'.join(map(str, e['loc'])) or 'settings'}: {e['msg']}" for e in exc.errors()
        )
        raise ConfigError(f"invalid edge settings: {problems}") from None
    logging.basicConfig(
        level=settings.log_level, format="%(asctime)s %(levelname)s %(name)s: %(message)s"
    )
    logging.getLogger("httpx").setLevel(logging.WARNING)  # one line per POST is noise
    stop = threading.Event()

    def _signal(signum: int, _frame: object) -> None:
        if stop.is_set():  # a second signal: the operator will not wait for a clean stop
            os._exit(128 + signum)
        stop.set()

    signal.signal(signal.SIGTERM, _signal)
    signal.signal(signal.SIGINT, _signal)
    runtime = EdgeRuntime(settings)
    if not runtime.start(abort=stop):
        print("hrc edge: stopped while starting", flush=True)
        return 0
    try:
        health = runtime.health.url if runtime.health else "-"
        untrained = ", ".join(runtime.models.untrained) or "none"
        models = ", ".join(f"{k}={v}" for k, v in runtime.models.describe().items())
        print(
            f"hrc edge: {settings.edge_id} running (boot {runtime.spool.boot}); models {models}; "
            f"untrained: {untrained}; cloud {settings.cloud_url}",
            flush=True,
        )
        print(f"HRC_EDGE_HTTP={health}", flush=True)
        if runtime.live_url is not None:
            print(f"HRC_EDGE_LIVE={runtime.live_url}", flush=True)
        failure = runtime.wait(stop)
    finally:
        runtime.stop()
    if failure is not None:  # a critical thread died: exit non-zero so it is restarted
        print(f"hrc edge: failed: {failure}", file=sys.stderr, flush=True)
        return 3
    print(f"hrc edge: stopped; {runtime.spool.depth} predictions kept in the spool", flush=True)
    return 0
