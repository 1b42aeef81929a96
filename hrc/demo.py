"""``hrc demo``: the whole system on one machine, as real processes, in one command.

    hrc cloud --dev            decision service, SQLite under var/demo/
    hrc edge                   the edge on the repository's trained models/ when that is a
                               complete trained set, else on untrained ones in
                               var/demo/models (built on first run, run with
                               --allow-untrained); with --live its live view at /live
    hrc sim replay --loop      the cell: a scripted digital-twin recording (two cameras and
                               the robot's 200 Hz telemetry), rendered once into
                               var/demo/twin/ (hrc/demo_twin.py); its labels stay here and
                               are printed next to each instruction as the truth
    hrc sim synthetic          --source synthetic, or when the twin cannot render: a
                               synthetic cell (two cameras and a robot)
    hrc sim ntu                with the synthetic cell (or --ntu): the real NTU RGB+D clip
                               (../shared/data/ntu) as one more camera
    robot client (this process) long-polls the cell's instruction and prints each one

Every child runs in its own process group with its output in ``var/demo/logs/<name>.log``.
Ctrl-C (or SIGTERM, or the end of ``--duration``) stops them in reverse order: sources, edge
(its uplink flushes to the spool), cloud; each gets SIGINT, then SIGTERM, then SIGKILL after
timeouts. Trained models from the repository's ``models/`` need no build and no torch;
without them the untrained models are built on first run with ``hrc export`` (torch, the
``train`` extra) in a child process (this process never imports torch), and the demo says
loudly that their labels mean nothing.
"""

from __future__ import annotations

import json
import os
import secrets
import signal
import socket
import subprocess
import sys
import threading
import time
from dataclasses import dataclass
from pathlib import Path
from typing import TYPE_CHECKING, TextIO

from edge.errors import ConfigError, EdgeError
from edge.inference.models import ModelSet
from edge.inference.repository import REPOSITORY_FILE, Repository, flat_files
from edge.processes import Child
from edge.sources.recordings import NTU_SKELETON, recordings_dir
from hrc.demo_twin import CONTACT_WINDOW_S, Agreement, ReplayClock, Truth, ensure_recording
from shared.messages import Instruction
from shared.model_specs import MODEL_NAMES
from shared.vocab import Reason

if TYPE_CHECKING:
    from shared.robot_client import RobotClient

__all__ = ["DemoOptions", "choose_models", "format_instruction", "local_cause", "run_demo"]

MODELS = MODEL_NAMES
#: The trained defaults committed with the repository (next to README.md).
REPO_MODELS = Path(__file__).resolve().parents[1] / "models"
CELL = "cell-1"
ROBOT = "panda"
#: Seconds after which an unchanged instruction is printed again.
REPEAT_S = 5.0
SOURCES = ("twin", "synthetic")
DEFAULT_NTU = recordings_dir() / NTU_SKELETON
#: Signals that end the demo like Ctrl-C (SIGHUP: the terminal went away).
_STOP_SIGNALS = (signal.SIGTERM, signal.SIGHUP)


@dataclass
class DemoOptions:
    var: Path = Path("var/demo")
    variant: str = "tiny"
    contact_variant: str = "tiny"
    cloud_port: int = 8080
    zenoh_port: int = 7447
    edge_http_port: int = 9107
    duration: float | None = None
    #: The cell: "twin" (a replayed twin recording; synthetic when it cannot render) or
    #: "synthetic".
    source: str = "twin"
    #: Replay this twin recording instead of the demo's own (rendered into var/twin).
    recording: Path | None = None
    rebuild_recording: bool = False
    #: An NTU clip as one more camera; None: the default clip with the synthetic cell, none
    #: with the twin (its person is not the twin's operator, and every camera's action
    #: predictions feed the cell's one plan). A missing file is said and skipped.
    ntu: Path | None = None
    rebuild_models: bool = False
    #: Run on this directory as it is (trained or not) instead of choosing.
    models: Path | None = None
    #: The trained set used when complete (the repository's models/; tests point elsewhere).
    repo_models: Path = REPO_MODELS
    live: bool = False
    stride: int = 15
    start_timeout: float = 120.0
    python: str = sys.executable


def _free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return int(s.getsockname()[1])


def _port(value: int) -> int:
    return value if value else _free_port()


# --- models -----------------------------------------------------------------------------------
def trained_set_problem(directory: Path) -> str | None:
    """None when ``directory`` holds a complete trained set the edge will start on (all
    three fp32 models load, every manifest has a training record); else why not."""
    if not directory.is_dir():
        return f"{directory} does not exist"
    try:
        # Loads the sessions too (1 thread): a set the edge would refuse is not used.
        ModelSet.load(directory, threads=1, require_trained=True)
    except EdgeError as exc:
        return str(exc)
    return None


def choose_models(options: DemoOptions, out: TextIO) -> Path:
    """``options.models`` if given; else the repository's trained models/ when complete;
    else the untrained set in ``var/models`` (built when missing, see ``ensure_models``)."""
    if options.models is not None:
        print(f"hrc demo: using the models in {options.models} (--models)", file=out)
        return options.models
    problem = trained_set_problem(options.repo_models)
    if problem is None:
        print(f"hrc demo: using the trained models in {options.repo_models}", file=out)
        return options.repo_models
    if options.repo_models.exists():  # there but unusable: say why before falling back
        print(f"hrc demo: not using {options.repo_models}: {problem}", file=out, flush=True)
    return ensure_models(options, out)


def ensure_models(options: DemoOptions, out: TextIO) -> Path:
    """The demo's model directory; exported with ``hrc export`` when missing or unreadable."""
    directory = options.var / "models"
    missing = options.rebuild_models or not (directory / REPOSITORY_FILE).is_file()
    if not missing:
        try:
            repository = Repository.open(directory)
            for name in MODELS:
                repository.manifest(name)
        except EdgeError as exc:
            print(f"hrc demo: the models in {directory} are unusable ({exc}); rebuilding", file=out)
            missing = True
    if not missing:
        return directory
    for old in flat_files(directory):  # an earlier demo's flat layout: rebuilt below
        (directory / old).unlink()
    variants = {"fusion": options.variant, "safety": options.variant}
    variants["contact"] = options.contact_variant
    print(
        f"hrc demo: building models into {directory} (first run; needs torch, the train "
        f"extra): {', '.join(f'{k}={v}' for k, v in variants.items())}",
        file=out,
        flush=True,
    )
    # One child process for the three exports (torch is imported once, never here).
    code = (
        "import json, sys; from pathlib import Path; from edge.train.export import export_all; "
        "export_all(Path(sys.argv[1]), json.loads(sys.argv[2]))"
    )
    result = subprocess.run(
        [options.python, "-c", code, str(directory), json.dumps(variants)],
        capture_output=True,
        text=True,
        check=False,
    )
    if result.returncode != 0:
        raise ConfigError(
            f"exporting the demo models failed (status {result.returncode}); is the train "
            f"extra (torch) installed? make demo installs it.\n{result.stderr[-2000:]}"
        )
    return directory


def model_summary(directory: Path) -> tuple[dict[str, str], list[str]]:
    """(variant per model, untrained model names). The edge reads every model-shaped
    parameter (frames, sizes, window) from the manifests itself."""
    described, untrained = {}, []
    repository = Repository.open(directory)
    for name in MODELS:
        manifest = repository.manifest(name)
        described[name] = f"{manifest.variant}"
        if not manifest.trained:
            untrained.append(name)
    return described, untrained


# --- output -----------------------------------------------------------------------------------
def local_cause(client: RobotClient, before: Instruction | None) -> str | None:
    """Why the instruction ``client.next()`` just returned is the robot client's own stop
    (None: the cloud served it). ``before``: ``client.last`` before that call; a new
    ``last`` means the cloud answered, with an instruction that had already run out."""
    if not client.last_was_local:
        return None
    if client.last is not before:
        return "the cloud's answer had expired"
    return "no valid answer from the cloud in time"  # unreachable, an error, or too late


def format_instruction(ins: Instruction, *, local: str | None = None) -> str:
    """One line per instruction, e.g.::

        12:00:01 cell-1 #42 CAUTION RP2 move x=1.20 y=0.40 th=0.00 speed=0.30 | plan
        safety=observation contact=no_contact eq1=no | production=part_picking
        communication=robot_guiding | cameras cam-0=passing cam-1=fail* ntu=observation
    (``*`` marks a camera whose state is not fresh.) ``local``: why the robot client made
    this stop itself (``local_cause``); None: the cloud served it (a stale stop says so).
    """
    cmd = ins.command
    where = ""
    if cmd.target is not None:
        where = f" x={cmd.target.x:.2f} y={cmd.target.y:.2f} th={cmd.target.theta:.2f}"
    b = ins.basis
    eq1 = {None: "-", True: "yes", False: "no"}[b.contact_threshold]
    cams = " ".join(
        f"{cam}={state.state.value if state.state else '-'}{'' if state.fresh else '*'}"
        for cam, state in sorted(b.cameras.items())
    )
    parts = [
        f"{ins.issued_at.astimezone().strftime('%H:%M:%S')} {ins.cell_id} #{ins.seq} "
        f"{ins.safety_level.value.upper()} {ins.plan.value if ins.plan else '-'} "
        f"{cmd.kind.value}{where} speed={cmd.speed_scale:.2f}",
        f"{b.reason.value}{_origin(b.reason, local)}",
        f"safety={_v(b.safety_state)} contact={_v(b.contact)} eq1={eq1}",
        f"production={_v(b.production_action)} communication={_v(b.communication_action)}",
        f"cameras {cams or '-'}",
    ]
    return " | ".join(parts)


def _origin(reason: Reason, local: str | None) -> str:
    if local is not None:
        return f" (local: {local})"
    return " (served by the cloud)" if reason is Reason.STALE else ""


def _v(value: object) -> str:
    return "-" if value is None else str(getattr(value, "value", value))


# --- the demo ---------------------------------------------------------------------------------
def run_demo(options: DemoOptions, out: TextIO | None = None) -> int:
    """Run until Ctrl-C/SIGTERM (exit 0) or ``duration`` (exit 0 if instructions based on
    predictions arrived, else 1)."""
    out = out or sys.stdout
    var = options.var
    logs = var / "logs"
    logs.mkdir(parents=True, exist_ok=True)
    models = choose_models(options, out)
    described, untrained = model_summary(models)
    if untrained:
        _say(
            out,
            f"hrc demo: UNTRAINED MODELS in {models}: starting the edge with --allow-untrained "
            "(production edges refuse them; trained ones: hrc train, or the repository's "
            "models/)",
        )

    cloud_port = _port(options.cloud_port)
    zenoh_port = _port(options.zenoh_port)
    http_port = _port(options.edge_http_port)
    token = secrets.token_urlsafe(24)
    env = dict(os.environ)
    env.update(
        {
            "HRC_CLOUD_DEV_TOKEN": token,
            "HRC_DATABASE_URL": f"sqlite:///{(var / 'cloud.db').resolve()}",
            "HRC_CLOUD_TOKEN": token,  # the edge's; the dev token is an admin token
            "HRC_LIVE": "true" if options.live else "false",  # the demo decides, not the shell
            "HRC_ALLOW_UNTRAINED": "false",  # only the edge's --allow-untrained below, if any
            "PYTHONUNBUFFERED": "1",
        }
    )
    hrc = [options.python, "-m", "hrc"]
    endpoint = f"tcp/127.0.0.1:{zenoh_port}"
    children: list[Child] = []
    stop = threading.Event()
    previous = {sig: signal.signal(sig, lambda *_: stop.set()) for sig in _STOP_SIGNALS}

    def start(name: str, argv: list[str]) -> Child:
        child = Child(name, argv, logs, env)
        children.append(child)
        return child

    if options.source not in SOURCES:
        raise ConfigError(f"--source: expected one of {list(SOURCES)}, got {options.source!r}")
    recording = None
    if options.source == "twin":
        recording = options.recording
        if recording is None:
            recording, why = ensure_recording(
                var, options.python, out, rebuild=options.rebuild_recording
            )
            if recording is None:
                _say(
                    out,
                    f"hrc demo: CANNOT RENDER THE TWIN ({why}); FALLING BACK to the synthetic "
                    "cell and the NTU clip (hrc demo --source synthetic does this on purpose; "
                    "rendering needs mujoco and EGL or OSMesa, docs/twin.md)",
                )
        elif not recording.is_file():
            raise ConfigError(f"--recording: {recording} does not exist")
    truth = Truth(recording) if recording is not None else None
    if truth is not None and truth.cell != CELL:
        raise ConfigError(f"--recording: {recording} is of cell {truth.cell!r}, not {CELL!r}")
    ntu = options.ntu
    if ntu is None and recording is None:
        ntu = DEFAULT_NTU

    ok = False
    try:
        cloud = start(
            "cloud", [*hrc, "cloud", "--dev", "--host", "127.0.0.1", "--port", str(cloud_port)]
        )
        cloud_url = cloud.wait_for("HRC_CLOUD_URL", options.start_timeout)
        edge = start(
            "edge",
            [
                *hrc,
                "edge",
                "--models",
                str(models),
                "--cloud-url",
                cloud_url,
                "--zenoh-listen",
                endpoint,
                "--spool",
                str(var / "spool"),
                "--http-port",
                str(http_port),
                "--edge-id",
                "demo-edge",
                "--cell",
                CELL,
                "--stride",
                str(options.stride),
                *(["--allow-untrained"] if untrained else []),
            ],
        )
        edge_http = edge.wait_for("HRC_EDGE_HTTP", options.start_timeout)
        live = edge.wait_for("HRC_EDGE_LIVE", options.start_timeout) if options.live else None
        clock = None
        if recording is not None and truth is not None:
            replay = start(
                "twin",
                [
                    *hrc,
                    "sim",
                    "replay",
                    str(recording),
                    "--zenoh-connect",
                    endpoint,
                    "--realtime",
                    "--loop",
                ],  # the replay stamps its own clock's times
            )
            clock = ReplayClock(
                float(replay.wait_for("HRC_SIM_T0", options.start_timeout)),
                float(replay.wait_for("HRC_SIM_PERIOD", options.start_timeout)),
            )
            cameras = (
                f"{', '.join(sorted(truth.tracks))} (twin replay of {recording.name}, "
                f"{clock.period:.0f} s looped; subject {truth.subject}, held out of training)"
            )
            robot = "the twin's Panda, its 200 Hz telemetry"
        else:
            start(
                "synthetic",
                [
                    *hrc,
                    "sim",
                    "synthetic",
                    "--cell",
                    CELL,
                    "--camera",
                    "cam",
                    "--cameras",
                    "2",
                    "--robot",
                    ROBOT,
                    "--zenoh-connect",
                    endpoint,
                    "--realtime",
                ],  # endless
            )
            fallback = options.source == "twin"  # the twin could not render
            cameras = f"cam-0, cam-1 (synthetic{': THE TWIN COULD NOT RENDER' if fallback else ''})"
            robot = "synthetic 200 Hz telemetry"
        ntu = ntu.resolve() if ntu is not None else None
        if ntu is not None and ntu.is_file():
            start(
                "ntu",
                [
                    *hrc,
                    "sim",
                    "ntu",
                    str(ntu),
                    "--cell",
                    CELL,
                    "--camera",
                    "ntu",
                    "--zenoh-connect",
                    endpoint,
                    "--realtime",
                    "--loop",
                ],
            )
            cameras += f", ntu (real NTU RGB+D clip {ntu.stem})"
        elif ntu is not None:
            _say(out, f"hrc demo: NTU clip not found at {ntu}; running without it")
        _banner(out, cloud_url, edge_http, endpoint, cameras, robot, described, untrained, var)
        if clock is not None:
            _say(
                out,
                "hrc demo: each line ends with the recording's truth at the replayed time "
                "(its labels channel, read here, never published): the plan perfect "
                "predictions would give, the action, a contact within the last "
                f"{CONTACT_WINDOW_S:.0f} s, each camera's safety state",
            )
        # the fragment is read by the sign-in page and never sent to a server
        _say(out, f"hrc demo: dashboard {cloud_url}/dashboard/login#token={token}")
        if live is not None:
            _say(out, f"hrc demo: live view {live}   (what the edge sees; this machine only)")
        else:
            _say(out, "hrc demo: live view off (hrc demo --live, or make demo LIVE=1)")
        ok = _follow(cloud_url, token, options, stop, out, truth, clock)
    except KeyboardInterrupt:
        ok = True  # Ctrl-C is the normal way out
    finally:
        # The cleanup must run to the end: a second Ctrl-C or a closed stdout (a pipe into
        # `head`) must not leave children behind, so SIGINT is ignored meanwhile and output
        # errors are swallowed. Each child takes at most 14 s (SIGINT, SIGTERM, SIGKILL).
        interrupt = signal.signal(signal.SIGINT, signal.SIG_IGN)
        _say(out, "hrc demo: stopping ...")
        for child in reversed(children):
            status = child.stop()
            _say(out, f"hrc demo: {child.name} stopped (status {status})")
        for sig, handler in previous.items():
            signal.signal(sig, handler)
        signal.signal(signal.SIGINT, interrupt)
    return 0 if ok else 1


def _say(out: TextIO, text: str) -> bool:
    """Print a line; False when the output is gone (a closed pipe), which must not raise
    out of the cleanup."""
    try:
        print(text, file=out, flush=True)
    except (OSError, ValueError):  # BrokenPipeError; ValueError: the file is closed
        return False
    return True


def _banner(
    out: TextIO,
    cloud_url: str,
    edge_http: str,
    endpoint: str,
    cameras: str,
    robot: str,
    described: dict[str, str],
    untrained: list[str],
    var: Path,
) -> None:
    lines = [
        f"hrc demo: cloud    {cloud_url}   (API docs {cloud_url}/docs; dev admin token in "
        f"{var / 'logs' / 'cloud.log'})",
        f"hrc demo: edge     {edge_http}/metrics   {edge_http}/readyz",
        f"hrc demo: zenoh    {endpoint}",
        f"hrc demo: cameras  {CELL}: {cameras}",
        f"hrc demo: robot    {CELL}/{ROBOT} ({robot})",
        "hrc demo: models   " + ", ".join(f"{k}={v}" for k, v in described.items()),
    ]
    if untrained:
        lines.append(
            f"hrc demo: UNTRAINED MODELS: {', '.join(untrained)} have random weights; their "
            "labels are not meaningful (the pipeline is real, the predictions are not)"
        )
    lines.append(f"hrc demo: logs in {var / 'logs'}; instructions for {CELL} follow (Ctrl-C stops)")
    _say(out, "\n".join(lines))


def _follow(
    cloud_url: str,
    token: str,
    options: DemoOptions,
    stop: threading.Event,
    out: TextIO,
    truth: Truth | None = None,
    clock: ReplayClock | None = None,
) -> bool:
    """Print instructions until ``stop`` or the duration; True if any rested on predictions."""
    from shared.robot_client import RobotClient

    deadline = None if options.duration is None else time.monotonic() + options.duration
    based = 0
    agreement = Agreement()
    last_text, last_at = "", 0.0
    with RobotClient(cloud_url, token, CELL, wait=1.0) as client:
        while not stop.is_set() and (deadline is None or time.monotonic() < deadline):
            before = client.last
            ins = client.next()
            line = format_instruction(ins, local=local_cause(client, before))
            # The cloud issues a new seq for every prediction; print what changed, and the
            # unchanged state again every REPEAT_S so the output shows it is alive.
            text = line.split(" | ", 1)[0].split(" ", 3)[-1] + line.split(" | ", 1)[-1]
            now_truth = None
            if truth is not None and clock is not None:
                now_truth = truth.at(clock.position(time.time()))
                line += " | " + now_truth.text()
                text += now_truth.text().split(" ", 2)[-1]  # not its time: changes only
            now = time.monotonic()
            if text != last_text or now - last_at >= REPEAT_S:
                if not _say(out, line):
                    break  # nobody reads the output any more (e.g. piped into head): stop
                last_text, last_at = text, now
            if ins.basis.prediction_ids and not client.last_was_local:
                based += 1
                if now_truth is not None:
                    agreement.add(ins, now_truth)
    if deadline is not None:
        _say(out, f"hrc demo: {based} instructions based on edge predictions")
    if agreement.instructions:
        _say(out, agreement.text())
    return deadline is None or based > 0
